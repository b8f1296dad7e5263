"""Trials of many scenes of any structures on the world engine, the next world set built ahead.

:func:`run_trials_across` is what a labelling job does with a list of scenes: it groups them by
structure (:func:`mjxgrasp.trials.worlds.group_by_structure`), and runs each group's trials in
shared MuJoCo Warp batches (:func:`mjxgrasp.trials.worlds_engine.run_trials_worlds`). Building a
group's world set is host work (the shared model with all its scenes' meshes and the per-world
fields, from each scene's trial model: on a 2-core development CPU about 3 ms a tray whose model
:func:`~mjxgrasp.trials.worlds.scene_structure` compiled before, as a job's preparing thread
does, about 14 ms with the compile); with ``prefetch`` a host thread builds the
next group's (:func:`~mjxgrasp.trials.worlds_engine.prepare_world_set`) while the device steps
the current one and hands it to that group's run, so the device waits for it only where a group
steps in less time than the next takes to build. The labels are the same either way: the world
set is the same.
"""

from __future__ import annotations

import time
from dataclasses import replace
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from .._checks import fail
from .inputs import check_per_scene, check_scales, check_trial_args, trial_config
from .neighbours import merged_outcomes, target_parts
from .worlds import checked_scenes, group_by_structure
from .worlds_engine import prepare_world_set, run_trials_worlds

__all__ = ["GroupRun", "run_trials_across"]


class GroupRun(NamedTuple):
    """How one structure group of a :func:`run_trials_across` call ran (its ``on_group`` gets it).

    Attributes:
      index: the group's place in the call, 0 first.
      scenes: indices into the call's scenes of the group's scenes.
      trials: the group's trials.
      seconds: wall time of its run (``run_trials_worlds``: batches made, stepped, labelled).
      waited: seconds the call waited for the group's world set from the builder thread before the
        run (0 for the first group and without prefetch: those build inside their run).
    """

    index: int
    scenes: tuple
    trials: int
    seconds: float
    waited: float


def run_trials_across(scenes, grasps, gripper, config=None, *, scales=None, max_batch_size: int | None = None,
                      prefetch: bool = True, on_group=None):
    """Run the trials of scenes of any structures on the world engine (module docstring).

    Args:
      scenes: W :class:`mjxgrasp.Scene`, any structures (grouped here).
      grasps: W :class:`mjxgrasp.GraspSet`, scene w's grasps (world frame).
      gripper: a :class:`mjxgrasp.ParallelJaw` or :class:`mjxgrasp.SuctionCup`.
      config: the trial (default as the other engines').
      scales: None or W (N_w, 3) arrays of per-trial factors on friction, object mass and vacuum.
      max_batch_size: each group's largest device batch (``run_trials_worlds``'s).
      prefetch: build each next group's world set on a host thread while the current one steps
        (False: one after the other, on the calling thread).
      on_group: None, or a function called with a :class:`GroupRun` after each group has run
        (where a run's time goes, e.g. for ``mjxgrasp bench scenes``).

    With ``config.fix_neighbours`` the scenes' trials run as their targets' parts
    (:mod:`mjxgrasp.trials.neighbours`), grouped by structure with the parts of every scene; a
    :class:`GroupRun`'s ``scenes`` are then the scenes that have parts in the group.

    Returns:
      W :class:`~mjxgrasp.outcomes.Outcomes` in the order of ``scenes``, engine ``"mjx-warp-worlds"``.
    """
    scenes, grasps = list(scenes), list(grasps)
    if scenes:
        checked_scenes(scenes)
    check_per_scene(scenes, grasps, scales)
    if not isinstance(prefetch, bool):
        fail("prefetch", "True or False", repr(prefetch))
    if on_group is not None and not callable(on_group):
        fail("on_group", "None or a function of a GroupRun", type(on_group).__name__)
    config = trial_config(gripper, config)
    if config.fix_neighbours:
        return _across_parts(scenes, grasps, gripper, config, scales, max_batch_size, prefetch, on_group)
    groups = group_by_structure(scenes, gripper, config) if scenes else []
    outs = [None] * len(scenes)
    builder = ThreadPoolExecutor(1, thread_name_prefix="mjxgrasp-world-sets")
    try:
        ahead = None                               # the Future of this group's world set, built while the last one ran
        for g, group in enumerate(groups):
            t0 = time.perf_counter()
            world_set = None if ahead is None else ahead.result()
            t1 = time.perf_counter()
            waited = 0.0 if ahead is None else t1 - t0
            ahead = (builder.submit(prepare_world_set, [scenes[i] for i in groups[g + 1]], gripper, config)
                     if prefetch and g + 1 < len(groups) else None)
            results = run_trials_worlds([scenes[i] for i in group], [grasps[i] for i in group], gripper, config,
                                        scales=None if scales is None else [scales[i] for i in group],
                                        max_batch_size=max_batch_size, world_set=world_set)
            for i, out in zip(group, results):
                outs[i] = out
            if on_group is not None:
                on_group(GroupRun(g, tuple(group), sum(len(grasps[i]) for i in group), time.perf_counter() - t1,
                                  waited))
    finally:                                       # on an error or interrupt the build queued is dropped
        builder.shutdown(wait=False, cancel_futures=True)
    return outs


def _across_parts(scenes, grasps, gripper, config, scales, max_batch_size, prefetch, on_group):
    """:func:`run_trials_across` with ``config.fix_neighbours``: every scene's trials split into
    its targets' parts, all the parts run together, the results merged per scene."""
    for scene, g in zip(scenes, grasps):
        check_trial_args(scene, g, config, None)
    if scales is not None:
        scales = [check_scales(sc, len(g)) for sc, g in zip(scales, grasps)]
    parts = [target_parts(scene, g, config) for scene, g in zip(scenes, grasps)]
    owner = [w for w, p in enumerate(parts) for _ in p]
    flat = [part for p in parts for part in p]

    def to_scenes(run: GroupRun):
        on_group(run._replace(scenes=tuple(sorted({owner[i] for i in run.scenes}))))

    outs = run_trials_across([p.scene for p in flat], [grasps[w].take(p.rows) for w, p in zip(owner, flat)], gripper,
                             replace(config, fix_neighbours=False),
                             scales=None if scales is None else [scales[w][p.rows] for w, p in zip(owner, flat)],
                             max_batch_size=max_batch_size, prefetch=prefetch,
                             on_group=None if on_group is None else to_scenes)
    merged, k = [], 0
    for w, p in enumerate(parts):
        merged.append(merged_outcomes(p, outs[k:k + len(p)], len(grasps[w])))
        k += len(p)
    return merged
