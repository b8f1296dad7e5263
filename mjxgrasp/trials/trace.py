"""Step-by-step records of chosen grasp trials, made by the engine that labels them, in the same run.

``run_trials(..., record=rows)`` on either engine (and ``mg.evaluate(..., record=rows)``) records
the chosen rows while it labels them: :attr:`mjxgrasp.Outcomes.traces` holds one
:class:`TrialTrace` per row, the gripper's TCP and bodies, the objects, the gripper-object
contacts with their forces, the phase and the final label of that very trial.
:func:`mjxgrasp.log.log_trials` draws them in rerun, each trial on its own timeline.

Snapshot ``k`` is the state at ``t_k = k * timestep``, taken after step ``k``, when the
kinematics (``xpos``, ``site_xpos``, ...) and the contacts of the engine's data still belong to
the state the step started from (``mj_step`` and ``mjx.step`` both compute them before
integrating), so poses and contacts of a snapshot are consistent with each other. A trace ends
where its trial's result was decided (collision at pre-grasp, no contact, unsealed, unstable:
the C engine stops stepping it; MJX keeps stepping it, unrecorded); one stopped by a collision
at pre-grasp has no snapshot (T = 0).

The engines' recorders: :class:`MujocoRecorder` (MuJoCo C, one ``MjData``) and the MJX engine's
snapshot of its batch (:func:`mjxgrasp.trials.mjx_contacts.trace_contacts` for the contacts,
which keeps at most :data:`~mjxgrasp.trials.model.MJX_MAX_CONTACTS` gripper-object contacts of a
step). Quaternions are (w, x, y, z), as in MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from .._checks import fail
from .model import TrialLayout, gripper_object_contacts
from .protocol import TrialConfig, phase_at

__all__ = ["MujocoRecorder", "TraceSteps", "TrialTrace", "check_record", "make_trace", "with_traces"]


@dataclass(frozen=True)
class TrialTrace:
    """One trial, step by step (T snapshots, B gripper bodies, K contacts over all steps).

    Attributes:
      index: the trial's row in the GraspSet it was recorded from.
      label: the outcome's name (:attr:`mjxgrasp.Outcomes.names`), e.g. ``"held"`` or
        ``"invalid: no contact"``.
      engine: the engine that ran (and labelled) the trial (:attr:`mjxgrasp.Outcomes.engine`).
      time: (T,) float64 seconds from the trial's start, ``k * timestep``.
      phase: (T,) int8 :class:`mjxgrasp.trials.protocol.Phase` code at each time.
      obj: (T,) int32 index of the grasped object as the engine knew it then (-1 unknown:
        a jaw decides at the end of the close phase, a cup at each lip contact until it seals).
      tcp_pose: (T, 7) position (m) and quaternion of the gripper's TCP site, world frame.
      gripper_body: (B,) int32 ids, in the trial model (:func:`mjxgrasp.trials.model.trial_model`
        of the same scene and gripper), of the gripper's bodies that have geoms.
      gripper_poses: (T, B, 7) world pose (position m, quaternion) of each of those bodies.
      object_poses: (T, n_objects, 7) world pose of each object's body.
      contact_offsets: (T + 1,) int64: the contacts of step ``k`` are rows
        ``contact_offsets[k]:contact_offsets[k + 1]`` of the two arrays below.
      contact_pos: (K, 3) world points (m) of the gripper-object contacts.
      contact_force: (K, 3) newtons, world frame: the force the gripper exerts on the
        object at each contact (normal and friction, as ``mujoco.mj_contactForce`` gives them).
      qpos: (T, nq) the trial model's joint positions (objects' free joints, the gripper's
        joints) after step ``k``, i.e. integrated to ``t_k + timestep``, one timestep ahead of
        the snapshot's poses: to replay the trial in MuJoCo's viewer (:mod:`mjxgrasp.review.viewer`).
      sealed: (T,) bool, a cup is sealed after the step's seal check (False for a jaw).
      seal_gap: (T,) float64 metres, a cup's largest rim gap ``|g|`` measured by the step's seal
        check (:mod:`mjxgrasp.trials.vacuum`; ``inf`` where a rim ray found no surface); NaN at
        steps without a check (not touching, or a jaw). The seal holds while it stays within
        the cup's ``lip_tolerance``.
    """

    index: int
    label: str
    engine: str
    time: np.ndarray
    phase: np.ndarray
    obj: np.ndarray
    tcp_pose: np.ndarray
    gripper_body: np.ndarray
    gripper_poses: np.ndarray
    object_poses: np.ndarray
    contact_offsets: np.ndarray
    contact_pos: np.ndarray
    contact_force: np.ndarray
    qpos: np.ndarray
    sealed: np.ndarray
    seal_gap: np.ndarray

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def contacts(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Points (k, 3) m and forces (k, 3) N of the contacts at step ``k``."""
        s = slice(self.contact_offsets[k], self.contact_offsets[k + 1])
        return self.contact_pos[s], self.contact_force[s]


