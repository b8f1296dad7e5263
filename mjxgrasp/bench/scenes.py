"""Speed of grasp trials across many distinct scenes (``mjxgrasp bench scenes``): the world engine
against one MJX call per scene.

The trials: N distinct packaged-food trays (:meth:`mjxgrasp.Scene.packaged_food`, 6 objects,
seeds 0 .. N-1), each with the suction heuristic's :data:`CANDIDATES` best candidates on its
overhead camera (no depth noise, computed on JAX's default device, as a labelling job's
preparing thread does) and :data:`COPIES` robustness copies of each
(:class:`mjxgrasp.Perturbation` defaults, seed 0), in the default suction trial: a labelling
job's work. Measured, rollouts only: the scenes and candidates are made before, and each
scene's trial model compiled and its structure found (:func:`mjxgrasp.trials.worlds.scene_structure`,
what a labelling job's preparing thread does for the world engine), their seconds reported apart:

* per scene: :func:`mjxgrasp.trials.mjx_engine.run_trials_mjx` on MuJoCo Warp, one call per
  scene as a labelling job's unit makes it, on the first ``baseline_scenes`` scenes (second
  calls timed; each scene's first call compiles its own program): the baseline, ratio 1.0;
* full batch: the first tray's trials repeated to one full MuJoCo Warp batch of the world
  engine's largest size (``max_batch``, default
  :func:`~mjxgrasp.trials.mjx_engine.default_batch_size`'s cap, 16,384 on a GPU) in one
  ``run_trials_mjx`` call, second call timed: the single-scene saturated rate at the same cap,
  the one the world engine is held to (its ``vs full batch`` column);
* worlds, full batch: the same trials on the world engine (one world set of one scene, one
  batch): the engine's own cost at equal work, apart from what many scenes add (padding, the
  solver iterations of diverse worlds, building the world sets);
* worlds: :func:`mjxgrasp.trials.worlds_runner.run_trials_across` on every scene: the scenes
  grouped by structure (:func:`mjxgrasp.trials.worlds.group_by_structure`), each group's trials
  in shared batches of at most ``max_batch`` trials, the next group's world set built while one
  steps (``prefetch``): the first call (compiling) and the second, timed. Each call starts with
  no world set kept (:func:`~mjxgrasp.trials.worlds_engine.forget_world_sets`), so both count
  grouping the scenes and building their world sets, as a job's call on new scenes does;
* worlds, fixed (with ``fix_neighbours``): the same call with ``TrialConfig.fix_neighbours``:
  every tray's trials split into their targets' parts (:mod:`mjxgrasp.trials.neighbours`), the
  parts of all trays grouped by structure and run in shared batches; the parts' trial models
  compile in the first call (the timed second finds them);
* labels: the world engine's against the per-scene runs' on the baseline scenes (the same
  trials; the per-scene runs are on the full model, the criterion of the fixed neighbours), as
  the fraction of equal labels and reasons; and each engine's second call against its first
  (``repeat``): MuJoCo Warp's run-to-run repeatability, what the agreement is held to.

On a CPU-only JAX the default is 2 scenes of 2 candidates and 1 copy (MuJoCo Warp on a CPU runs a
few trials a second); ``quick``: 3 trays of 2 products, 2 candidates and 1 copy each, in the short
trial of :func:`mjxgrasp.bench.rollout.small_trials`, and a "full batch" of :data:`QUICK_FULL_BATCH`
trials (a smoke run).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable, Sequence

import jax
import numpy as np

from .._checks import flag, int_at_least
from . import common
from .common import Column, cpu_name, device_name, ratio_cell

__all__ = ["CANDIDATES", "COPIES", "scene_trials", "full_batch_size", "run", "format_table"]

CANDIDATES = 16
COPIES = 15
DEFAULT_SCENES = 1000
CPU_SCENES = 2
QUICK_FULL_BATCH = 4


def scene_trials(n_scenes: int, candidates: int = CANDIDATES, copies: int = COPIES, objects: int = 6):
    """``(scenes, grasps, scales)`` of the benchmark (module docstring): per tray (seeds 0 .. n - 1,
    ``objects`` products) its candidates and their copies (grasp-major), as lists."""
    import mjxgrasp as mg
    from ..candidates.suction import scene_suction_grasps

    cup = mg.SuctionCup()
    scenes, grasps, scales = [], [], []
    for seed in range(n_scenes):
        scene = mg.Scene.packaged_food(objects, seed=seed)
        base = scene_suction_grasps(scene, cup, candidates, seed=seed, noise=False).compact()
        copied, factors = mg.Perturbation(n=copies).draw(base, seed)
        scenes.append(scene)
        grasps.append(mg.GraspSet.concatenate([base, copied]))
        scales.append(np.concatenate([np.ones((len(base), 3)), factors]))
    return scenes, grasps, scales


def _agreement(a, b) -> tuple[int, int]:
    same = sum(int(np.sum((x.label == y.label) & (x.reason == y.reason))) for x, y in zip(a, b))
    return same, sum(len(x) for x in a)


COLUMNS = (
    Column("engine", 18, "<", lambda r: r["engine"]),
    Column("device", 22, "<", lambda r: r["device"][:22]),
    Column("scenes", 6, ">", lambda r: str(r["scenes"])),
    Column("trials", 7, ">", lambda r: str(r["trials"])),
    Column("s", 8, ">", lambda r: f"{r['seconds']:.2f}"),
    Column("trials/s", 9, ">", lambda r: f"{r['trials_per_s']:.1f}"),
    Column("vs per scene", 12, ">", lambda r: ratio_cell(r["ratio"])),
    Column("vs full batch", 13, ">", lambda r: f"{100 * r['share_of_full']:.0f}%"),
    Column("first call s", 12, ">", lambda r: f"{r['first_call_s']:.1f}"),
    Column("note", 0, "<", lambda r: r["note"]),
)


def format_table(rows: Sequence[dict]) -> str:
    """The rows of :func:`run` as a fixed-width text table."""
    return common.format_table(rows, COLUMNS)


def full_batch_size(quick: bool, max_batch: int | None) -> int:
    """Trials of the "full batch" row: :data:`QUICK_FULL_BATCH` in a quick run, else the world
    engine's largest batch (``max_batch``, default the MuJoCo Warp cap of
    :func:`~mjxgrasp.trials.mjx_engine.default_batch_size`), so both are measured at one cap."""
    from ..trials.mjx_engine import default_batch_size

    if quick:
        return QUICK_FULL_BATCH
    return int(max_batch) if max_batch is not None else default_batch_size(1 << 30, "warp")


def _full_batch(grasps, scales, size: int):
    """One scene's valid trials repeated (cyclically) to ``size`` rows: ``(grasps, scales)``."""
    valid = np.flatnonzero(grasps.valid)
    rows = valid[np.arange(size) % len(valid)]
    return grasps.take(rows), scales[rows]


