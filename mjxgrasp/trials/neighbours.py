"""Trials with the grasped object's neighbours fixed in place (``TrialConfig.fix_neighbours``).

A trial on a tray simulates every object, though it grasps one: the neighbours' free joints
and their resting contacts with the support and with each other are most of the constraint
solve of a step. With ``fix_neighbours`` each trial runs on its target's *part*: the scene with
the target first and every other object fixed in place (:meth:`mjxgrasp.Scene.with_fixed`), so
that the parts of one scene, and the same kinds of targets on trays of one kind, share a model
structure (:mod:`mjxgrasp.trials.worlds`). The engines run the parts as scenes of their own and
the results are put back in the trials' order, object indices in the scene's.

The target of a trial is ``object_index`` where given, else the first object that the ray
along the approach direction from the pre-grasp pose (``clearance`` back from the grasp point)
meets (MuJoCo's ``mj_ray`` on the scene's render geoms), else (the ray meets the support, or
nothing: the gripper lands beside the objects) the object whose body origin is nearest the
grasp point; so every trial runs with one free object and no part of a full scene costs a batch
of its own. Trials recorded step by step run on the scene itself: a recorded trial is the
reference's, and replays on the scene's trial model (:mod:`mjxgrasp.review.viewer`).
"""

from __future__ import annotations

import weakref
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from .._checks import fail
from ..grasps import GraspSet
from ..outcomes import Outcomes
from ..world.render import RENDER_GROUPS
from ..world.scene import Scene
from .protocol import TrialConfig

__all__ = ["TargetPart", "approach_targets", "merged_outcomes", "run_by_target", "target_parts"]


class TargetPart(NamedTuple):
    """The trials of one scene that run on one model.

    Attributes:
      scene: the part's scene: the target first and the other objects fixed, or the scene itself.
      rows: (m,) int64 rows of the scene's trials that run on it, ascending.
      objects: (n,) int64: the part's object k is the scene's object ``objects[k]``.
      object_index: the call's ``object_index`` in the part's order (0 on a target's part), None
        where the call had none (the rules choose the object by contact, as on the full model).
    """

    scene: Scene
    rows: np.ndarray
    objects: np.ndarray
    object_index: int | None


def approach_targets(scene: Scene, grasps: GraspSet, clearance: float) -> np.ndarray:
    """(N,) int64 the object each grasp approaches: the first object that the ray from
    ``clearance`` metres back along the approach, along it, meets; where it meets the support or
    nothing, the object whose body origin is nearest the grasp point; -1 for padding rows."""
    import mujoco

    model, data = scene.render_model
    segment = scene.segment_of_geom()
    groups = np.asarray(RENDER_GROUPS, np.uint8)
    position = np.asarray(grasps.position, np.float64)
    approach = np.asarray(grasps.approach, np.float64)
    origins = position - clearance * approach
    nearest = np.argmin(np.linalg.norm(position[:, None] - scene.poses[None, :, :3], axis=2), axis=1)
    target = np.where(grasps.valid, nearest, -1)
    geom = np.zeros(1, np.int32)
    for i in np.flatnonzero(grasps.valid):
        if mujoco.mj_ray(model, data, origins[i], approach[i], groups, 1, -1, geom) >= 0 and segment[geom[0]] >= 0:
            target[i] = segment[geom[0]]
    return target


_PARTS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()   # Scene -> {target: part scene}


def _part_scene(scene: Scene, target: int) -> tuple[Scene, np.ndarray]:
    """(the scene with ``target`` first and the others fixed, its object order); made once per
    scene and target while the scene lives (its MJCF and world sets' keys then made once too)."""
    order = np.array([target] + [i for i in range(len(scene.objects)) if i != target], np.int64)
    parts = _PARTS.setdefault(scene, {})
    if target not in parts:
        parts[target] = scene.reordered(order).with_fixed(np.arange(1, len(order)))
    return parts[target], order


