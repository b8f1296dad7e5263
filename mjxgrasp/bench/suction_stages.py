"""Where the suction heuristic's time goes: its stages one at a time (``mjxgrasp bench suction-stages``).

The heuristic (:func:`mjxgrasp.kernels.suction.suction_image`) is a chain of kernels. Each
stage here is that chain's kernel jitted and vmapped on its own, fed with what the stages
before it computed on the images of :func:`mjxgrasp.bench.suction.scene_batch` (default
settings, 20 mm cup), so that its compile time (first call) and its run time (median, inputs on
the device, ``jax.block_until_ready``) can be read per batch size:

``inpaint`` (push-pull and 32 harmonic sweeps), ``normals`` (the 7 x 7 plane fit), ``quality``
(the A x A consistency flags and T iterations), ``density`` (observed share of each A x A
window), ``score`` (the centring distance transform and the score map), ``candidates`` (local
maxima and the top ``max_candidates`` of the image), ``footprint`` (each candidate's normal refit
under the cup), ``ray check`` (the rim rays and the approach column), ``prune`` (the greedy
suppression), and last the ``whole`` heuristic as one program (``suction_batch``): the sum of
the stages against the whole shows what fusing them across stages buys, and a stage far over
its share is where to look. Stages run in this order, the whole last, each row printed as it
is measured (a compile that does not end shows as the last row missing).

Needs only numpy and jax (no mujoco, no rerun).
"""

from __future__ import annotations

import functools
import os
from typing import Callable, Sequence

import jax
import jax.numpy as jnp

from ..grippers import SuctionCup
from ..kernels import depth as kd
from ..kernels import suction as ks
from . import common
from .common import Column, device_name, median_seconds, timed_first_call
from .suction import DEFAULT_REPEATS, QUICK_SHRINK, scene_batch

__all__ = ["STAGES", "run", "format_table"]

STAGES = ("inpaint", "normals", "quality", "density", "score", "candidates", "footprint", "ray check", "prune",
          "whole")
A, T, MAX_CANDIDATES = 5, 5, 256

COLUMNS = (
    Column("stage", 10, "<", lambda r: r["stage"]),
    Column("device", 22, "<", lambda r: r["device"][:22]),
    Column("batch", 5, ">", lambda r: str(r["batch"])),
    Column("ms/image", 10, ">", lambda r: f"{r['ms_per_image']:.3f}"),
    Column("share", 6, ">", lambda r: f"{100 * r['share']:.0f}%" if r["stage"] != "whole" else "-"),
    Column("first s", 7, ">", lambda r: f"{r['compile_s']:.1f}"),
)


def format_table(rows: Sequence[dict]) -> str:
    """The rows of :func:`run` as a fixed-width text table."""
    return common.format_table(rows, COLUMNS)


