"""Speed of the box decomposition: JAX kernels against the plain NumPy baseline (``mjxgrasp bench boxes``).

The point sets are sampled from the surfaces of two shapes made of primitives (:func:`hammer`,
a box head on a cylinder handle, and :func:`l_shape`, two boxes), alternating, each turned by a
seeded random rotation and sampled with its own seed (:func:`object_points`; deterministic).
Measured, as median wall time:

* one object of :data:`SINGLE_POINTS` points (the first hammer): the JAX
  :func:`mjxgrasp.kernels.boxes.decompose` against :func:`mjxgrasp.bench.numpy_boxes.decompose`;
* for each batch size B, B objects of :data:`BATCH_POINTS` points each: the JAX
  :func:`mjxgrasp.kernels.boxes.decompose_batch` (one vmapped call) against a loop of the
  NumPy baseline over the B objects.

JAX runs on the default device (inputs already there, ``jax.block_until_ready``, no copy back
timed); its first call (compilation and one run) is reported apart from the timed calls.
Agreement of each case: the same number of boxes for every object, and each box's volume
(boxes paired by size) within :data:`VOLUME_TOLERANCE` of the object's total box volume.

On a 2-core CPU the JAX batch of 64 takes about 25 s a call (the NumPy loop about 8 s), so
the default run takes about two minutes there. Needs numpy, jax and trimesh (no mujoco, no
rerun).
"""

from __future__ import annotations

import os
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import trimesh

from ..kernels import boxes as kb
from . import common
from .common import Column, cpu_label, cpu_name, device_name, median_seconds, ratio_cell, timed_first_call
from .numpy_boxes import decompose as decompose_numpy

__all__ = ["hammer", "l_shape", "object_points", "decompose_jax", "agreement", "run", "format_table"]

SINGLE_POINTS, BATCH_POINTS = 10_000, 2_048
DEFAULT_BATCH_SIZES = (64,)
#: Quick mode: points of the single object, points per batch object and batch sizes.
QUICK_SINGLE_POINTS, QUICK_BATCH_POINTS, QUICK_BATCH_SIZES = 2_048, 512, (4,)
#: Timed calls per configuration: the single object, the JAX batch and the NumPy loop over a batch.
DEFAULT_REPEATS = {"single": 5, "jax_batch": 3, "numpy_batch": 1}
#: Largest difference of a box's volume between the backends, relative to the object's total.
VOLUME_TOLERANCE = 0.02


def hammer() -> trimesh.Trimesh:
    """A hammer (metres): a 120 x 40 x 40 mm box head across the top of a 260 mm handle of 12 mm radius."""
    head = trimesh.creation.box((0.12, 0.04, 0.04))
    head.apply_translation((0.0, 0.0, 0.14))
    return trimesh.util.concatenate([head, trimesh.creation.cylinder(radius=0.012, height=0.26, sections=32)])


def l_shape() -> trimesh.Trimesh:
    """An L (metres): a 200 x 40 x 40 mm bar and a 40 x 40 x 120 mm post standing on one of its ends."""
    post = trimesh.creation.box((0.04, 0.04, 0.12))
    post.apply_translation((0.08, 0.0, 0.08))
    return trimesh.util.concatenate([trimesh.creation.box((0.2, 0.04, 0.04)), post])


SHAPES = (hammer, l_shape)


def object_points(n_objects: int, n_points: int, seed: int = 0) -> np.ndarray:
    """Surface points of ``n_objects`` objects: (n_objects, n_points, 3) float32 metres.

    Object ``i`` is ``SHAPES[i % 2]`` turned by a random rotation (seed ``seed + i``) and
    sampled uniformly over its surface area with seed ``seed + i``.
    """
    out = np.empty((n_objects, n_points, 3), np.float32)
    for i in range(n_objects):
        q = np.random.default_rng(seed + i).normal(size=4)
        rotation = trimesh.transformations.quaternion_matrix(q / np.linalg.norm(q))[:3, :3]
        out[i] = SHAPES[i % len(SHAPES)]().sample(n_points, seed=seed + i) @ rotation.T
    return out


