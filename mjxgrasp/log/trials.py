"""Grasp trials, each on its own timeline, and their outcomes."""

from __future__ import annotations

import numpy as np

from .._checks import fail, positive_number

from ..grasps import GraspSet
from ..outcomes import LABELS
from .common import CAMERA, VISIBLE_GEOM_GROUPS, _check_entity, _check_rec, _rerun, scene_views
from .geoms import _geom_rgba, _log_geoms, _xyzw
from .scene import log_scene, object_entity


TRIALS = "world/trials"
FORCE_SCALE = 0.001      # m of arrow per N of contact force drawn by log_trials (the Franka's 70 N: 7 cm)
TCP_AXIS_LENGTH = 0.03   # m: the TCP's axes drawn by log_trials
SEAL_GAP_CAP = 5.0       # an unbounded seal gap (a rim ray that hit nothing) is drawn at this many lip tolerances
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
      forces on the objects (N), and for a cup ``<base>/plots/seal_gap``: ``Scalars``, the largest
      rim gap of the step's seal check (m; steps without a check are left out, a rim ray that
      found no surface is drawn at :data:`SEAL_GAP_CAP` times the lip tolerance, or left out
      without ``gripper``) beside
      ``<base>/plots/lip_tolerance`` (the gap at which the seal leaks, with ``gripper``):
      the trial's time series, for a TimeSeriesView (:func:`trials_blueprint`);
    - ``<base>/plots/phase``: ``Scalars``, the phase code (``trials.protocol.Phase``) at each
      phase change, drawn as a staircase: the phase boundaries on the same time axis;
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
        _send_seal_gap(rr, rec, f"{base}/plots", timeline, trace, gripper)
        change = np.flatnonzero(np.diff(trace.phase, prepend=-1))
        changed_at = [rr.TimeColumn(timeline, duration=trace.time[change])]
        rec.send_columns(f"{base}/phase", indexes=changed_at,
                         columns=rr.TextDocument.columns(text=[Phase.NAMES[p] for p in trace.phase[change]]))
        rec.log(f"{base}/plots/phase", rr.SeriesLines(names="phase (" + ", ".join(
            f"{i} {name}" for i, name in enumerate(Phase.NAMES)) + ")", interpolation_mode="StepAfter"), static=True)
        rec.send_columns(f"{base}/plots/phase", indexes=changed_at,
                         columns=rr.Scalars.columns(scalars=trace.phase[change].astype(np.float64)))


def _send_seal_gap(rr, rec, plots: str, timeline: str, trace, gripper) -> None:
    """A cup trial's seal gap at each checked step (as :func:`log_trials` says), and the
    gripper's lip tolerance over the trial where the gripper is given."""
    tolerance = getattr(gripper, "lip_tolerance", None)
    gap = np.minimum(trace.seal_gap, np.inf if tolerance is None else SEAL_GAP_CAP * tolerance)
    checked = np.flatnonzero(np.isfinite(gap))
    if len(checked) == 0:
        return
    rec.send_columns(f"{plots}/seal_gap", indexes=[rr.TimeColumn(timeline, duration=trace.time[checked])],
                     columns=rr.Scalars.columns(scalars=gap[checked]))
    if tolerance is not None:
        rec.send_columns(f"{plots}/lip_tolerance", indexes=[rr.TimeColumn(timeline, duration=trace.time[[0, -1]])],
                         columns=rr.Scalars.columns(scalars=[tolerance, tolerance]))


def trials_blueprint(rows, camera_entity: str = CAMERA, entity: str = TRIALS, *, suction: bool = False):
    """A layout for a recording with trials (:func:`log_trials`): a tab with :func:`blueprint`'s
    views, then one tab per trial row in ``rows``: the trial in 3-D beside its time series
    (object height; grip force; with ``suction`` the seal gap against the lip tolerance; the
    phase staircase). A trial's data lie on its own timeline ``trial_<row>``, which the time panel
    starts on for the first row (pick another there)."""
    _rerun()
    import rerun.blueprint as rrb

    entity = _check_entity("entity", entity)
    rows = [int(r) for r in rows]
    tabs = [scene_views(camera_entity)]
    for row in rows:
        plots = f"/{entity}/{row}/plots"
        tabs.append(rrb.Horizontal(
            rrb.Spatial3DView(name=f"trial {row}", origin="/world", contents=[f"+ /{entity}/{row}/**",
                                                                                f"- {plots}/**"]),
            rrb.Vertical(
                rrb.TimeSeriesView(name="object height (m)", origin=plots, contents=["+ $origin/object_height"]),
                rrb.TimeSeriesView(name="grip force (N)", origin=plots, contents=["+ $origin/grip_force"]),
                *([rrb.TimeSeriesView(name="seal gap (m)", origin=plots,
                                      contents=["+ $origin/seal_gap", "+ $origin/lip_tolerance"])] if suction else []),
                rrb.TimeSeriesView(name="phase", origin=plots, contents=["+ $origin/phase"]),
            ),
            column_shares=[3, 2], name=f"trial {row}"))
    time_panel = rrb.TimePanel(timeline=f"trial_{rows[0]}") if rows else None
    return rrb.Blueprint(rrb.Tabs(*tabs), *([time_panel] if time_panel else []), collapse_panels=False)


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
