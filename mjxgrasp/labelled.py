"""Labelled grasps: one record per trial that joins the grasp and its outcome, written and read back.

A record (a JSON-ready dict) holds the grasp's row of a :class:`mjxgrasp.GraspSet` (``row``,
``valid``, ``position``, ``approach``, ``rotation``, ``score``, ``uv``, ``frame``) and its
:class:`mjxgrasp.Outcomes` row (:meth:`~mjxgrasp.Outcomes.to_records`: label, object, time
held, slip, peak force, final pose, robustness where computed) and ``engine``, the engine that
labelled it. :func:`read_labelled` gives back the GraspSet and the Outcomes, row for row.
"""

from __future__ import annotations

import numpy as np

from ._checks import fail
from .files import write_json
from .grasps import GraspSet
from .io import read_json
from .outcomes import Outcomes

__all__ = ["labelled_records", "read_labelled", "write_labelled", "load_labelled"]

_GRASP_KEYS = ("row", "valid", "position", "approach", "rotation", "score", "uv", "frame")


def labelled_records(grasps: GraspSet, outcomes: Outcomes) -> list[dict]:
    """One record per row of ``grasps`` and ``outcomes`` (the same N rows, padding included)."""
    if not isinstance(grasps, GraspSet) or not isinstance(outcomes, Outcomes):
        fail("grasps, outcomes", "an mjxgrasp.GraspSet and its mjxgrasp.Outcomes",
             f"{type(grasps).__name__}, {type(outcomes).__name__}")
    if len(grasps) != len(outcomes):
        fail("outcomes", f"{len(grasps)} rows, one per grasp", f"{len(outcomes)} rows")
    records = []
    for i, outcome in enumerate(outcomes.to_records()):
        uv = grasps.uv[i]
        records.append({"row": i, "valid": bool(grasps.valid[i]), "position": grasps.position[i].tolist(),
                        "approach": grasps.approach[i].tolist(), "rotation": grasps.rotation[i].tolist(),
                        "score": float(grasps.score[i]) if np.isfinite(grasps.score[i]) else None,
                        "uv": None if np.any(np.isnan(uv)) else uv.tolist(), "frame": grasps.frame,
                        **{k: v for k, v in outcome.items() if k != "row"}, "engine": outcomes.engine})
    return records


def read_labelled(records) -> tuple[GraspSet, Outcomes]:
    """The GraspSet and the Outcomes of :func:`labelled_records`' records (rows in record order)."""
    records = list(records)
    for i, r in enumerate(records):
        missing = [k for k in _GRASP_KEYS if not isinstance(r, dict) or k not in r]
        if missing:
            fail("records", f"labelled records with {', '.join(_GRASP_KEYS)}", f"record {i} without {missing}")
    grasps = GraspSet.from_records(records)            # non-numbers named by field and row there
    engines = {r.get("engine") for r in records}
    return grasps, Outcomes.from_records(records, engine=engines.pop() if len(engines) == 1 else None)


def write_labelled(path, grasps: GraspSet, outcomes: Outcomes) -> None:
    """Write :func:`labelled_records` to ``path`` as a JSON list (strict JSON, through a temporary
    file: :func:`mjxgrasp.files.write_json`)."""
    write_json(path, labelled_records(grasps, outcomes))


def load_labelled(path) -> tuple[GraspSet, Outcomes]:
    """:func:`read_labelled` of a file written by :func:`write_labelled`."""
    return read_labelled(read_json(path, "path", "labelled-grasps JSON file"))
