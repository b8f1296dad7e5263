"""Speed of grasp trials: MJX (vmapped, any JAX device) against MuJoCo C on every core (``mjxgrasp bench rollout``).

The trials are the **standard set** (:func:`standard_trials`): the suction candidates of the
default scene (:meth:`mjxgrasp.Scene.packaged_food`, 6 objects, seed 0, on its tray) from the
heuristic on the overhead camera (dense: no pruning), each with its robustness copies
(:class:`mjxgrasp.Perturbation` defaults, seed 0) so that any number of distinct trials can be
drawn (a set drawn for n trials holds ceil(n / :data:`BASE_CANDIDATES`) - 1 copies of each
candidate, so sets drawn for different n share their candidates, not their copies: engines are
compared on one draw), in the default suction trial (``trials.protocol.SUCTION_CONFIG``, 2.31 s of simulated time,
1,155 steps of 2 ms). The candidates are computed on the CPU whatever the default JAX device:
drawn on GPUs the set was not the same from one run to the next (MuJoCo C's label counts of the
first 512 trials differed by 6 no-contact trials between two H100 runs, under contact rules
that could not change them), so rows could not be rechecked on another machine. Measured:

* MuJoCo C (:func:`mjxgrasp.trials.mujoco_engine.run_trials`) on ``os.cpu_count()`` worker
  processes, on the first ``c_trials`` trials (default 32 per core): the baseline, ratio 1.0;
* MJX (:func:`mjxgrasp.trials.mjx_engine.run_trials_mjx`) for each implementation (``impls``) and
  trial count B, on the first B trials, in chunks of
  :func:`~mjxgrasp.trials.mjx_engine.default_batch_size` (on a GPU B itself up to 4,096 for
  ``jax``, larger B as chunks of 4,096 with the same compiled program; up to 16,384 for
  ``warp``): the first call (compilation, when the chunk size is new, and one run) is reported
  apart, the timed one is the second call; trials/s = B / its wall time (and, as speed targets
  are set, in trials of 2 s simulated time: x duration / 2 s);
* label agreement, per MJX row: its labels against MuJoCo C's on the first ``agreement``
  trials (>= 98% expected).

``quick`` mode (a smoke run on any machine) uses :func:`small_trials` instead: one box and
one cylinder on a table and a short trial, a few trials each.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from typing import Callable, Sequence

import jax
import numpy as np

from . import common
from .._checks import int_at_least
from .common import Column, cpu_label, cpu_name, device_name, ratio_cell

__all__ = ["DEFAULT_BATCH_SIZES", "standard_trials", "small_trials", "agreement", "run", "format_table"]

DEFAULT_BATCH_SIZES = (1024, 4096, 16384)
QUICK_BATCH_SIZES = (4,)
#: Default MJX trial counts on a CPU-only JAX (MJX steps the default scene at ~60 steps/s per
#: trial on a CPU core: 1,024 trials would take hours there).
CPU_BATCH_SIZES = (8,)
#: The ``impl`` of the rows with the neighbours fixed (:func:`run`'s ``fix_neighbours``).
FIXED_IMPL = "warp-fixed"
#: Distinct candidates of the standard set before robustness copies.
BASE_CANDIDATES = 128


def _tiled(scene, cup, base, n: int, config, seed: int):
    """``n`` trials: ``base`` first, then its perturbed copies, copy-major (all grasps' copy 0, then
    copy 1, ...); ``ceil(n / len(base)) - 1`` copies of each drawn at once, so the copies depend on ``n``."""
    import mjxgrasp as mg

    k = max(1, int(np.ceil(n / len(base))) - 1)
    copies, scales = mg.Perturbation(n=k).draw(base, seed)
    order = np.arange(len(copies)).reshape(len(base), k).T.ravel()       # copy-major
    grasps = mg.GraspSet.concatenate([base, copies.take(order)]).take(np.arange(n))
    return scene, cup, grasps, np.concatenate([np.ones((len(base), 3)), scales[order]])[:n], config


def standard_trials(n: int, seed: int = 0):
    """``(scene, cup, grasps, scales, config)``: ``n`` trials of the standard set drawn for ``n``
    (module docstring: a prefix of a larger draw shares its candidates, not its copies)."""
    import mjxgrasp as mg
    from ..candidates.suction import scene_suction_grasps

    scene = mg.Scene.packaged_food(6, seed=0)
    cup = mg.SuctionCup()
    with jax.default_device(jax.devices("cpu")[0]):          # the same candidates, in the same order, on any machine
        base = scene_suction_grasps(scene, cup, BASE_CANDIDATES, seed=seed, prune=False)
    from ..trials.protocol import SUCTION_CONFIG

    return _tiled(scene, cup, base, n, SUCTION_CONFIG, seed)


#: The short trial of :func:`small_trials` (0.5 s lift and shake-free: a smoke test, not a label set).
def _small_config():
    from ..trials.protocol import TrialConfig

    return TrialConfig(shake=(), settle_time=0.01, clearance=0.01, close_time=0.1, lift_height=0.03,
                       lift_speed=0.3, hold_time=0.05, press=0.002)


def small_trials(n: int, seed: int = 0):
    """``(scene, cup, grasps, scales, config)``: ``n`` suction trials on a box and a cylinder on a
    table (top faces: the box centred and off-centre, the cylinder centred; then copies), for
    quick runs and CPU tests."""
    import mjxgrasp as mg

    objects = (mg.Object.box((0.03, 0.025, 0.02), mass=0.2, name="box"),
               mg.Object.cylinder(0.03, 0.025, mass=0.15, name="can"))
    poses = np.array([[-0.06, 0.0, 0.02, 1, 0, 0, 0], [0.06, 0.0, 0.025, 1, 0, 0, 0]], float)
    scene = mg.Scene(objects, "table", poses)
    top = np.array([[-0.06, 0.0, 0.04], [-0.05, 0.01, 0.04], [0.06, 0.0, 0.05], [-0.07, -0.008, 0.04]])
    rot = np.tile(np.diag([1.0, -1.0, -1.0]), (len(top), 1, 1))
    base = mg.GraspSet(top, rot[:, :, 2], rot, np.zeros(len(top)), np.full((len(top), 2), np.nan),
                       np.ones(len(top), bool))
    return _tiled(scene, mg.SuctionCup(), base, n, _small_config(), seed)


def agreement(c_outcomes, mjx_outcomes) -> float:
    """Fraction of trials whose label (held / dropped / invalid and the reason) is the same."""
    same = (c_outcomes.label == mjx_outcomes.label) & (c_outcomes.reason == mjx_outcomes.reason)
    return float(np.mean(same))


COLUMNS = (
    Column("backend", 7, "<", lambda r: r["backend"]),
    Column("impl", 10, "<", lambda r: r.get("impl", "-")),
    Column("device", 22, "<", lambda r: r["device"][:22]),
    Column("trials", 6, ">", lambda r: str(r["trials"])),
    Column("s", 8, ">", lambda r: f"{r['seconds']:.2f}"),
    Column("trials/s", 9, ">", lambda r: f"{r['trials_per_s']:.1f}"),
    Column("2 s trials/s", 12, ">", lambda r: f"{r['trials_per_s_2s']:.1f}"),
    Column("vs mujoco", 9, ">", lambda r: ratio_cell(r["speedup_vs_mujoco"])),
    Column("first call s", 12, ">", lambda r: f"{r['first_call_s']:.1f}" if r["backend"] == "mjx" else "-"),
    Column("note", 0, "<", lambda r: r["note"]),
)


def format_table(rows: Sequence[dict]) -> str:
    """The rows of :func:`run` as a fixed-width text table."""
    return common.format_table(rows, COLUMNS)


def run(batch_sizes: Sequence[int] | None = None, c_trials: int | None = None, agreement_trials: int = 512,
        quick: bool = False, impls: Sequence[str] | None = None, fix_neighbours: bool = False,
        max_batch: int | None = None, ccd_iterations: int | None = None, solver_tolerance: float | None = None,
        out: Callable[[str], object] | None = print) -> list[dict]:
    """Benchmark trials of the standard set; prints a table through ``out`` and returns its rows.

    Args:
      batch_sizes: MJX batch sizes (default 1,024, 4,096 and 16,384; on a CPU-only JAX
        :data:`CPU_BATCH_SIZES`; quick: 4).
      c_trials: trials for MuJoCo C (default 32 per core; quick: 4).
      agreement_trials: trials compared between the engines (default 512; quick: 4), at most
        the smallest MJX batch and ``c_trials`` (C runs ``max(c_trials, agreement_trials)``).
      quick: the small set of :func:`small_trials` (a smoke run).
      impls: MJX implementations to measure (default: :func:`~mjxgrasp.trials.mjx_engine.available_impls`,
        ``"jax"`` and, where warp-lang is installed, ``"warp"``).
      fix_neighbours: also rows of impl :data:`FIXED_IMPL`: the trials with the neighbours fixed
        (``TrialConfig.fix_neighbours``) on the world engine (MuJoCo Warp), which runs the targets'
        parts of the scene in shared batches; their labels are compared with MuJoCo C's on the
        full model, the criterion of the change.
      max_batch: the world engine's largest device batch in the :data:`FIXED_IMPL` rows
        (``run_trials_across(max_batch_size=)``; default its cap, 16,384 on a GPU); larger batches
        amortise a step's fixed cost where the card's memory holds them. Only with ``fix_neighbours``.
      ccd_iterations, solver_tolerance: the :data:`FIXED_IMPL` rows' ``TrialConfig.ccd_iterations``
        and ``solver_tolerance`` (default: the model's own); the labels are still compared with
        MuJoCo C's on the full model at the model's own options. Only with ``fix_neighbours``.
      out: a ``print``-like function, or None for silence.

    Returns:
      One dict per configuration: ``backend`` ("mujoco" / "mjx"), ``impl`` (MJX rows), ``device``,
      ``trials``, ``seconds``, ``trials_per_s``, ``trials_per_s_2s`` (the rate in trials of 2 s
      simulated time, the unit of the speed target: ``trials_per_s * sim_seconds / 2``, a trial's
      cost being its steps), ``speedup_vs_mujoco``, ``first_call_s`` (MJX:
      compile and one run), ``sim_seconds`` (simulated time of one trial), ``note``. MJX rows
      also hold the label agreement with MuJoCo C on the first ``agreement_trials`` trials:
      ``agreement`` (fraction), ``agreement_trials`` and ``disagreements`` (row, both names);
      the MuJoCo row's note sums them up per implementation.
    """
    from ..trials.mjx_engine import available_impls, default_batch_size, run_trials_mjx, warp_unavailable
    from ..trials.mujoco_engine import run_trials

    say = out if out is not None else (lambda *_: None)
    on_cpu = jax.default_backend() == "cpu"
    sizes = [int(b) for b in (batch_sizes or (QUICK_BATCH_SIZES if quick else CPU_BATCH_SIZES if on_cpu
                                              else DEFAULT_BATCH_SIZES))]
    if not sizes or min(sizes) < 1:
        raise ValueError(f"batch_sizes: expected positive integers, got {batch_sizes!r}")
    impls = tuple(impls or available_impls())
    if not set(impls) <= set(available_impls()):
        raise ValueError(f"impls: expected some of {available_impls()} (the MJX implementations installed), "
                         f"got {impls!r}")
    int_at_least("agreement_trials", agreement_trials, 1)
    fixed_only = {k: v for k, v in (("max_batch", max_batch), ("ccd_iterations", ccd_iterations),
                                    ("solver_tolerance", solver_tolerance)) if v is not None}
    tuning = {k: v for k, v in fixed_only.items() if k != "max_batch"}     # TrialConfig fields
    if fixed_only and not fix_neighbours:
        raise ValueError(f"{', '.join(fixed_only)}: expected None without fix_neighbours (they set the world "
                         f"engine's rows), got {fixed_only!r}")
    if max_batch is not None:
        max_batch = int_at_least("max_batch", max_batch, 1)
    if fix_neighbours and "warp" not in available_impls():
        raise ValueError(f"fix_neighbours: expected MuJoCo Warp for the world engine, got {warp_unavailable()}")
    cores = os.cpu_count() or 1
    n_c = int(c_trials or (4 if quick else 32 * cores))
    n_agree = min(4 if quick else int(agreement_trials), min(sizes))
    make = small_trials if quick else standard_trials
    scene, cup, grasps, scales, config = make(max(sizes + [n_c, n_agree]))
    fixed = replace(config, fix_neighbours=True, **tuning) if fix_neighbours else None    # checked before any run
    device = device_name()
    import mujoco

    say(f"rollout benchmark: {'small set' if quick else 'standard set'} of suction trials "
        f"({config.duration:.2f} s simulated, {config.n_steps} steps); jax {jax.__version__} on {device}, "
        f"mujoco {mujoco.__version__}; CPU {cpu_name() or 'unknown'}, {cores} cores; MJX impls {', '.join(impls)}")

    def first(n):
        return grasps.take(np.arange(n)), scales[:n]

    n_cr = max(n_c, n_agree)
    g, s = first(n_cr)
    t0 = time.perf_counter()
    c_out = run_trials(scene, g, cup, config, scales=s, workers=cores)
    c_s = time.perf_counter() - t0
    c_rate = n_cr / c_s
    say(f"  mujoco {n_cr} trials on {cores} processes: {c_s:.1f} s")
    c_names = c_out.names[:n_agree]
    per_2s = config.duration / 2.0
    rows = [dict(backend="mujoco", device=cpu_label(), trials=n_cr, seconds=c_s, trials_per_s=c_rate,
                 trials_per_s_2s=c_rate * per_2s, speedup_vs_mujoco=1.0, first_call_s=0.0,
                 sim_seconds=config.duration, note="")]
    runners = [(impl, lambda b, impl=impl: f"chunks of {default_batch_size(b, impl)}",
                lambda g, s, impl=impl: run_trials_mjx(scene, g, cup, config, scales=s, impl=impl)) for impl in impls]
    if fix_neighbours:
        from ..trials.worlds_runner import run_trials_across

        cap = "" if max_batch is None else f", batches of at most {max_batch}"
        cap += "".join(f", {k} {v:g}" for k, v in tuning.items())
        runners.append((FIXED_IMPL, lambda b: f"the world engine, neighbours fixed{cap}",
                        lambda g, s: run_trials_across([scene], [g], cup, fixed, scales=[s],
                                                       max_batch_size=max_batch)[0]))
    for impl, note, call in runners:
        for b in sizes:
            g, s = first(b)
            t0 = time.perf_counter()
            x_out = call(g, s)
            first_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            call(g, s)
            sec = time.perf_counter() - t0
            agree = agreement(c_out.take(np.arange(n_agree)), x_out.take(np.arange(n_agree)))
            differ = [dict(row=i, mujoco=c, mjx=x) for i, (c, x) in enumerate(zip(c_names, x_out.names)) if c != x]
            rows.append(dict(backend="mjx", impl=impl, device=device, trials=b, seconds=sec, trials_per_s=b / sec,
                             trials_per_s_2s=b / sec * per_2s, speedup_vs_mujoco=(b / sec) / c_rate, first_call_s=first_s,
                             sim_seconds=config.duration, note=f"{note(b)}; labels as "
                             f"mujoco on {100 * agree:.1f}% of {n_agree}", agreement=agree,
                             agreement_trials=n_agree, disagreements=differ))
            say(f"  mjx ({impl}) batch {b}: {sec:.1f} s (first call {first_s:.1f} s), labels agree on "
                f"{100 * agree:.1f}% of {n_agree}")
            for d in differ[:10]:
                say(f"    trial {d['row']}: mujoco {d['mujoco']}, mjx {d['mjx']}")
    first_rows = {}
    for r in rows[1:]:
        first_rows.setdefault(r["impl"], r)
    rows[0]["note"] = "; ".join(f"labels agree with MJX {impl} on {100 * r['agreement']:.1f}% of {n_agree} trials"
                                for impl, r in first_rows.items())
    say(format_table(rows))
    return rows