def target_parts(scene: Scene, grasps: GraspSet, config: TrialConfig, *, object_index: int | None = None,
                 record=()) -> list[TargetPart]:
    """The parts of a scene's trials (module docstring): one per target, in target order (padding
    rows, which are not simulated, with the first), then the scene itself for the rows of
    ``record`` (if any; all rows where every row is padding)."""
    n = len(grasps)
    if any(scene.fixed):
        fail("scene", "a scene without fixed objects with fix_neighbours (each trial fixes all but its target)",
             f"objects {[i for i, f in enumerate(scene.fixed) if f]} fixed")
    if object_index is not None:
        target = np.where(grasps.valid, int(object_index), -1)
    else:
        target = approach_targets(scene, grasps, config.clearance)
    own = np.zeros(n, bool)
    own[np.asarray(record, np.int64)] = True
    targets = np.unique(target[(target >= 0) & ~own]).tolist()
    if not targets:
        return [TargetPart(scene, np.arange(n), np.arange(len(scene.objects)), object_index)]
    target[~grasps.valid] = targets[0]
    parts = []
    for t in targets:
        part, order = _part_scene(scene, t)
        parts.append(TargetPart(part, np.flatnonzero((target == t) & ~own), order,
                                None if object_index is None else 0))
    if own.any():
        parts.append(TargetPart(scene, np.flatnonzero(own), np.arange(len(scene.objects)), object_index))
    return parts


def merged_outcomes(parts: list, outs: list, n: int) -> Outcomes:
    """The N trials' :class:`~mjxgrasp.outcomes.Outcomes` from their parts' (``outs[p]`` has
    ``len(parts[p].rows)`` rows): rows in the trials' order, object indices in the scene's, a
    target's trial without an object (-1) at the pose :attr:`mjxgrasp.Outcomes.final_pose` gives
    it on the full model (``object_index``'s, else the scene's object 0's start pose); the traces
    (of the scene's own part) renumbered to their rows."""
    fields = {}
    for name in ("label", "reason", "time_held", "slip", "peak_force", "final_pose", "object"):
        first = np.asarray(getattr(outs[0], name))
        fields[name] = np.zeros((n,) + first.shape[1:], first.dtype)
    traces = []
    for part, out in zip(parts, outs):
        for name in fields:
            fields[name][part.rows] = getattr(out, name)
        obj = np.asarray(out.object)
        fields["object"][part.rows] = np.where(obj >= 0, part.objects[np.maximum(obj, 0)], -1)
        if part.object_index is None and part.objects[0] != 0:    # no object: object 0 of the scene, not of the part
            fields["final_pose"][part.rows[obj < 0]] = part.scene.poses[int(np.flatnonzero(part.objects == 0)[0])]
        traces += [replace(t, index=int(part.rows[t.index])) for t in out.traces]
    engines = {out.engine for out in outs}
    return Outcomes(**fields, engine=engines.pop() if len(engines) == 1 else None,
                    traces=tuple(sorted(traces, key=lambda t: t.index)))


def run_by_target(run, scene: Scene, grasps: GraspSet, gripper, config: TrialConfig, *, object_index=None,
                  scales=None, record=None, **options) -> Outcomes:
    """An engine's trials with ``config.fix_neighbours`` (arguments checked by the caller):
    ``run(part scene, part grasps, gripper, config, object_index=, scales=, record=, **options)``
    on each part, with ``config``'s ``fix_neighbours`` off, the part's ``object_index``, scales
    ((N, 3) or None) and recorded rows (renumbered; None: nothing recorded), the results merged."""
    recorded = np.asarray([] if record is None else record, np.int64)
    parts = target_parts(scene, grasps, config, object_index=object_index, record=recorded)
    inner = replace(config, fix_neighbours=False)
    outs = [run(part.scene, grasps.take(part.rows), gripper, inner, object_index=part.object_index,
                scales=None if scales is None else np.asarray(scales)[part.rows],
                record=None if record is None else np.flatnonzero(np.isin(part.rows, recorded)), **options)
            for part in parts]
    return merged_outcomes(parts, outs, len(grasps))
