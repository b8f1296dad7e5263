"""Fitted rankers behind one interface: ``mg.Ranker.load(MODEL).rank(candidates, frame)``.

A model file is a ``.npz`` whose ``meta`` entry (JSON) says its ``kind`` and ``version``, the
feature spec it was fitted with and where it came from (``provenance``: the dataset's path and
manifest hash, the split, the validation report). Kinds:

- ``"templates"``: a :class:`~mjxgrasp.rankers.library.TemplateLibrary` (seed 001). A candidate's
  templates at ``spec.angles`` turns are matched against the library; it gets its best turn's
  score and the pose of its nearest success placed in that turn's frame.
- ``"network"``: the learned stability ranker (:class:`mjxgrasp.rankers.network.NetworkRanker`,
  seed 000 step F): P(held) from the candidate's features.
"""

from __future__ import annotations

from .._checks import fail
from ..camera import DepthFrame
from ..grasps import GraspSet
from .library import FILE_KIND, TemplateLibrary
from .model_file import read_model
from .templates import pixel_segments, templates_by_object

__all__ = ["Ranker", "TemplateRanker", "read_meta"]


def read_meta(path) -> dict:
    """The ``meta`` of a model file (:mod:`mjxgrasp.rankers.model_file`); a ValueError naming
    ``path`` if it is none."""
    return read_model(path, "a ranker model file (.npz with its meta)")[0]


class Ranker:
    """What every ranker offers: ``kind``, ``provenance``, :meth:`rank`, :meth:`save`; :meth:`load`
    reads any kind."""

    kind = ""
    provenance: dict

    @staticmethod
    def load(path) -> "Ranker":
        """The ranker of a model file (module docstring)."""
        from .network import NetworkRanker

        kind = read_meta(path).get("kind")
        for cls in (TemplateRanker, NetworkRanker):
            if kind == cls.file_kind:
                return cls.load(path)
        fail("path", f"a model of a known kind ({TemplateRanker.file_kind}, {NetworkRanker.file_kind})",
             f"{str(path)!r} of kind {kind!r}")

    def rank(self, candidates: GraspSet, frame: DepthFrame, *, gripper=None) -> GraspSet:
        raise NotImplementedError


class TemplateRanker(Ranker):
    """The template library as a ranker."""

    kind = "templates"
    file_kind = FILE_KIND

    def __init__(self, library: TemplateLibrary, provenance: dict | None = None):
        if not isinstance(library, TemplateLibrary):
            fail("library", "an mjxgrasp.rankers.library.TemplateLibrary", type(library).__name__)
        self.library, self.provenance = library, dict(provenance or {})

    def rank(self, candidates: GraspSet, frame: DepthFrame, *, gripper=None) -> GraspSet:
        """``candidates`` re-ranked by the library (module docstring), best first. Each candidate's
        templates are typed against the object under its pixel (``frame.segmentation``), else
        against what ``frame.mask`` allows. ``gripper``: checked against the library's."""
        if not isinstance(candidates, GraspSet):
            fail("candidates", "an mjxgrasp.GraspSet", type(candidates).__name__)
        if not isinstance(frame, DepthFrame):
            fail("frame", "an mjxgrasp.DepthFrame", type(frame).__name__)
        templates = templates_by_object(frame, candidates, pixel_segments(frame, candidates), self.library.spec)
        return self.library.rank(templates, candidates, gripper if gripper is not None else self.library.gripper)

    def save(self, path) -> None:
        self.library.save(path, provenance=self.provenance)

    @classmethod
    def load(cls, path) -> "TemplateRanker":
        return cls(TemplateLibrary.load(path), read_meta(path).get("provenance"))