def _params():
    """The decomposition defaults as the JAX kernels' traced scalars (one compile for all calls)."""
    return (jnp.float32(kb.DEFAULT_GAIN), jnp.int32(kb.DEFAULT_MIN_POINTS), jnp.float32(kb.DEFAULT_RESOLUTION))


def decompose_jax(points) -> kb.Decomposition:
    """:func:`mjxgrasp.kernels.boxes.decompose` (defaults) of (N, 3) points, or
    :func:`~mjxgrasp.kernels.boxes.decompose_batch` of (B, N, 3); all points count. Blocks until done."""
    points = jnp.asarray(points, jnp.float32)
    fn = kb.decompose if points.ndim == 2 else kb.decompose_batch
    return jax.block_until_ready(fn(points, jnp.ones(points.shape[:-1], bool), *_params()))


def _jax_volumes(dec: kb.Decomposition) -> list[np.ndarray]:
    """Box volumes (k_i,) of each object of a (batched) JAX decomposition."""
    counts = np.atleast_1d(np.asarray(dec.count))
    half = np.asarray(dec.boxes.half_extents).reshape(len(counts), -1, 3)
    return [np.prod(2.0 * h[:k], axis=1) for h, k in zip(half, counts)]


def _numpy_volumes(boxes) -> np.ndarray:
    """Box volumes (k,) of one NumPy decomposition."""
    return np.array([np.prod(2.0 * half) for _, _, half, _ in boxes])


def agreement(jax_volumes: Sequence[np.ndarray], numpy_volumes: Sequence[np.ndarray]) -> tuple[bool, str]:
    """Do two decompositions of the same objects agree (module docstring)? ``(agree, note)``.

    Args:
      jax_volumes, numpy_volumes: per object, the volumes (k,) of its boxes (m^3).
    """
    n = len(jax_volumes)
    same = [len(a) == len(b) for a, b in zip(jax_volumes, numpy_volumes)]
    if not all(same):
        return False, f"box counts differ on {n - sum(same)}/{n} objects"
    worst = max(np.max(np.abs(np.sort(a) - np.sort(b))) / np.sum(a) for a, b in zip(jax_volumes, numpy_volumes))
    agree = bool(worst <= VOLUME_TOLERANCE)
    return agree, f"same box counts ({n}/{n}); volumes within {100 * worst:.2f}%" + ("" if agree else " (too far)")


def _median_and_result(fn: Callable[[], object], repeats: int):
    """(median wall time (s) of ``repeats`` calls of ``fn``, the last call's result)."""
    results = []
    return median_seconds(lambda: results.append(fn()), repeats), results[-1]


COLUMNS = (
    Column("case", 6, "<", lambda r: r["case"]),
    Column("backend", 7, "<", lambda r: r["backend"]),
    Column("device", 22, "<", lambda r: r["device"][:22]),
    Column("objects", 7, ">", lambda r: str(r["objects"])),
    Column("points", 6, ">", lambda r: str(r["points"])),
    Column("first s", 7, ">", lambda r: f"{r['compile_s']:.1f}" if r["backend"] == "jax" else "-"),
    Column("ms/object", 10, ">", lambda r: f"{r['ms_per_object']:.1f}"),
    Column("vs numpy", 8, ">", lambda r: ratio_cell(r["speedup_vs_numpy"])),
    Column("boxes", 5, ">", lambda r: str(r["boxes"])),
    Column("note", 0, "<", lambda r: r["note"]),
)


def format_table(rows: Sequence[dict]) -> str:
    """The rows of :func:`run` as a fixed-width text table."""
    return common.format_table(rows, COLUMNS)