def _measure(depth, intrinsics, mask, params, time_stage) -> None:
    """Run the heuristic's chain stage by stage on a batch, each stage through
    ``time_stage(name, function, *arguments)``, which times it and returns its output: the
    input of the stages after it."""
    vm = jax.vmap

    def quality(n, o):
        return ks.quality_of_planes(n, o, params.c, A, T)

    def density(o):
        return kd.box_mean(o.astype(jnp.float32), A)

    def score(q, o, dens, m):
        return ks.score_map(q, ks.centring_region(q, params.floor, o, dens, m))

    def candidates(s, q, o, dens, m):
        eligible = m & o & (dens >= ks.CANDIDATE_OBSERVED_FRACTION) & (q >= params.floor) & ks.local_maxima(s, A)
        return jax.lax.top_k(jnp.where(eligible, s, -jnp.inf).reshape(-1), MAX_CANDIDATES)

    def prune(p, v):
        return ks.prune_by_distance(p, v, 2.0 * params.cup_radius)

    footprint = vm(vm(ks.footprint_normal, in_axes=(0, 0, None, None, None)), in_axes=(0, 0, 0, 0, None))
    ray = vm(vm(ks.ray_check, in_axes=(0, 0, None, None, None, None)), in_axes=(0, 0, 0, 0, 0, None))
    whole = functools.partial(ks.suction_batch, A=A, T=T, max_candidates=MAX_CANDIDATES, with_maps=False)

    observed = vm(kd.observed_mask)(depth)
    filled = time_stage("inpaint", vm(kd.inpaint), depth)
    normals, points = time_stage("normals", vm(kd.normal_planes), filled, intrinsics)     # (B, H, W) planes
    q = time_stage("quality", vm(quality), normals, observed)
    dens = time_stage("density", vm(density), observed)
    s = time_stage("score", vm(score), q, observed, dens, mask)
    top, idx = time_stage("candidates", vm(candidates), s, q, observed, dens, mask)
    w = depth.shape[2]
    take = vm(lambda planes, i: kd.planes_at(planes, i // w, i % w))
    pos, surface = take(points, idx), points[2]
    nrm = time_stage("footprint", footprint, pos, take(normals, idx), surface, intrinsics, params.cup_radius)
    time_stage("ray check", ray, pos, nrm, surface, dens >= ks.RIM_OBSERVED_FRACTION, intrinsics, params)
    time_stage("prune", vm(prune), pos, jnp.isfinite(top))
    time_stage("whole", whole, depth, intrinsics, mask, params)


def run(batch_sizes: Sequence[int] = (1, 64), repeats: int | None = None, width: int = 640, height: int = 480,
        out: Callable[[str], object] | None = print, quick: bool = False) -> list[dict]:
    """Time every stage (module docstring) at each batch size; prints the rows as they come and
    the table through ``out``, and returns the rows.

    Args:
      batch_sizes: images per call (each stage compiles once per size, outside its timing).
      repeats: timed calls per stage (median); None: 10 up to batch 4, else 3.
      width, height: image size in pixels.
      quick: one timed call each, images 4x smaller a side (a smoke run).

    Returns:
      One dict per (batch, stage): ``stage``, ``device``, ``batch``, ``ms_per_image``, ``share``
      (of the sum of the stages at that batch; the whole: 1), ``compile_s`` (first call), ``repeats``.
    """
    say = out if out is not None else (lambda *_: None)
    batch_sizes = [int(b) for b in batch_sizes]
    if not batch_sizes or min(batch_sizes) < 1:
        raise ValueError(f"batch_sizes: expected positive integers, got {batch_sizes!r}")
    if quick:
        width, height = max(16, width // QUICK_SHRINK), max(16, height // QUICK_SHRINK)
    cup = SuctionCup()
    params = ks.SuctionParams(c=jnp.float32(0.9), floor=jnp.float32(0.5), cup_radius=jnp.float32(cup.radius),
                              lip_tolerance=jnp.float32(cup.lip_tolerance),
                              column_height=jnp.float32(cup.column_height))
    depth, intrinsics, mask = scene_batch(max(batch_sizes), width, height)
    device = device_name()
    say(f"suction stages: {width}x{height} packaged-food depth, jax {jax.__version__} on {device}, "
        f"{os.cpu_count()} CPU cores")
    rows = []
    for b in batch_sizes:
        n_reps = 1 if quick else int(repeats) if repeats is not None else DEFAULT_REPEATS[
            "jax_small" if b <= 4 else "jax_large"]
        batch_rows = []

        def time_stage(name, fn, *args):
            compiled = jax.jit(fn)
            call = lambda: jax.block_until_ready(compiled(*args))  # noqa: E731
            first = timed_first_call(call)
            per_image = median_seconds(call, n_reps) / b
            batch_rows.append(dict(stage=name, device=device, batch=b, ms_per_image=1e3 * per_image, share=1.0,
                                   compile_s=first, repeats=n_reps))
            say(f"  batch {b} {name}: {1e3 * per_image:.3f} ms/image (first call {first:.1f} s)")
            return call()

        _measure(*(jnp.asarray(x[:b]) for x in (depth, intrinsics, mask)), params, time_stage)
        total = sum(r["ms_per_image"] for r in batch_rows if r["stage"] != "whole")
        for r in batch_rows[:-1]:
            r["share"] = r["ms_per_image"] / total
        rows += batch_rows
    say(format_table(rows))
    return rows
