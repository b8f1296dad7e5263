"""The template library (seed 001): templates of executed grasps, held or failed, and the
gripper pose of each relative to its template's frame.

A candidate template's score rises with its similarity to the library's successes and falls with
its similarity to its failures (:meth:`TemplateLibrary.scores`)::

    score = exp(-d_success / scale) - exp(-d_failure / scale)

``d_success`` / ``d_failure``: the smallest template distance (:mod:`mjxgrasp.kernels.templates`)
to a held / failed entry (``inf`` where the library has none), ``scale``: the distance at which a
match counts ``1/e`` (default: :data:`DEFAULT_SCALE`, 10 mm of mean height difference per
surface cell). A candidate identical to a failure scores <= 0; adding a failure
(:meth:`add_failure`, after a dropped trial, as on the robot) demotes every candidate that looks
like it at the next ranking.

:meth:`rank` turns a candidate's best-matching success into a grasp hypothesis: that entry's
gripper pose relative to its template, placed in the candidate template's frame (the paper's
"the grasp configuration associated with the best match").

The distances of T candidates to L entries are one jitted JAX call (``pairwise_distances``); the
library is padded to a power of two (at least 64) entries, so adding entries recompiles only when
it outgrows its bucket.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .._checks import fail, positive_number
from ..grasps import GraspSet
from .model_file import check_kind, read_model, write_model
from .templates import TemplateSpec, Templates, bucket

__all__ = ["DEFAULT_SCALE", "FILE_KIND", "TemplateLibrary", "gripper_key"]

#: The ``kind`` of a template library's model file.
FILE_KIND = "mjxgrasp-template-library"

#: Metres: the template distance at which a match counts 1/e of an identical one.
DEFAULT_SCALE = 0.01
#: Candidate rows per batch of the distance kernel.
_ROWS = 16


def _transforms(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(N, 4, 4) rigid transforms of (N, 3, 3) rotations and (N, 3) translations."""
    out = np.tile(np.eye(4), (len(rotation), 1, 1))
    out[:, :3, :3], out[:, :3, 3] = rotation, translation
    return out


def gripper_key(gripper) -> str:
    """What a library's templates were learnt with: the gripper's class and parameters."""
    return repr(gripper)


@lru_cache(maxsize=None)
def _distance_kernel(spec: TemplateSpec):
    """The jitted distances of ``spec``'s weights (one per spec; JAX compiles it once per shape)."""
    import jax

    from ..kernels import templates as kt

    return jax.jit(lambda ha, ta, hb, tb: kt.pairwise_distances(ha, ta, hb, tb, spec.w_surface, spec.w_other,
                                                                batch_size=_ROWS))