def _case_rows(case: str, points: np.ndarray, reps: Callable[[str], int], say) -> list[dict]:
    """The NumPy and the JAX row of one case: (O, N, 3) ``points``, one object at a time in NumPy."""
    o, n = points.shape[:2]
    single = case == "single"
    call_np = lambda: [decompose_numpy(p) for p in points]                      # noqa: E731
    np_reps = reps("single" if single else "numpy_batch")
    np_s, np_boxes = _median_and_result(call_np, np_reps)
    device_points = jax.block_until_ready(jnp.asarray(points[0] if single else points))
    call_jax = lambda: decompose_jax(device_points)                            # noqa: E731
    compile_s = timed_first_call(call_jax)
    jax_reps = reps("single" if single else "jax_batch")
    jax_s, dec = _median_and_result(call_jax, jax_reps)
    jax_volumes = _jax_volumes(dec)
    agree, note = agreement(jax_volumes, [_numpy_volumes(b) for b in np_boxes])
    base = dict(case=case, objects=o, points=n, agree=agree)
    rows = [dict(base, backend="numpy", device=cpu_label(), ms_per_object=1e3 * np_s / o, speedup_vs_numpy=1.0,
                 repeats=np_reps, compile_s=0.0, boxes=sum(len(b) for b in np_boxes),
                 note="baseline, one object at a time"),
            dict(base, backend="jax", device=device_name(), ms_per_object=1e3 * jax_s / o,
                 speedup_vs_numpy=np_s / jax_s, repeats=jax_reps, compile_s=compile_s,
                 boxes=sum(len(v) for v in jax_volumes), note=note)]
    say(f"  {case} {o} x {n} points: numpy {1e3 * np_s:.0f} ms, jax {1e3 * jax_s:.0f} ms "
        f"(first call {compile_s:.1f} s); {note}")
    return rows


def run(quick: bool = False, batch_sizes: Sequence[int] | None = None, repeats: int | None = None,
        out: Callable[[str], object] | None = print) -> list[dict]:
    """Benchmark the box decomposition; prints a table through ``out`` and returns its rows.

    Args:
      quick: smoke-test mode (a few seconds plus two compilations): one timed call each,
        :data:`QUICK_SINGLE_POINTS` points for the single object, :data:`QUICK_BATCH_POINTS`
        per batch object, batch sizes :data:`QUICK_BATCH_SIZES` unless given.
      batch_sizes: objects per batch case (each compiles once, outside the timing); ``None``:
        :data:`DEFAULT_BATCH_SIZES` (64,).
      repeats: timed calls per configuration (median reported); ``None``: 5 for the single
        object, 3 for a JAX batch, 1 for the NumPy loop over a batch.
      out: a ``print``-like function for progress and the table, or None for silence.

    Returns:
      Two dicts per case (the single object, then each batch size), NumPy then JAX:
      ``case`` ("single" / "batch"), ``backend`` ("numpy" / "jax"), ``device``, ``objects``,
      ``points`` (per object), ``ms_per_object`` (median wall time over the objects),
      ``speedup_vs_numpy`` (NumPy time over this one's), ``repeats``, ``compile_s`` (first JAX
      call: compilation and one run; 0 for NumPy), ``boxes`` (boxes over all objects),
      ``agree`` (the case's two decompositions agree, module docstring) and ``note``.
    """
    say = out if out is not None else (lambda *_: None)
    sizes = [int(b) for b in (batch_sizes if batch_sizes is not None
                              else QUICK_BATCH_SIZES if quick else DEFAULT_BATCH_SIZES)]
    if not sizes or min(sizes) < 1:
        raise ValueError(f"batch_sizes: expected positive integers, got {batch_sizes!r}")
    if repeats is not None and (isinstance(repeats, bool) or int(repeats) != repeats or repeats < 1):
        raise ValueError(f"repeats: expected an integer >= 1 or None, got {repeats!r}")
    single_n, batch_n = (QUICK_SINGLE_POINTS, QUICK_BATCH_POINTS) if quick else (SINGLE_POINTS, BATCH_POINTS)

    def reps(kind: str) -> int:
        return 1 if quick else int(repeats) if repeats is not None else DEFAULT_REPEATS[kind]

    say(f"boxes benchmark: hammer / L-shape surface points, jax {jax.__version__} on {device_name()}; "
        f"CPU {cpu_name() or 'unknown'}, {os.cpu_count()} cores")
    rows = _case_rows("single", object_points(1, single_n), reps, say)
    batch_points = object_points(max(sizes), batch_n)
    for b in sizes:
        rows += _case_rows("batch", batch_points[:b], reps, say)
    say(format_table(rows))
    return rows


if __name__ == "__main__":
    run()
