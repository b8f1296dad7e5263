"""Speed of template matching: candidates x library distances, JAX against NumPy (``mjxgrasp bench templates``).

The seed's template library matched T candidate templates against L library templates in 7-30 s
per object on a PR2; the target here is 10,000 x 10,000 templates of 20 x 20 cells in <= 50 ms on
one H100. The templates are synthetic (:func:`synthetic_templates`: seeded random heights within
the reach and random cell types; the cost does not depend on the content). Measured, as median
wall time of a call: the JAX :func:`mjxgrasp.kernels.templates.pairwise_distances` (jitted, on the
default device, inputs already there, blocked until done, no copy back timed; its first call,
compilation and one run, reported apart) and the NumPy baseline
:func:`mjxgrasp.bench.numpy_templates.pairwise_distances` on the CPU. Agreement: the largest
difference of the two distance matrices (m), checked against :data:`TOLERANCE`.

Sizes: ``batch_sizes`` are the candidate counts, each matched against a library of the same size
(N x N); default :data:`DEFAULT_SIZES` (10,000), quick :data:`QUICK_SIZES`. The NumPy baseline of
10,000 x 10,000 takes minutes on a CPU; on CPUs run smaller sizes and compare the ratios.
"""

from __future__ import annotations

import os
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..kernels import templates as kt
from . import common
from .common import Column, cpu_label, cpu_name, device_name, median_seconds, ratio_cell, timed_first_call
from .numpy_templates import pairwise_distances as distances_numpy

__all__ = ["synthetic_templates", "run", "format_table"]

DEFAULT_SIZES, QUICK_SIZES = (10_000,), (256,)
CELLS, REACH, W_SURFACE, W_OTHER = 20, 0.05, 1.0, 0.25
#: Metres: the largest difference of a distance between JAX (float32, other summation order) and NumPy.
TOLERANCE = 1e-5
#: Timed calls per backend (median reported).
DEFAULT_REPEATS = {"jax": 5, "numpy": 1}
#: Candidate rows per batch of the JAX kernel (memory: rows x L x cells^2 floats).
ROWS = 16


def synthetic_templates(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` templates: heights (n, CELLS, CELLS) float32 uniform in [-REACH, REACH], types int8 uniform."""
    rng = np.random.default_rng(seed)
    heights = rng.uniform(-REACH, REACH, (n, CELLS, CELLS)).astype(np.float32)
    return heights, rng.integers(0, 4, (n, CELLS, CELLS)).astype(np.int8)


_distances_jax = jax.jit(lambda ha, ta, hb, tb: kt.pairwise_distances(ha, ta, hb, tb, W_SURFACE, W_OTHER,
                                                                      batch_size=ROWS))

COLUMNS = (
    Column("backend", 7, "<", lambda r: r["backend"]),
    Column("device", 22, "<", lambda r: r["device"][:22]),
    Column("candidates", 10, ">", lambda r: str(r["candidates"])),
    Column("library", 7, ">", lambda r: str(r["library"])),
    Column("first s", 7, ">", lambda r: f"{r['compile_s']:.1f}" if r["backend"] == "jax" else "-"),
    Column("ms/call", 9, ">", lambda r: f"{r['ms']:.1f}"),
    Column("vs numpy", 8, ">", lambda r: ratio_cell(r["speedup_vs_numpy"])),
    Column("note", 0, "<", lambda r: r["note"]),
)


def format_table(rows: Sequence[dict]) -> str:
    """The rows of :func:`run` as a fixed-width text table."""
    return common.format_table(rows, COLUMNS)


def run(quick: bool = False, batch_sizes: Sequence[int] | None = None, repeats: int | None = None,
        out: Callable[[str], object] | None = print) -> list[dict]:
    """Benchmark template matching; prints a table through ``out`` and returns its rows: per size,
    a NumPy row then a JAX row with ``backend``, ``device``, ``candidates``, ``library``, ``ms``
    (median wall time of one call), ``speedup_vs_numpy``, ``repeats``, ``compile_s`` (JAX's first
    call), ``max_difference`` (m), ``agree`` and ``note``."""
    say = out if out is not None else (lambda *_: None)
    sizes = [int(b) for b in (batch_sizes if batch_sizes is not None else QUICK_SIZES if quick else DEFAULT_SIZES)]
    if not sizes or min(sizes) < 1:
        raise ValueError(f"batch_sizes: expected positive integers, got {batch_sizes!r}")
    if repeats is not None and (isinstance(repeats, bool) or int(repeats) != repeats or repeats < 1):
        raise ValueError(f"repeats: expected an integer >= 1 or None, got {repeats!r}")
    say(f"templates benchmark: {CELLS} x {CELLS} cells, jax {jax.__version__} on {device_name()}; "
        f"CPU {cpu_name() or 'unknown'}, {os.cpu_count()} cores")
    rows = []
    for size in sizes:
        ha, ta = synthetic_templates(size, seed=0)
        hb, tb = synthetic_templates(size, seed=1)
        np_reps = 1 if quick else int(repeats or DEFAULT_REPEATS["numpy"])
        jax_reps = 1 if quick else int(repeats or DEFAULT_REPEATS["jax"])
        result = []
        np_s = median_seconds(lambda: result.append(distances_numpy(ha, ta, hb, tb, W_SURFACE, W_OTHER)), np_reps)
        args = jax.block_until_ready([jnp.asarray(a) for a in (ha, ta, hb, tb)])
        compile_s = timed_first_call(lambda: jax.block_until_ready(_distances_jax(*args)))
        jax_s = median_seconds(lambda: jax.block_until_ready(_distances_jax(*args)), jax_reps)
        worst = float(np.max(np.abs(np.asarray(_distances_jax(*args)) - result[-1])))
        agree = worst <= TOLERANCE
        note = f"max difference {worst:.1e} m" + ("" if agree else " (too far)")
        base = dict(candidates=size, library=size, max_difference=worst, agree=agree)
        rows += [dict(base, backend="numpy", device=cpu_label(), ms=1e3 * np_s, speedup_vs_numpy=1.0,
                      repeats=np_reps, compile_s=0.0, note="baseline, 16 candidates at a time"),
                 dict(base, backend="jax", device=device_name(), ms=1e3 * jax_s, speedup_vs_numpy=np_s / jax_s,
                      repeats=jax_reps, compile_s=compile_s, note=note)]
        say(f"  {size} x {size}: numpy {1e3 * np_s:.0f} ms, jax {1e3 * jax_s:.1f} ms (first call {compile_s:.1f} s); {note}")
    say(format_table(rows))
    return rows


if __name__ == "__main__":
    run()