@dataclass
class TemplateLibrary:
    """Templates of executed grasps (L entries).

    Attributes:
      spec: the :class:`TemplateSpec` every entry (and every candidate) is sampled with.
      gripper: :func:`gripper_key` of the gripper the grasps were executed with.
      heights: (L, n, n) float32; types: (L, n, n) int8 (kernels.templates).
      held: (L,) bool, the grasp held (a success) or not (a failure).
      pose: (L, 4, 4) the gripper's TCP pose in the entry's template frame.
      scale: metres, the similarity scale of :meth:`scores`.
    """

    spec: TemplateSpec
    gripper: str
    heights: np.ndarray
    types: np.ndarray
    held: np.ndarray
    pose: np.ndarray
    scale: float = DEFAULT_SCALE

    @classmethod
    def empty(cls, gripper, spec: TemplateSpec | None = None, *, scale: float = DEFAULT_SCALE) -> "TemplateLibrary":
        """A library of no entries for ``gripper`` (a gripper or its :func:`gripper_key`)."""
        spec = spec or TemplateSpec()
        n = spec.n
        return cls(spec, gripper if isinstance(gripper, str) else gripper_key(gripper),
                   np.zeros((0, n, n), np.float32), np.zeros((0, n, n), np.int8), np.zeros(0, bool),
                   np.zeros((0, 4, 4)), positive_number("scale", scale))

    def __len__(self) -> int:
        return len(self.held)

    def _check(self, templates: Templates, name: str = "templates") -> None:
        if not isinstance(templates, Templates):
            fail(name, "mjxgrasp.rankers.templates.Templates", type(templates).__name__)
        if templates.spec != self.spec:
            fail(name, f"templates of the library's spec {self.spec.to_dict()}", f"spec {templates.spec.to_dict()}")

    def _check_gripper(self, gripper) -> None:
        key = gripper if isinstance(gripper, str) else gripper_key(gripper)
        if key != self.gripper:
            fail("gripper", f"the library's gripper {self.gripper}", key)

    def add(self, templates: Templates, grasps: GraspSet, held, gripper) -> None:
        """Add one entry per template: executed with ``gripper``, the grasp ``grasps[templates.grasp]``
        (the pose kept relative to the template frame), ``held`` (T,) bool or one bool for all."""
        self._check(templates)
        self._check_gripper(gripper)
        if not isinstance(grasps, GraspSet):
            fail("grasps", "an mjxgrasp.GraspSet", type(grasps).__name__)
        held = np.broadcast_to(np.asarray(held, bool), (len(templates),))
        tcp = _transforms(grasps.rotation[templates.grasp], grasps.position[templates.grasp])
        frame = _transforms(templates.rotation, templates.origin)
        self.heights = np.concatenate([self.heights, templates.heights.astype(np.float32)])
        self.types = np.concatenate([self.types, templates.types.astype(np.int8)])
        self.held = np.concatenate([self.held, held])
        self.pose = np.concatenate([self.pose, np.linalg.inv(frame) @ tcp])

    def add_failure(self, templates: Templates, grasps: GraspSet, gripper) -> None:
        """Add the templates of failed grasps (a dropped or invalid trial): the next :meth:`scores`
        demote the candidates that look like them."""
        self.add(templates, grasps, False, gripper)

    def add_success(self, templates: Templates, grasps: GraspSet, gripper) -> None:
        """Add the templates of held grasps (demonstrations)."""
        self.add(templates, grasps, True, gripper)

    def distances(self, templates: Templates) -> np.ndarray:
        """(T, L) template distances of the candidates to every entry, metres."""
        import jax.numpy as jnp

        self._check(templates)
        if len(self) == 0:
            fail("library", "a library with at least one entry", "an empty library")
        t, size = len(templates), bucket(len(self), 64)
        rows = -(-max(t, 1) // _ROWS) * _ROWS
        n = self.spec.n
        ha = np.zeros((rows, n, n), np.float32)
        ta = np.zeros((rows, n, n), np.int8)
        ha[:t], ta[:t] = templates.heights, templates.types
        hb = np.zeros((size, n, n), np.float32)
        tb = np.zeros((size, n, n), np.int8)
        hb[:len(self)], tb[:len(self)] = self.heights, self.types
        d = _distance_kernel(self.spec)(jnp.asarray(ha), jnp.asarray(ta), jnp.asarray(hb), jnp.asarray(tb))
        return np.asarray(d)[:t, :len(self)]

    def _nearest(self, d: np.ndarray, held: bool) -> tuple[np.ndarray, np.ndarray]:
        """Per candidate, the smallest distance to entries of that outcome and the entry (-1: none)."""
        mine = self.held == held
        if not mine.any():
            return np.full(len(d), np.inf), np.full(len(d), -1)
        masked = np.where(mine[None, :], d, np.inf)
        best = np.argmin(masked, axis=1)
        return masked[np.arange(len(d)), best], best

    def _scores(self, templates: Templates) -> tuple[np.ndarray, np.ndarray]:
        """(T,) candidate scores (module docstring) and (T,) each one's nearest success (-1: none)."""
        d = self.distances(templates)
        success, entry = self._nearest(d, True)
        failure, _ = self._nearest(d, False)
        return np.exp(-success / self.scale) - np.exp(-failure / self.scale), entry

    def scores(self, templates: Templates) -> np.ndarray:
        """(T,) candidate scores (module docstring), in (-1, 1]."""
        return self._scores(templates)[0]

    def rank(self, templates: Templates, grasps: GraspSet, gripper) -> GraspSet:
        """The grasp hypotheses of the candidates' templates, best first: per candidate grasp (a row of
        ``grasps``), its best-scoring template (over the angles), its score (:meth:`scores`) and the
        pose of its nearest success placed in that template's frame (the candidate's own pose where
        the library holds no success)."""
        self._check_gripper(gripper)
        score, entry = self._scores(templates)
        rows = np.unique(templates.grasp)
        best = np.array([np.flatnonzero(templates.grasp == r)[np.argmax(score[templates.grasp == r])] for r in rows],
                        np.int64)
        position, rotation = grasps.position[rows].copy(), grasps.rotation[rows].copy()
        matched = entry[best] >= 0
        placed = _transforms(templates.rotation[best], templates.origin[best])[matched] @ self.pose[entry[best][matched]]
        position[matched], rotation[matched] = placed[:, :3, 3], placed[:, :3, :3]
        order = np.argsort(-score[best], kind="stable")
        return GraspSet(position=position[order], rotation=rotation[order], score=score[best][order],
                        frame=grasps.frame)

    def save(self, path, *, provenance: dict | None = None) -> None:
        """Write the library to ``path`` (a model file, :mod:`mjxgrasp.rankers.model_file`, with its
        spec, gripper and ``provenance``: where it was learnt from)."""
        write_model(path, {"kind": FILE_KIND, "spec": self.spec.to_dict(), "gripper": self.gripper,
                           "scale": self.scale, "provenance": provenance or {}},
                    {"heights": self.heights, "types": self.types, "held": self.held, "pose": self.pose})

    @classmethod
    def load(cls, path) -> "TemplateLibrary":
        """A library written by :meth:`save`."""
        what = "a template library written by TemplateLibrary.save"
        meta, arrays = read_model(path, what)
        check_kind(path, meta, FILE_KIND, what)
        return cls(TemplateSpec(**meta["spec"]), meta["gripper"], scale=meta["scale"],
                   **{k: arrays[k] for k in ("heights", "types", "held", "pose")})
