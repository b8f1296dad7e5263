"""A labelled dataset's rows: one per trial, in Parquet shards (pyarrow), schema :data:`SCHEMA_VERSION`.

Columns (:func:`schema`): ``unit``, ``unit_id``, ``scene_id``, ``scene_seed``; ``object`` (index into
the scene's objects, -1 none), ``object_name`` and ``object_hash`` (:func:`object_hash`, "" for
none); ``gripper`` (name), ``gripper_kind`` (suction
| jaw), ``cup_diameter`` (m) and ``cup_vacuum`` (Pa), null for jaws, ``jaw_preset``; ``source`` and ``rank`` (0 = best)
and ``score``; the TCP's ``tcp_x/y/z`` (m, world) and ``tcp_qw/qx/qy/qz``, the ``approach_x/y/z``
unit vector; ``label`` (held | dropped | invalid), ``reason`` (why invalid, "" otherwise),
``time_held`` (s), ``slip`` (m), ``peak_force`` (N), the object's ``final_x/y/z`` (m) and
``final_qw/qx/qy/qz`` at the end; ``robustness`` (fraction of the perturbed copies held) and
``copies_held`` (null without perturbation); ``engine`` (mujoco | mjx-jax | mjx-warp) and
``version`` (mjxgrasp's).
"""

from __future__ import annotations

import hashlib

import numpy as np

from ..files import atomic_path
from ..outcomes import HELD, LABELS, REASONS
from ..rotations import matrix_to_quat

__all__ = ["SCHEMA_VERSION", "object_hash", "schema", "unit_table", "write_shard"]

#: Bumped whenever a column changes meaning, type or name.
SCHEMA_VERSION = 1

_COLUMNS = [("unit", "int32"), ("unit_id", "string"), ("scene_id", "string"), ("scene_seed", "int32"),
            ("object", "int16"), ("object_name", "string"), ("object_hash", "string"), ("gripper", "string"), ("gripper_kind", "string"),
            ("cup_diameter", "float32"), ("cup_vacuum", "float32"), ("jaw_preset", "string"), ("source", "string"), ("rank", "int32"),
            ("score", "float32")] + [(f"tcp_{a}", "float32") for a in ("x", "y", "z", "qw", "qx", "qy", "qz")] + [
            (f"approach_{a}", "float32") for a in "xyz"] + [
            ("label", "string"), ("reason", "string"), ("time_held", "float32"), ("slip", "float32"),
            ("peak_force", "float32")] + [(f"final_{a}", "float32") for a in ("x", "y", "z", "qw", "qx", "qy", "qz")] + [
            ("robustness", "float32"), ("copies_held", "int16"), ("engine", "string"), ("version", "string")]


def schema():
    """The pyarrow schema of a shard (module docstring), with its version in the metadata."""
    import pyarrow as pa

    return pa.schema([(name, getattr(pa, kind)()) for name, kind in _COLUMNS],
                     metadata={"mjxgrasp.schema_version": str(SCHEMA_VERSION)})


def object_hash(obj) -> str:
    """16 hex digits of SHA-256 over an object's shape, size, mass, friction and mesh (vertices, faces)."""
    h = hashlib.sha256(f"{obj.shape}:{tuple(map(float, obj.size))}:{obj.mass!r}:{obj.friction!r}".encode())
    if obj.mesh is not None:
        h.update(np.ascontiguousarray(obj.mesh.vertices, np.float64).tobytes())
        h.update(np.ascontiguousarray(obj.mesh.faces, np.int64).tobytes())
    return h.hexdigest()[:16]


def _outcome_columns(out, n: int) -> dict:
    """The outcome columns of ``n`` rows (``out`` None: none ran)."""
    import pyarrow as pa

    if out is None:
        return {"label": [], "reason": [], **{k: [] for k in ("time_held", "slip", "peak_force", "robustness",
                                                               "copies_held")},
                **{f"final_{a}": [] for a in ("x", "y", "z", "qw", "qx", "qy", "qz")}}
    columns = {"label": [LABELS[i] for i in out.label], "reason": [REASONS[i] for i in out.reason],
               "time_held": out.time_held.astype(np.float32), "slip": out.slip.astype(np.float32),
               "peak_force": out.peak_force.astype(np.float32),
               **{f"final_{a}": out.final_pose[:, k].astype(np.float32)
                  for k, a in enumerate(("x", "y", "z", "qw", "qx", "qy", "qz"))}}
    if out.copies is None:
        columns["robustness"] = pa.nulls(n, pa.float32())
        columns["copies_held"] = pa.nulls(n, pa.int16())
    else:
        k = len(out.copies) // max(n, 1)
        held = (out.copies.label == HELD).reshape(n, k).sum(axis=1)
        columns["robustness"] = pa.array(out.robustness, pa.float32(), mask=np.isnan(out.robustness))
        columns["copies_held"] = held.astype(np.int16)
    return columns


def unit_table(result):
    """The rows of a :class:`mjxgrasp.jobs.units.UnitResult` as a pyarrow Table (zero rows where the
    source proposed nothing)."""
    import pyarrow as pa

    from .. import __version__

    unit, grasps, out = result.unit, result.grasps, result.outcomes
    n = 0 if out is None else len(grasps)
    objects = result.scene.objects
    obj = np.full(n, -1, np.int16) if out is None else out.object.astype(np.int16)
    hashes = [object_hash(o) for o in objects]
    quat = matrix_to_quat(grasps.rotation[:n]) if n else np.zeros((0, 4))
    g = unit.gripper
    columns = {
        "unit": np.full(n, unit.index, np.int32), "unit_id": [unit.id] * n, "scene_id": [unit.scene_id] * n,
        "scene_seed": np.full(n, unit.seed, np.int32), "object": obj,
        "object_name": [objects[i].name if i >= 0 else "" for i in obj],
        "object_hash": [hashes[i] if i >= 0 else "" for i in obj], "gripper": [g.name] * n,
        "gripper_kind": [g.kind] * n,
        "cup_diameter": pa.array([g.diameter if g.kind == "suction" else None] * n, pa.float32()),
        "cup_vacuum": pa.array([g.vacuum if g.kind == "suction" else None] * n, pa.float32()),
        "jaw_preset": [g.preset if g.kind == "jaw" else ""] * n, "source": [unit.source.kind] * n,
        "rank": np.arange(n, dtype=np.int32), "score": grasps.score[:n].astype(np.float32),
        **{f"tcp_{a}": grasps.position[:n, k].astype(np.float32) for k, a in enumerate("xyz")},
        **{f"tcp_{a}": quat[:, k].astype(np.float32) for k, a in enumerate(("qw", "qx", "qy", "qz"))},
        **{f"approach_{a}": grasps.approach[:n, k].astype(np.float32) for k, a in enumerate("xyz")},
        **_outcome_columns(out, n),
        "engine": [out.engine if out is not None else ""] * n, "version": [__version__] * n,
    }
    return pa.Table.from_pydict(columns, schema=schema())


def write_shard(path, table) -> None:
    """Write ``table`` as a Parquet file at ``path``, through a temporary name (flushed, renamed)."""
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
