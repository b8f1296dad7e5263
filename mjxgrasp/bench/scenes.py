"""Speed of grasp trials across many distinct scenes (``mjxgrasp bench scenes``): the world engine
against one MJX call per scene.

The trials: N distinct packaged-food trays (:meth:`mjxgrasp.Scene.packaged_food`, 6 objects,
seeds 0 .. N-1), each with the suction heuristic's :data:`CANDIDATES` best candidates on its
overhead camera (no depth noise, computed on the CPU) and :data:`COPIES` robustness copies of
each (:class:`mjxgrasp.Perturbation` defaults, seed 0), in the default suction trial: a
labelling job's work. Measured, rollouts only (the scenes and candidates are made before, their
seconds reported apart):

* per scene: :func:`mjxgrasp.trials.mjx_engine.run_trials_mjx` on MuJoCo Warp, one call per
  scene as a labelling job's unit makes it, on the first ``baseline_scenes`` scenes (second
  calls timed; each scene's first call compiles its own program): the baseline, ratio 1.0;
* worlds: :func:`mjxgrasp.trials.worlds_engine.run_trials_worlds` on every scene, the scenes
  grouped by structure (:func:`mjxgrasp.trials.worlds.group_by_structure`), each group's trials
  in shared batches: the first call (compiling) and the second, timed;
* labels: the world engine's against the per-scene runs' on the baseline scenes (the same
  trials), as the fraction of equal labels and reasons.

On a CPU-only JAX the default is 2 scenes of 2 candidates and 1 copy (MuJoCo Warp on a CPU runs a
few trials a second); ``quick``: 3 trays of 2 products, 2 candidates and 1 copy each, in the short
trial of :func:`mjxgrasp.bench.rollout.small_trials` (a smoke run).
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

import jax
import numpy as np

from . import common
from .common import Column, cpu_name, device_name, ratio_cell

__all__ = ["CANDIDATES", "COPIES", "scene_trials", "run", "format_table"]

CANDIDATES = 16
COPIES = 15
DEFAULT_SCENES = 1000
CPU_SCENES = 2


def scene_trials(n_scenes: int, candidates: int = CANDIDATES, copies: int = COPIES, objects: int = 6):
    """``(scenes, grasps, scales)`` of the benchmark (module docstring): per tray (seeds 0 .. n - 1,
    ``objects`` products) its candidates and their copies (grasp-major), as lists."""
    import mjxgrasp as mg
    from ..candidates.suction import scene_suction_grasps

    cup = mg.SuctionCup()
    scenes, grasps, scales = [], [], []
    for seed in range(n_scenes):
        scene = mg.Scene.packaged_food(objects, seed=seed)
        with jax.default_device(jax.devices("cpu")[0]):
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
    Column("engine", 10, "<", lambda r: r["engine"]),
    Column("device", 22, "<", lambda r: r["device"][:22]),
    Column("scenes", 6, ">", lambda r: str(r["scenes"])),
    Column("trials", 7, ">", lambda r: str(r["trials"])),
    Column("s", 8, ">", lambda r: f"{r['seconds']:.2f}"),
    Column("trials/s", 9, ">", lambda r: f"{r['trials_per_s']:.1f}"),
    Column("vs per scene", 12, ">", lambda r: ratio_cell(r["ratio"])),
    Column("first call s", 12, ">", lambda r: f"{r['first_call_s']:.1f}"),
    Column("note", 0, "<", lambda r: r["note"]),
)


def format_table(rows: Sequence[dict]) -> str:
    """The rows of :func:`run` as a fixed-width text table."""
    return common.format_table(rows, COLUMNS)


def run(batch_sizes: Sequence[int] | None = None, quick: bool = False, baseline_scenes: int = 8,
        out: Callable[[str], object] | None = print) -> list[dict]:
    """Benchmark trials across scenes; prints a table through ``out`` and returns its rows.

    Args:
      batch_sizes: numbers of scenes N to measure (default 1,000; on a CPU-only JAX or quick: 2).
      quick: the CPU size (a smoke run).
      baseline_scenes: scenes run one call each for the baseline and the label check (at most N).
      out: a ``print``-like function, or None for silence.

    Returns:
      One dict per row: ``engine`` ("per scene" / "worlds"), ``device``, ``scenes``, ``trials``,
      ``seconds``, ``trials_per_s``, ``ratio`` (to the per-scene rate), ``first_call_s``, ``groups``
      (worlds: structure groups), ``agreement`` (worlds: fraction of labels as the per-scene runs'
      on the baseline scenes), ``note``.
    """
    from ..trials.mjx_engine import run_trials_mjx
    from ..trials.protocol import SUCTION_CONFIG
    from ..trials.worlds import group_by_structure
    from .rollout import _small_config
    from ..trials.worlds_engine import run_trials_worlds
    import mjxgrasp as mg

    say = out if out is not None else (lambda *_: None)
    small = quick or jax.default_backend() == "cpu"
    sizes = [int(n) for n in (batch_sizes or ((3,) if quick else (CPU_SCENES,) if small else (DEFAULT_SCENES,)))]
    if not sizes or min(sizes) < 1:
        raise ValueError(f"batch_sizes: expected positive numbers of scenes, got {batch_sizes!r}")
    candidates, copies = (2, 1) if small else (CANDIDATES, COPIES)
    objects, config = (2, _small_config()) if quick else (6, SUCTION_CONFIG)
    cup = mg.SuctionCup()
    say(f"scenes benchmark: packaged-food trays of {objects}, {candidates} suction candidates x {copies + 1} (copies) "
        f"each, {config.duration:.2f} s trials; jax {jax.__version__} on {device_name()}; CPU {cpu_name() or 'unknown'}")
    rows = []
    for n in sizes:
        t0 = time.perf_counter()
        scenes, grasps, scales = scene_trials(n, candidates, copies, objects)
        made = time.perf_counter() - t0
        trials = sum(len(g) for g in grasps)
        k = min(baseline_scenes, n)
        per_scene, t_first, t_run = [], 0.0, 0.0
        for s, g, f in zip(scenes[:k], grasps[:k], scales[:k]):
            t0 = time.perf_counter()
            run_trials_mjx(s, g, cup, config, scales=f, impl="warp")
            t_first += time.perf_counter() - t0
            t0 = time.perf_counter()
            per_scene.append(run_trials_mjx(s, g, cup, config, scales=f, impl="warp"))
            t_run += time.perf_counter() - t0
        base_trials = sum(len(g) for g in grasps[:k])
        base_rate = base_trials / t_run
        rows.append(dict(engine="per scene", device=device_name(), scenes=k, trials=base_trials, seconds=t_run,
                         trials_per_s=base_rate, ratio=1.0, first_call_s=t_first, groups=k, agreement=1.0,
                         note=f"one run_trials_mjx (warp) per scene; scenes and candidates made in {made:.1f} s"))
        groups = group_by_structure(scenes, cup, config)

        def worlds():
            out = [None] * n
            for group in groups:
                for i, o in zip(group, run_trials_worlds([scenes[i] for i in group], [grasps[i] for i in group], cup,
                                                         config, scales=[scales[i] for i in group])):
                    out[i] = o
            return out

        t0 = time.perf_counter()
        worlds()
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        outs = worlds()
        sec = time.perf_counter() - t0
        same, compared = _agreement(outs[:k], per_scene)
        rate = trials / sec
        rows.append(dict(engine="worlds", device=device_name(), scenes=n, trials=trials, seconds=sec,
                         trials_per_s=rate, ratio=rate / base_rate, first_call_s=first, groups=len(groups),
                         agreement=same / compared,
                         note=f"{len(groups)} structure groups; labels as per scene on {same}/{compared}"))
        say(f"  {n} scenes: per scene {base_rate:.1f} trials/s ({k} scenes), worlds {rate:.1f} trials/s, "
            f"labels as per scene on {same}/{compared}")
    say(format_table(rows))
    return rows
