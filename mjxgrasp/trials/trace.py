"""Step-by-step records of chosen grasp trials (MuJoCo C engine), for logging and inspection.

:func:`record_trials` reruns chosen rows of a :class:`~mjxgrasp.GraspSet` with
:func:`mjxgrasp.trials.mujoco_engine.run_trials` (one worker, a recorder per trial) and returns one
:class:`TrialTrace` per row: the gripper's TCP and bodies, the objects, the gripper-object
contacts with their forces, the phase and the final label. :func:`mjxgrasp.log.log_trials`
draws them in rerun, each trial on its own timeline.

Snapshot ``k`` is the state at ``t_k = k * timestep``: the recorder runs after each
``mj_step``, when the kinematics (``xpos``, ``site_xpos``, ...) and the contacts in ``MjData``
still belong to the state the step started from, so poses and contacts of a snapshot are
consistent with each other. A trial that stops early (collision at pre-grasp, no contact,
unsealed, unstable) has a short trace; one stopped by a collision at pre-grasp has none (T = 0).

Quaternions are (w, x, y, z), as in MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import fail
from ..grasps import GraspSet
from .mujoco_engine import run_trials
from .inputs import checked_inputs
from .model import TrialLayout, gripper_object_contacts
from .protocol import TrialConfig, phase_at

__all__ = ["TrialTrace", "record_trials"]


@dataclass(frozen=True)
class TrialTrace:
    """One trial, step by step (T snapshots, B gripper bodies, K contacts over all steps).

    Attributes:
      index: the trial's row in the GraspSet it was recorded from.
      label: the outcome's name (:attr:`mjxgrasp.Outcomes.names`), e.g. ``"held"`` or
        ``"invalid: no contact"``.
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
        object at each contact (normal and friction, ``mujoco.mj_contactForce``).
    """

    index: int
    label: str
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

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def contacts(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Points (k, 3) m and forces (k, 3) N of the contacts at step ``k``."""
        s = slice(self.contact_offsets[k], self.contact_offsets[k + 1])
        return self.contact_pos[s], self.contact_force[s]


def _pose(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """(..., 7) from positions (..., 3) and quaternions (..., 4)."""
    return np.concatenate([pos, quat], axis=-1)


class _Recorder:
    """The per-step buffers of one trial; ``recorder(data, obj)`` after every ``mj_step``."""

    def __init__(self, model, layout: TrialLayout):
        self.model, self.layout = model, layout
        self.bodies = np.unique(model.geom_bodyid[layout.geom_gripper])      # the gripper's bodies with geoms
        self.tcp, self.gripper, self.objects, self.obj, self.points, self.forces = [], [], [], [], [], []

    def __call__(self, data, obj) -> None:
        import mujoco

        layout = self.layout
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, data.site_xmat[layout.tcp])
        self.tcp.append(_pose(data.site_xpos[layout.tcp], quat))
        self.gripper.append(_pose(data.xpos[self.bodies], data.xquat[self.bodies]))
        self.objects.append(_pose(data.xpos[layout.object_body], data.xquat[layout.object_body]))
        self.obj.append(-1 if obj is None else obj)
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

    def trace(self, index: int, label: str, config: TrialConfig) -> TrialTrace:
        n_steps = len(self.tcp)
        time = np.arange(n_steps) * config.timestep
        counts = [len(p) for p in self.points]
        return TrialTrace(
            index=index, label=label, time=time,
            phase=np.asarray(phase_at(config, time), np.int8),
            obj=np.asarray(self.obj, np.int32),
            tcp_pose=np.asarray(self.tcp, np.float64).reshape(n_steps, 7),
            gripper_body=self.bodies.astype(np.int32),
            gripper_poses=np.asarray(self.gripper, np.float64).reshape(n_steps, len(self.bodies), 7),
            object_poses=np.asarray(self.objects, np.float64).reshape(n_steps, len(self.layout.object_body), 7),
            contact_offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            contact_pos=np.concatenate([np.zeros((0, 3)), *self.points]),
            contact_force=np.concatenate([np.zeros((0, 3)), *self.forces]),
        )


def _check_rows(indices, grasps: GraspSet) -> np.ndarray:
    """``indices`` as an int64 array of distinct, valid rows of ``grasps``."""
    n = len(grasps)
    expected = f"distinct integer rows from 0 to {n - 1} of valid (non-padding) grasps"
    rows = np.asarray(indices)
    if rows.ndim != 1 or (rows.size and rows.dtype.kind not in "iu"):
        fail("indices", expected, repr(indices))
    rows = rows.astype(np.int64)
    out = rows[(rows < 0) | (rows >= n)]
    if len(out):
        fail("indices", expected, f"out-of-range rows {out.tolist()}")
    if len(np.unique(rows)) != len(rows):
        fail("indices", expected, f"repeated rows in {rows.tolist()}")
    padding = rows[~grasps.valid[rows]]
    if len(padding):
        fail("indices", expected, f"padding rows {padding.tolist()}")
    return rows


def record_trials(scene, grasps: GraspSet, gripper, indices, config: TrialConfig | None = None, *,
                  object_index: int | None = None, scales=None) -> list[TrialTrace]:
    """Run the trials of the chosen grasps on MuJoCo C and record every step of each.

    The trials are exactly those of :func:`mjxgrasp.trials.mujoco_engine.run_trials` on the same
    arguments (same labels): the chosen rows (and their ``scales`` rows) are run as a GraspSet
    of their own, on one worker.

    Args:
      scene: a :class:`mjxgrasp.Scene`.
      grasps: grasps in the world frame (a :class:`mjxgrasp.GraspSet`).
      gripper: a :class:`mjxgrasp.ParallelJaw` or :class:`mjxgrasp.SuctionCup`.
      indices: distinct rows of ``grasps`` to record (valid ones), in the order wanted.
      config: the trial; default as in ``run_trials`` (``trials.protocol.SUCTION_CONFIG`` for a cup).
      object_index: the object to grasp, as in ``run_trials``.
      scales: optional (N, 3) per-trial friction, mass and vacuum factors for all N rows of
        ``grasps``, as in ``run_trials``.

    Returns:
      One :class:`TrialTrace` per entry of ``indices``, in that order.
    """
    config, scales = checked_inputs(scene, grasps, gripper, config, object_index, scales)
    rows = _check_rows(indices, grasps)
    recorders = {}

    def recorder(j, model, layout):
        recorders[j] = _Recorder(model, layout)
        return recorders[j]

    outcomes = run_trials(scene, grasps.take(rows), gripper, config, object_index=object_index,
                          scales=scales[rows], workers=1, recorder_factory=recorder)
    return [recorders[j].trace(int(row), name, config) for j, (row, name) in enumerate(zip(rows, outcomes.names))]
