"""Grasp trials, each on its own timeline, and their outcomes."""

from __future__ import annotations

import numpy as np

from .._checks import fail, positive_number

from ..grasps import GraspSet
from ..outcomes import LABELS
from .common import VISIBLE_GEOM_GROUPS, _check_entity, _check_rec
from .geoms import _geom_rgba, _log_geoms, _xyzw
from .scene import log_scene, object_entity


TRIALS = "world/trials"
FORCE_SCALE = 0.001      # m of arrow per N of contact force drawn by log_trials (the Franka's 70 N: 7 cm)
TCP_AXIS_LENGTH = 0.03   # m: the TCP's axes drawn by log_trials
_LABEL_COLORS = {"held": (40, 170, 70), "dropped": (255, 140, 0), "invalid": (150, 150, 150)}
_CONTACT_COLOR = np.array([255, 220, 0], np.uint8)
_FORCE_COLOR = np.array([230, 40, 40], np.uint8)


def _send_poses(rr, rec, path: str, index, poses: np.ndarray) -> None:
    """Send world poses (n, 7) (position m, quaternion w, x, y, z) as Transform3D columns at ``index``."""
    rec.send_columns(path, indexes=[index], columns=rr.Transform3D.columns(
        translation=poses[:, :3].astype(np.float32), quaternion=_xyzw(poses[:, 3:])))


def _log_gripper_geoms(rr, rec, base: str, model, bodies) -> list[str]:
    """Log the visible geoms of each gripper body at ``<base>/gripper/<body name>`` (body frame, at the
    current time); returns the body entity paths."""
    paths = []
    for b in bodies:
        path = f"{base}/gripper/{rr.escape_entity_path_part(model.body(int(b)).name)}"
        geoms = [(g, np.asarray(model.geom_pos[g], np.float64), np.asarray(model.geom_quat[g], np.float64))
                 for g in np.flatnonzero(model.geom_bodyid == b)
                 if int(model.geom_group[g]) in VISIBLE_GEOM_GROUPS and _geom_rgba(model, g)[3] > 0]
        _log_geoms(rr, rec, path, model, geoms, False)
        paths.append(path)
    return paths