class TraceSteps(NamedTuple):
    """What an engine's recorder hands over for one trial: T snapshots, K contacts in all."""

    obj: np.ndarray             #: (T,) int, the object known at each step (-1 none)
    tcp_pose: np.ndarray        #: (T, 7) TCP position and quaternion
    gripper_poses: np.ndarray   #: (T, B, 7) poses of the gripper's bodies with geoms
    object_poses: np.ndarray    #: (T, n_objects, 7) poses of the objects' bodies
    contact_count: np.ndarray   #: (T,) int, gripper-object contacts of each step
    contact_pos: np.ndarray     #: (K, 3) their points, step after step
    contact_force: np.ndarray   #: (K, 3) the gripper's force on the object at each
    qpos: np.ndarray            #: (T, nq) the trial model's joint positions
    sealed: np.ndarray          #: (T,) bool, the rules' seal after each step's update
    seal_gap: np.ndarray        #: (T,) float, the rules' ``seal_gap`` after each step's update


def make_trace(index: int, label: str, engine: str, config: TrialConfig, gripper_body: np.ndarray,
               steps: TraceSteps) -> TrialTrace:
    """The :class:`TrialTrace` of GraspSet row ``index`` from its recorder's ``steps``."""
    n_steps, n_bodies = len(steps.obj), len(gripper_body)
    time = np.arange(n_steps) * config.timestep
    return TrialTrace(
        index=int(index), label=label, engine=engine, time=time,
        phase=np.asarray(phase_at(config, time), np.int8), obj=np.asarray(steps.obj, np.int32).reshape(n_steps),
        tcp_pose=np.asarray(steps.tcp_pose, np.float64).reshape(n_steps, 7),
        gripper_body=np.asarray(gripper_body, np.int32),
        gripper_poses=np.asarray(steps.gripper_poses, np.float64).reshape(n_steps, n_bodies, 7),
        object_poses=np.asarray(steps.object_poses, np.float64),
        contact_offsets=np.concatenate([[0], np.cumsum(steps.contact_count)]).astype(np.int64),
        contact_pos=np.asarray(steps.contact_pos, np.float64).reshape(-1, 3),
        contact_force=np.asarray(steps.contact_force, np.float64).reshape(-1, 3),
        qpos=np.asarray(steps.qpos, np.float64).reshape(n_steps, np.shape(steps.qpos)[-1]),
        sealed=np.asarray(steps.sealed, bool).reshape(n_steps),
        seal_gap=np.asarray(steps.seal_gap, np.float64).reshape(n_steps))


def with_traces(outcomes, steps: dict, config: TrialConfig, gripper_body):
    """``outcomes`` (an :class:`mjxgrasp.Outcomes`) with the traces of the recorded ``steps``
    ({GraspSet row: :class:`TraceSteps`}) attached, labelled by the outcomes' own names."""
    names = outcomes.names
    traces = tuple(make_trace(row, names[row], outcomes.engine, config, gripper_body, steps[row])
                   for row in sorted(steps))
    return replace(outcomes, traces=traces)


