"""A labelled dataset's rows: one per trial, in Parquet shards (pyarrow), schema :data:`SCHEMA_VERSION`.

Columns (:func:`schema`): ``unit``, ``unit_id``, ``scene_id``, ``scene_seed``; ``object`` (index into
the scene's objects, -1 none) and ``object_name``; ``gripper`` (name), ``gripper_kind`` (suction
| jaw), ``cup_diameter`` (m, null for jaws), ``jaw_preset``; ``source`` and ``rank`` (0 = best)
and ``score``; the TCP's ``tcp_x/y/z`` (m, world) and ``tcp_qw/qx/qy/qz``, the ``approach_x/y/z``
unit vector; ``label`` (held | dropped | invalid), ``reason`` (why invalid, "" otherwise),
``time_held`` (s), ``slip`` (m), ``peak_force`` (N); ``engine`` and ``version`` (mjxgrasp's).
"""

from __future__ import annotations

import numpy as np

from ..files import atomic_path
from ..outcomes import LABELS, REASONS

__all__ = ["SCHEMA_VERSION", "schema", "unit_table", "write_shard"]

#: Bumped whenever a column changes meaning, type or name.
SCHEMA_VERSION = 1

_COLUMNS = [("unit", "int32"), ("unit_id", "string"), ("scene_id", "string"), ("scene_seed", "int32"),
            ("object", "int16"), ("object_name", "string"), ("gripper", "string"), ("gripper_kind", "string"),
            ("cup_diameter", "float32"), ("jaw_preset", "string"), ("source", "string"), ("rank", "int32"),
            ("score", "float32")] + [(f"tcp_{a}", "float32") for a in ("x", "y", "z", "qw", "qx", "qy", "qz")] + [
            (f"approach_{a}", "float32") for a in "xyz"] + [
            ("label", "string"), ("reason", "string"), ("time_held", "float32"), ("slip", "float32"),
            ("peak_force", "float32"), ("engine", "string"), ("version", "string")]


def schema():
    """The pyarrow schema of a shard (module docstring), with its version in the metadata."""
    import pyarrow as pa

    return pa.schema([(name, getattr(pa, kind)()) for name, kind in _COLUMNS],
                     metadata={"mjxgrasp.schema_version": str(SCHEMA_VERSION)})


def _quaternions(rotation: np.ndarray) -> np.ndarray:
    """(N, 4) w, x, y, z of (N, 3, 3) rotation matrices."""
    import mujoco

    out = np.zeros((len(rotation), 4))
    for q, r in zip(out, np.asarray(rotation, np.float64)):
        mujoco.mju_mat2Quat(q, r.reshape(-1))
    return out


def unit_table(result):
    """The rows of a :class:`mjxgrasp.jobs.units.UnitResult` as a pyarrow Table (zero rows where the
    source proposed nothing)."""
    import pyarrow as pa

    from .. import __version__

    unit, grasps, out = result.unit, result.grasps.compact(), result.outcomes
    n = 0 if out is None else len(grasps)
    names = [o.name for o in result.scene.objects]
    obj = np.full(n, -1, np.int16) if out is None else out.object.astype(np.int16)
    quat = _quaternions(grasps.rotation[:n]) if n else np.zeros((0, 4))
    g = unit.gripper
    columns = {
        "unit": np.full(n, unit.index, np.int32), "unit_id": [unit.id] * n, "scene_id": [unit.scene_id] * n,
        "scene_seed": np.full(n, unit.seed, np.int32), "object": obj,
        "object_name": [names[i] if i >= 0 else "" for i in obj], "gripper": [g.name] * n,
        "gripper_kind": [g.kind] * n,
        "cup_diameter": pa.array([g.diameter if g.kind == "suction" else None] * n, pa.float32()),
        "jaw_preset": [g.preset if g.kind == "jaw" else ""] * n, "source": [unit.source.kind] * n,
        "rank": np.arange(n, dtype=np.int32), "score": grasps.score[:n].astype(np.float32),
        **{f"tcp_{a}": grasps.position[:n, k].astype(np.float32) for k, a in enumerate("xyz")},
        **{f"tcp_{a}": quat[:, k].astype(np.float32) for k, a in enumerate(("qw", "qx", "qy", "qz"))},
        **{f"approach_{a}": grasps.approach[:n, k].astype(np.float32) for k, a in enumerate("xyz")},
        "label": [] if out is None else [LABELS[i] for i in out.label],
        "reason": [] if out is None else [REASONS[i] for i in out.reason],
        "time_held": np.zeros(0, np.float32) if out is None else out.time_held.astype(np.float32),
        "slip": np.zeros(0, np.float32) if out is None else out.slip.astype(np.float32),
        "peak_force": np.zeros(0, np.float32) if out is None else out.peak_force.astype(np.float32),
        "engine": [out.engine if out is not None else ""] * n, "version": [__version__] * n,
    }
    return pa.Table.from_pydict(columns, schema=schema())


def write_shard(path, table) -> None:
    """Write ``table`` as a Parquet file at ``path``, through a temporary name (flushed, renamed)."""
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