def log_trials(rec, scene, traces, entity: str = TRIALS, *, gripper=None, every: int = 5,
               force_scale: float = FORCE_SCALE) -> None:
    """Log recorded trials (``Outcomes.traces`` of ``record=`` runs, :mod:`mjxgrasp.trials.trace`), each on its own timeline.

    Trial ``i`` (its GraspSet row, ``TrialTrace.index``) goes on the timeline ``trial_<i>``
    (simulated time: durations in seconds from the trial's start) under ``<entity>/<i>``
    (``<base>``); nothing of it is static, so timeline ``trial_<i>`` shows trial ``i`` only:

    - ``<base>/objects/<j>_<name>``, ``<base>/support``: the scene's geometry as in
      :func:`log_scene` (at t = 0), then a ``Transform3D`` of object ``j`` per logged step;
    - ``<base>/gripper/<body name>`` (only with ``gripper``): the visible geoms of each
      gripper body in its body frame (at t = 0), then its ``Transform3D`` per logged step;
    - ``<base>/tcp``: ``TransformAxes3D`` (:data:`TCP_AXIS_LENGTH`, x closing, z approach)
      and the TCP's ``Transform3D`` per logged step;
    - ``<base>/contacts``: ``Points3D``, the gripper-object contact points (world, m) per
      logged step (an empty batch where there are none);
    - ``<base>/forces``: ``Arrows3D`` from each contact point, the force the gripper exerts
      on the object there (normal and friction), ``force_scale`` metres per newton;
    - ``<base>/plots/object_height``: ``Scalars``, the grasped object's height (world z, m) per
      logged step (the object the engine decided on, else object 0), and
      ``<base>/plots/grip_force``: ``Scalars``, the summed magnitude of the gripper's contact
      forces on the objects (N): the trial's time series, for a TimeSeriesView;
    - ``<base>/phase``: ``TextDocument``, the phase name (``trials.protocol.Phase.NAMES``) at each
      phase change (not subsampled);
    - ``<base>/label``: ``TextLog``, the final label at the trace's last time; green held,
      orange dropped, grey invalid.

    Logged steps are every ``every``-th snapshot and the last one. The geometry is logged
    with ``rec.log`` at t = 0 of the trial's timeline, so it also lands at the stream's
    current time on the other timelines in use (``log_time``, any set with
    ``rec.set_time``, which are left as they are); everything else is sent with
    ``rec.send_columns`` on the trial's timeline only.

    Args:
      rec: a ``rerun.RecordingStream``.
      scene: the :class:`mjxgrasp.Scene` the traces were recorded in.
      traces: :class:`~mjxgrasp.trials.trace.TrialTrace` of distinct rows.
      entity: root entity of the trials (default ``"world/trials"``, inside the 3-D view
        of :func:`blueprint`).
      gripper: the gripper the traces were recorded with, to draw it; None draws the TCP only.
      every: log every ``every``-th step (>= 1; 5 = every 10 ms at the 2 ms timestep).
      force_scale: arrow length per newton in metres (> 0).
    """
    rr = _check_rec(rec)
    from ..world.scene import Scene
    from ..trials.trace import TrialTrace
    from ..trials.protocol import Phase

    if not isinstance(scene, Scene):
        fail("scene", "an mjxgrasp.world.scene.Scene", type(scene).__name__)
    entity = _check_entity("entity", entity)
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        fail("every", "an integer >= 1", repr(every))
    force_scale = positive_number("force_scale", force_scale)
    traces = list(traces)
    if not all(isinstance(t, TrialTrace) and t.object_poses.shape[1] == len(scene.objects) for t in traces):
        fail("traces", f"mjxgrasp.trials.trace.TrialTrace objects of a scene with {len(scene.objects)} objects",
             [type(t).__name__ for t in traces])
    rows = [t.index for t in traces]
    if len(set(rows)) != len(rows):
        fail("traces", "traces of distinct rows (one timeline each)", f"rows {rows}")
    if gripper is not None:
        from ..trials.model import trial_model

        model, names = trial_model(scene, gripper)
        wrist = model.body(names["wrist"]).id
    for trace in traces:
        base, timeline = f"{entity}/{trace.index}", f"trial_{trace.index}"
        if gripper is not None and not (np.all(trace.gripper_body < model.nbody)
                                        and np.all(model.body_rootid[trace.gripper_body] == wrist)):
            fail("gripper", "the gripper the traces were recorded with", f"bodies {trace.gripper_body.tolist()}")
        rec.set_time(timeline, duration=0.0)
        log_scene(rec, scene, base, static=False)
        rec.log(f"{base}/tcp", rr.TransformAxes3D(TCP_AXIS_LENGTH))
        bodies = _log_gripper_geoms(rr, rec, base, model, trace.gripper_body) if gripper is not None else []
        rec.disable_timeline(timeline)
        n = len(trace)
        end = trace.time[-1] if n else 0.0
        rec.send_columns(f"{base}/label", indexes=[rr.TimeColumn(timeline, duration=[end])],
                         columns=rr.TextLog.columns(text=[trace.label],
                                                    color=[_LABEL_COLORS[trace.label.split(":")[0]]]))
        if n == 0:
            continue
        steps = np.arange(0, n, every)
        if steps[-1] != n - 1:
            steps = np.append(steps, n - 1)
        at = rr.TimeColumn(timeline, duration=trace.time[steps])
        _send_poses(rr, rec, f"{base}/tcp", at, trace.tcp_pose[steps])
        for j in range(len(scene.objects)):
            _send_poses(rr, rec, object_entity(scene, j, base), at, trace.object_poses[steps, j])
        for k, path in enumerate(bodies):
            _send_poses(rr, rec, path, at, trace.gripper_poses[steps, k])
        offsets = trace.contact_offsets
        contact = np.concatenate([np.arange(offsets[k], offsets[k + 1]) for k in steps])
        counts = np.diff(offsets)[steps]
        points = trace.contact_pos[contact].astype(np.float32)
        rec.send_columns(f"{base}/contacts", indexes=[at], columns=rr.Points3D.columns(
            positions=points, colors=np.tile(_CONTACT_COLOR, (len(points), 1))).partition(counts))
        rec.send_columns(f"{base}/forces", indexes=[at], columns=rr.Arrows3D.columns(
            origins=points, vectors=(force_scale * trace.contact_force[contact]).astype(np.float32),
            colors=np.tile(_FORCE_COLOR, (len(points), 1))).partition(counts))
        known = trace.obj[trace.obj >= 0]
        grasped = int(known[-1]) if len(known) else 0
        magnitude = np.linalg.norm(trace.contact_force, axis=1)
        force = np.array([magnitude[offsets[k]:offsets[k + 1]].sum() for k in steps])
        rec.send_columns(f"{base}/plots/object_height", indexes=[at],
                         columns=rr.Scalars.columns(scalars=trace.object_poses[steps, grasped, 2]))
        rec.send_columns(f"{base}/plots/grip_force", indexes=[at], columns=rr.Scalars.columns(scalars=force))
        change = np.flatnonzero(np.diff(trace.phase, prepend=-1))
        rec.send_columns(f"{base}/phase", indexes=[rr.TimeColumn(timeline, duration=trace.time[change])],
                         columns=rr.TextDocument.columns(text=[Phase.NAMES[p] for p in trace.phase[change]]))


def log_outcomes(rec, grasps: GraspSet, outcomes, entity: str = "world/outcomes", *, length: float = 0.05) -> None:
    """Log labelled grasps: ``entity`` gets ``Arrows3D``, one per valid grasp, as in
    :func:`log_grasps` (tip at the contact point, along the approach, ``length`` metres),
    coloured by label (green held, orange dropped, grey invalid) and labelled
    ``"row i: <label>"`` (with the robustness where computed)."""
    rr = _check_rec(rec)
    if not isinstance(grasps, GraspSet):
        fail("grasps", "an mjxgrasp.GraspSet", type(grasps).__name__)
    if len(outcomes) != len(grasps):
        fail("outcomes", f"one outcome per grasp ({len(grasps)})", f"{len(outcomes)} outcomes")
    length = positive_number("length", length)
    rows = np.flatnonzero(grasps.valid)
    names = outcomes.names
    colors = np.array([_LABEL_COLORS[LABELS[outcomes.label[i]]] for i in rows], np.uint8).reshape(-1, 3)
    robust = outcomes.robustness
    labels = [f"row {i}: {names[i]}" + (f" (robust {robust[i]:.2f})" if robust is not None else "") for i in rows]
    vectors = (length * grasps.approach[rows]).astype(np.float32).reshape(-1, 3)
    rec.log(_check_entity("entity", entity), rr.Arrows3D(vectors=vectors, origins=grasps.position[rows] - vectors,
                                                         colors=colors, labels=labels))