def check_record(record, grasps) -> np.ndarray:
    """``record`` (the rows to record) as a sorted int64 array of distinct, valid rows of ``grasps``;
    None records nothing."""
    if record is None:
        return np.zeros(0, np.int64)
    n = len(grasps)
    expected = f"None or distinct integer rows from 0 to {n - 1} of valid (non-padding) grasps"
    rows = np.asarray(record)
    if rows.ndim != 1 or (rows.size and rows.dtype.kind not in "iu"):
        fail("record", expected, repr(record))
    rows = rows.astype(np.int64)
    out = rows[(rows < 0) | (rows >= n)]
    if len(out):
        fail("record", expected, f"out-of-range rows {out.tolist()}")
    if len(np.unique(rows)) != len(rows):
        fail("record", expected, f"repeated rows in {rows.tolist()}")
    padding = rows[~grasps.valid[rows]]
    if len(padding):
        fail("record", expected, f"padding rows {padding.tolist()}")
    return np.sort(rows)


def _pose(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(..., 7) from positions (..., 3) and quaternions (..., 4)."""
    return np.concatenate([pos, quat], axis=-1)


class MujocoRecorder:
    """The C engine's recorder of one trial: ``recorder(data, obj)`` after every ``mj_step``, then
    ``recorder.seal(sealed, gap)`` after the rules' update of that step."""

    def __init__(self, model, layout: TrialLayout):
        self.model, self.layout = model, layout
        self.tcp, self.gripper, self.objects, self.obj, self.points, self.forces = [], [], [], [], [], []
        self.sealed, self.gap, self.qpos = [], [], []

    def seal(self, sealed: bool, gap: float) -> None:
        """The rules' seal and seal gap after the update of the step recorded last."""
        self.sealed.append(bool(sealed))
        self.gap.append(float(gap))

    def __call__(self, data, obj: int) -> None:
        import mujoco

        layout = self.layout
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, data.site_xmat[layout.tcp])
        self.tcp.append(_pose(data.site_xpos[layout.tcp], quat))
        self.gripper.append(_pose(data.xpos[layout.gripper_body], data.xquat[layout.gripper_body]))
        self.objects.append(_pose(data.xpos[layout.object_body], data.xquat[layout.object_body]))
        self.obj.append(obj)
        idx = gripper_object_contacts(layout, data)[0]
        wrench = np.zeros(6)
        forces = np.zeros((len(idx), 3))
        for n, i in enumerate(idx.tolist()):
            mujoco.mj_contactForce(self.model, data, i, wrench)
            # The contact frame's normal points from geom1 to geom2: frame^T f is the force on geom2.
            on_geom2 = data.contact.frame[i].reshape(3, 3).T @ wrench[:3]
            forces[n] = on_geom2 if layout.geom_gripper[data.contact.geom[i, 0]] else -on_geom2
        self.points.append(data.contact.pos[idx].copy())
        self.forces.append(forces)
        self.qpos.append(data.qpos.copy())

    def steps(self) -> TraceSteps:
        """The steps recorded so far."""
        n, layout = len(self.tcp), self.layout
        return TraceSteps(np.asarray(self.obj, np.int32), np.asarray(self.tcp).reshape(n, 7),
                          np.asarray(self.gripper).reshape(n, len(layout.gripper_body), 7),
                          np.asarray(self.objects).reshape(n, len(layout.object_body), 7),
                          np.array([len(p) for p in self.points], np.int64),
                          np.concatenate([np.zeros((0, 3)), *self.points]),
                          np.concatenate([np.zeros((0, 3)), *self.forces]),
                          np.asarray(self.qpos).reshape(n, self.model.nq),
                          np.asarray(self.sealed, bool), np.asarray(self.gap, np.float64))