def run(batch_sizes: Sequence[int] | None = None, quick: bool = False, baseline_scenes: int = 8,
        max_batch: int | None = None, prefetch: bool = True, fix_neighbours: bool = False,
        out: Callable[[str], object] | None = print) -> list[dict]:
    """Benchmark trials across scenes; prints a table through ``out`` and returns its rows.

    Args:
      batch_sizes: numbers of scenes N to measure (default 1,000; on a CPU-only JAX or quick: 2).
      quick: the CPU size (a smoke run).
      baseline_scenes: scenes run one call each for the baseline and the label check (at most N).
      max_batch: the world engine's largest device batch (``run_trials_worlds(max_batch_size=)``;
        default its own, 16,384 on a GPU).
      prefetch: the world engine builds each next world set while the current one steps
        (``run_trials_across(prefetch=)``).
      fix_neighbours: also the row "worlds, fixed": the trials with the neighbours fixed
        (``TrialConfig.fix_neighbours``) on the world engine, labels against the per-scene runs
        on the full model.
      out: a ``print``-like function, or None for silence.

    Returns:
      One dict per row: ``engine`` ("per scene" / "full batch" / "worlds, full batch" / "worlds" /
      "worlds, fixed"),
      ``device``, ``scenes``, ``trials``, ``seconds``, ``trials_per_s``, ``ratio`` (to the per-scene
      rate), ``share_of_full`` (to the full batch's rate), ``first_call_s``, ``groups`` (worlds
      rows: structure groups of the timed call), ``structures_s`` (worlds only: seconds of compiling the scenes' trial
      models and grouping them, before the timed calls), ``group_runs`` (both worlds rows: per structure
      group of the timed call, its ``scenes``, ``trials``, ``seconds`` of its run and ``waited_s`` for
      its world set, :class:`~mjxgrasp.trials.worlds_runner.GroupRun`), ``agreement`` (worlds:
      fraction of labels and reasons as the per-scene runs' on the baseline scenes; worlds, full
      batch: as the full batch's; 1.0 for the two references), ``repeat`` (per scene and worlds:
      fraction of the second call's labels and reasons as the first call's, MuJoCo Warp's
      run-to-run repeatability; None for the two full batches), ``note``.
    """
    from ..trials.mjx_engine import run_trials_mjx
    from ..trials.protocol import SUCTION_CONFIG
    from ..trials.worlds import group_by_structure
    from .rollout import _small_config
    from ..trials.inputs import trial_config
    from ..trials.worlds_engine import forget_world_sets, run_trials_worlds
    from ..trials.worlds_runner import run_trials_across
    import mjxgrasp as mg

    say = out if out is not None else (lambda *_: None)
    small = quick or jax.default_backend() == "cpu"
    sizes = [int(n) for n in (batch_sizes or ((3,) if quick else (CPU_SCENES,) if small else (DEFAULT_SCENES,)))]
    if not sizes or min(sizes) < 1:
        raise ValueError(f"batch_sizes: expected positive numbers of scenes, got {batch_sizes!r}")
    if max_batch is not None:
        max_batch = int_at_least("max_batch", max_batch, 1)
    fix_neighbours = flag("fix_neighbours", fix_neighbours)
    baseline_scenes = int_at_least("baseline_scenes", baseline_scenes, 1)
    candidates, copies = (2, 1) if small else (CANDIDATES, COPIES)
    objects, config = (2, _small_config()) if quick else (6, SUCTION_CONFIG)
    full_size = full_batch_size(quick, max_batch)
    cup = mg.SuctionCup()
    say(f"scenes benchmark: packaged-food trays of {objects}, {candidates} suction candidates x {copies + 1} "
        f"(copies) each, {config.duration:.2f} s trials; jax {jax.__version__} on {device_name()}; "
        f"CPU {cpu_name() or 'unknown'}")
    rows = []

    def timed(call):
        """(first call s, second call s, second call's result, first call's result)."""
        t0 = time.perf_counter()
        earlier = call()
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = call()
        return first, time.perf_counter() - t0, result, earlier

    def row(engine, scenes, trials, seconds, first, base_rate, full_rate, **extra):
        rate = trials / seconds
        return dict(engine=engine, device=device_name(), scenes=scenes, trials=trials, seconds=seconds,
                    trials_per_s=rate, ratio=rate / base_rate, share_of_full=rate / (full_rate or rate),
                    first_call_s=first, **extra)

    for n in sizes:
        t0 = time.perf_counter()
        scenes, grasps, scales = scene_trials(n, candidates, copies, objects)
        made = time.perf_counter() - t0
        t0 = time.perf_counter()
        group_by_structure(scenes, cup, trial_config(cup, config))   # compiles each scene's trial model
        structured = time.perf_counter() - t0
        trials = sum(len(g) for g in grasps)
        say(f"  {n} scenes, {trials} trials made in {made:.1f} s; their trial models compiled and grouped in "
            f"{structured:.1f} s")
        k = min(baseline_scenes, n)
        per_scene, per_scene_first, t_first, t_run = [], [], 0.0, 0.0
        for s, g, f in zip(scenes[:k], grasps[:k], scales[:k]):
            first, sec, outcome, earlier = timed(lambda: run_trials_mjx(s, g, cup, config, scales=f, impl="warp"))
            per_scene.append(outcome)
            per_scene_first.append(earlier)
            t_first, t_run = t_first + first, t_run + sec
        base_trials = sum(len(g) for g in grasps[:k])
        base_rate = base_trials / t_run
        full_g, full_f = _full_batch(grasps[0], scales[0], full_size)
        first, sec, full_out, _ = timed(lambda: run_trials_mjx(scenes[0], full_g, cup, config, scales=full_f,
                                                               impl="warp", batch_size=full_size))
        full_rate = full_size / sec
        say(f"  per scene {base_rate:.1f} trials/s ({k} scenes, first calls {t_first:.1f} s); full batch of "
            f"{full_size} {full_rate:.1f} trials/s (first call {first:.1f} s)")
        repeat = _agreement(per_scene_first, per_scene)
        rows.append(row("per scene", k, base_trials, t_run, t_first, base_rate, full_rate, groups=k, agreement=1.0,
                        repeat=repeat[0] / repeat[1],
                        note=f"one run_trials_mjx (warp) per scene; scenes and candidates made in {made:.1f} s; "
                             f"second call's labels as the first's on {repeat[0]}/{repeat[1]}"))
        rows.append(row("full batch", 1, full_size, sec, first, base_rate, full_rate, groups=1, agreement=1.0,
                        repeat=None,
                        note="the first scene's trials repeated to one batch: the single-scene saturated rate"))
        first, sec, worlds_full, _ = timed(lambda: run_trials_worlds([scenes[0]], [full_g], cup, config,
                                                                     scales=[full_f], batch_size=full_size))
        same, compared = _agreement(worlds_full, [full_out])
        rows.append(row("worlds, full batch", 1, full_size, sec, first, base_rate, full_rate, groups=1,
                        agreement=same / compared, repeat=None,
                        note=f"the full batch's trials on the world engine: its own cost at equal work; labels as "
                             f"the full batch's on {same}/{compared}"))
        say(f"  the full batch on the world engine: {rows[-1]['trials_per_s']:.1f} trials/s (first call {first:.1f} s)")

        def across(engine, trial, note, **extra):
            """The row of run_trials_across on every scene with ``trial`` (first call and the timed
            second), with the fields ``extra``."""
            group_runs = []                       # the last call's: the timed one

            def worlds():
                forget_world_sets()               # each call builds its world sets, as a job does
                group_runs.clear()
                return run_trials_across(scenes, grasps, cup, trial, scales=scales, max_batch_size=max_batch,
                                         prefetch=prefetch, on_group=group_runs.append)

            first, sec, outs, earlier = timed(worlds)
            same, compared = _agreement(outs[:k], per_scene)
            repeat = _agreement(earlier, outs)
            rows.append(row(engine, n, trials, sec, first, base_rate, full_rate, groups=len(group_runs),
                            agreement=same / compared, repeat=repeat[0] / repeat[1], **extra,
                            group_runs=[{"scenes": len(r.scenes), "trials": r.trials, "seconds": r.seconds,
                                         "waited_s": r.waited} for r in group_runs],
                            note=f"{len(group_runs)} structure groups, world sets built "
                                 f"{'ahead' if prefetch else 'in turn'} ({note}); labels as per scene on "
                                 f"{same}/{compared}; second call's labels as the first's on {repeat[0]}/{repeat[1]}"))
            say(f"  {n} scenes: {engine} {rows[-1]['trials_per_s']:.1f} trials/s (first call {first:.1f} s) "
                f"({100 * rows[-1]['share_of_full']:.0f}% of the full batch), labels as per scene on {same}/{compared}")
            for r in group_runs:
                say(f"    group {r.index + 1}: {len(r.scenes)} scenes, {r.trials} trials in {r.seconds:.2f} s "
                    f"({r.trials / r.seconds:.1f} trials/s), {r.waited:.2f} s waited for its world set before")

        across("worlds", config, f"scene trial models compiled before, in {structured:.1f} s", structures_s=structured)
        if fix_neighbours:
            across("worlds, fixed", replace(config, fix_neighbours=True),
                   "neighbours fixed: the targets' parts, their trial models compiled in the first call")
    say(format_table(rows))
    return rows
