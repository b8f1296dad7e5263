"""MuJoCo C engine for grasp trials, jaw and suction (the reference the MJX engine is checked against).

The trial (phases, wrist trajectory, closure command) is :mod:`mjxgrasp.trials.protocol`, its per-step
rules and labels are :mod:`mjxgrasp.trials.rules`; this module only *runs* them on MuJoCo C:

- the wrist trajectory of every trial is precomputed once with
  :func:`mjxgrasp.trials.protocol.wrist_target` (vectorised over steps and trials) and written into
  ``data.mocap_pos`` / ``data.mocap_quat`` step by step;
- trials run in blocks of about :data:`_BLOCK_TRIALS`, each trial on its own ``MjData`` and its
  own copy of the model (with its friction, mass and vacuum factors), stepped in lockstep with
  ``mj_step``: after each step the block's fields are copied into arrays and the gripper-object
  contacts reduced per trial (``mj_contactForce``), and the rules run once on NumPy over the
  block; a trial whose result is decided is not stepped again;
- the cup's seal check casts its rim rays with ``mj_ray`` against the render geoms
  (primitives, visual meshes; past the cup's own body), for the trials that need it at that step;
- MuJoCo's bad-acceleration reset (``mjWARN_BADQACC``, which would otherwise silently reset the
  state) counts as non-finite: ``invalid: unstable simulation``.

Cores are used by a process pool (``workers``; threads do not help: the per-step Python work
holds the GIL) whose workers end with their parent, even a killed one (:mod:`mjxgrasp.workers`). The model and the schedule are sent to each worker once; blocks take every
n-th trial, so that a run of neighbouring candidates that end early (all in collision, say)
spreads over the workers. No randomness anywhere: the same inputs give bitwise identical
:class:`Outcomes`, whatever the number of workers or the block size.

Per-trial physics (the robustness perturbations of :func:`mjxgrasp.trials.evaluate`): ``scales``
(N, 3) multiplies, for one trial, the sliding friction of every geom (so every contact's
friction, the gripper's at the pads and the lip, the larger of the two geoms' elsewhere,
scales by the same factor), the mass and inertia of every object, and the cup's vacuum pull.
The derived constants of the model (``mj_setConst``) are not recomputed, exactly as in the MJX
engine.

Free-floating trials (``TrialConfig.free_floating``): the support's geoms do not collide,
every object is held at its initial pose (``qpos`` reset, ``qvel`` zeroed before each step)
until ``TrialConfig.release`` (the end of the close phase, or its start), then released; the lift goes along -approach and "risen"
is measured along it.

The model (:func:`mjxgrasp.trials.model.prepared_model`) is the one the MJX engine runs too:
cylinders collide as prism hulls there (:mod:`mjxgrasp.world.collision`).
"""

from __future__ import annotations

import copy
from concurrent.futures import as_completed
from functools import lru_cache
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import fail
from ..grasps import GraspSet
from . import vacuum
from ..grippers import ParallelJaw, SuctionCup
from ..kernels import raycast as kr
from ..kernels.precision import full_precision
from ..outcomes import Outcomes
from ..progress import progress
from ..world.render import RENDER_GROUPS
from ..workers import default_workers, process_pool
from ..world.scene import Scene
from .protocol import DEFAULT_CONFIG, SUCTION_CONFIG, TrialConfig, wrist_target
from .inputs import checked_inputs, one_model, unsimulated
from .model import TrialLayout, classify_contacts, lift_directions, prepared_model
from .neighbours import run_by_target
from .trace import MujocoRecorder, check_record, with_traces
from .rules import (MAX_OBJECT_SPEED, Observation, PullKinematics, Schedule, gripper_rules, initial_state,
                          outcome_fields, risen, update)

__all__ = ["MAX_OBJECT_SPEED", "TrialPlan", "finish_trials", "plan_trials", "run_jaw_trials", "run_plan_block",
           "run_suction_trials", "run_trials"]

# Trajectories are computed for this many trials at a time (bounds memory: T x 12 floats each).
_CHUNK = 256
# Trials stepped in lockstep in one block (the rules' update is vectorised over a block).
_BLOCK_TRIALS = 32


@lru_cache(maxsize=16)
def _trajectory_fn(config: TrialConfig):
    """jit(vmap(wrist_target)) over trials for all step times of ``config`` (compiled once per config)."""
    t = jnp.arange(config.n_steps, dtype=jnp.float32) * jnp.float32(config.timestep)
    def one(p, r):
        pos, rot = wrist_target(config, p, r, t)
        return pos, kr.mat_to_quat(rot)
    return jax.jit(full_precision(jax.vmap(one)))   # the MJX engine's wrist targets, on any device


def _trajectories(config: TrialConfig, position: np.ndarray, rotation: np.ndarray):
    """Wrist targets of every step: positions (N, T, 3) and quaternions (N, T, 4), float64.

    Step ``k`` integrates from ``t_k = k * timestep``; the target it uses is the one at ``t_k``.
    """
    fn = _trajectory_fn(config)
    pos, quat = [], []
    for start in range(0, len(position), _CHUNK):
        p, q = fn(jnp.asarray(position[start:start + _CHUNK], jnp.float32),
                  jnp.asarray(rotation[start:start + _CHUNK], jnp.float32))
        pos.append(np.asarray(p, np.float64))
        quat.append(np.asarray(q, np.float64))
    return np.concatenate(pos), np.concatenate(quat)


def _rim_gaps(model, data, layout: TrialLayout, obj: int, cup: SuctionCup, rim_local: np.ndarray) -> np.ndarray:
    """Gaps (n_rim,) between the lip plane and object ``obj`` under each rim point, now (MuJoCo rays).

    The rays of :func:`mjxgrasp.trials.vacuum.rim_rays` (``rim_local``: their origins in the lip
    site's frame), cast with ``mj_ray`` past the cup's own geoms; inf where a ray misses the
    object or meets another body first.
    """
    import mujoco

    rot = data.site_xmat[layout.lip_site].reshape(3, 3)
    origins = data.site_xpos[layout.lip_site] + rim_local @ rot.T
    gaps = np.full(len(origins), np.inf)
    geom = np.zeros(1, np.int32)
    groups = np.asarray(RENDER_GROUPS, np.uint8)
    for i, origin in enumerate(origins):
        dist = mujoco.mj_ray(model, data, origin, rot[:, 2].copy(), groups, 1, layout.cup_body, geom)
        if dist >= 0 and model.geom_bodyid[geom[0]] == layout.object_body[obj]:
            gaps[i] = dist - cup.lip_tolerance
    return gaps


def _scale_model(model, base: dict, layout: TrialLayout, scale: np.ndarray) -> None:
    """Set the trial's friction and object mass factors on ``model`` (from the unscaled ``base``)."""
    model.geom_friction[:, 0] = base["friction"] * scale[0]
    model.body_mass[layout.object_body] = base["mass"] * scale[1]
    model.body_inertia[layout.object_body] = base["inertia"] * scale[1]


def _rim_local(gripper) -> np.ndarray | None:
    """Origins (n_rim, 3) of the cup's rim rays in the lip site's frame (None for a jaw); computed
    in the calling process, so that worker processes run no JAX."""
    if not isinstance(gripper, SuctionCup):
        return None
    origins, _ = vacuum.rim_rays(jnp.zeros(3), jnp.array([0.0, 0.0, 1.0]), gripper.radius, gripper.lip_tolerance)
    return np.asarray(origins, np.float64)


class _Shared(NamedTuple):
    """What every block of a call shares: the trial model and its names, the call's
    :class:`~mjxgrasp.trials.rules.Schedule`, the gripper's rules and the cup's rim-ray origins."""

    model: object
    names: dict
    schedule: Schedule
    rules: object
    rim_local: np.ndarray | None


_WORKER_SHARED: list = []          # a worker process's _Shared, set once by its pool initializer


def _set_worker_shared(shared: _Shared) -> None:
    _WORKER_SHARED[:] = [shared]


def _run_worker_block(pos, quat, lift_dirs, scales, record):
    """:func:`_run_block` in a worker process, on the call's :class:`_Shared` given at its start."""
    return _run_block(_WORKER_SHARED[0], pos, quat, lift_dirs, scales, record)


class _Block:
    """B trials stepped in lockstep, each on its own ``MjData`` and its own (scaled) copy of the
    model. :meth:`observe` copies a trial's raw fields into the block's arrays (plain row copies),
    :meth:`observation` turns them into the rules' :class:`~mjxgrasp.trials.rules.Observation`
    for the whole block at once."""

    def __init__(self, shared: _Shared, scales: np.ndarray):
        import mujoco

        model, names, schedule = shared.model, shared.names, shared.schedule
        self.layout = layout = TrialLayout(model, names, schedule.n_objects)
        base = {"friction": model.geom_friction[:, 0].copy(), "mass": model.body_mass[layout.object_body].copy(),
                "inertia": model.body_inertia[layout.object_body].copy()}
        self.models = []
        for scale in scales:
            m = copy.copy(model)
            _scale_model(m, base, layout, scale)
            self.models.append(m)
        self.datas = [mujoco.MjData(m) for m in self.models]
        b, n = len(scales), schedule.n_objects
        self.pads = shared.rules.pads
        self.qpos, self.qvel = np.zeros((b, model.nq)), np.zeros((b, model.nv))
        self.xpos, self.xipos = np.zeros((b, model.nbody, 3)), np.zeros((b, model.nbody, 3))
        self.xquat = np.zeros((b, model.nbody, 4))
        self.site_xpos, self.site_xmat = np.zeros((b, model.nsite, 3)), np.zeros((b, model.nsite, 9))
        self.warnings = np.zeros(b, np.int64)
        self.warnings0 = np.zeros(b, np.int64)                # bad-acceleration warnings after the first forward pass
        self.ncon = np.zeros(b, np.int64)
        self.pad_counts = np.zeros((b, len(self.pads), n), np.int64)
        self.force = np.zeros((b, n))
        self.gripper_other = np.zeros(b, bool)
        self.pulled = np.append(layout.object_body, layout.cup_body) if layout.suction else None
        self._force = np.zeros(6)

    def observe(self, i: int) -> None:
        """Copy trial ``i``'s fields into row ``i`` and reduce its contacts (``mj_contactForce``)."""
        import mujoco

        layout, data = self.layout, self.datas[i]
        self.qpos[i], self.qvel[i] = data.qpos, data.qvel
        self.xpos[i], self.xipos[i], self.xquat[i] = data.xpos, data.xipos, data.xquat
        self.site_xpos[i], self.site_xmat[i] = data.site_xpos, data.site_xmat
        self.warnings[i] = data.warning[layout.badqacc].number
        self.ncon[i] = data.ncon
        self.pad_counts[i] = 0
        self.force[i] = 0.0
        self.gripper_other[i] = False
        geom = data.contact.geom
        if len(geom) == 0 or not np.any(layout.geom_gripper[geom]):      # no gripper contact: nothing to count
            return
        other, cobj, cpad = classify_contacts(layout.geom_gripper, layout.geom_pad, layout.geom_object, geom)
        self.gripper_other[i] = bool(np.any(other))
        for c in np.flatnonzero(cobj >= 0).tolist():
            mujoco.mj_contactForce(self.models[i], data, c, self._force)
            self.force[i, cobj[c]] += self._force[0]
            if cpad[c] in self.pads:
                self.pad_counts[i, self.pads.index(cpad[c]), cobj[c]] += 1

    def observation(self) -> Observation:
        """The rules' observation of every trial of the block, from the rows last observed."""
        layout = self.layout
        velocity = layout.object_velocity(np, self.qvel)
        finite = np.isfinite(self.qpos.sum(axis=1) + self.qvel.sum(axis=1)) & (self.warnings == self.warnings0)
        return Observation(
            finite=finite, object_speed=np.sqrt(np.max(np.sum(velocity * velocity, axis=2), axis=1)),
            object_pos=self.xpos[:, layout.object_body],
            object_pose=layout.object_pose(np, self.qpos, self.xpos, self.xquat), tcp_pos=self.site_xpos[:, layout.tcp],
            tcp_rot=self.site_xmat[:, layout.tcp].reshape(-1, 3, 3),
            opening_rate=(np.zeros(len(self.qvel)) if layout.suction else self.qvel[:, layout.finger_dofs].sum(axis=1)),
            pad_counts=self.pad_counts, force=self.force, n_active=self.ncon, gripper_other=self.gripper_other)

    def pull_kinematics(self) -> PullKinematics:
        """The cup's pull inputs of every trial: the lip site and the pulled bodies' centres of mass."""
        lip = self.layout.lip_site
        return PullKinematics(self.site_xpos[:, lip], self.site_xmat[:, lip].reshape(-1, 3, 3),
                              self.xipos[:, self.pulled])


def _run_block(shared: _Shared, pos, quat, lift_dirs, scales, record):
    """Trials of one block, in lockstep under the rules of :mod:`mjxgrasp.trials.rules`; returns the
    :class:`~mjxgrasp.outcomes.Outcomes` fields of its trials and the
    :class:`~mjxgrasp.trials.trace.TraceSteps` of those that ``record`` (B,) bool marks, by their
    position in the block."""
    import mujoco

    schedule, rules = shared.schedule, shared.rules
    gripper = rules.gripper
    block = _Block(shared, scales)
    layout, datas, models = block.layout, block.datas, block.models
    b = len(pos)
    max_pull = (gripper.max_pull if layout.suction else 0.0) * scales[:, 2]
    recorders = {int(j): MujocoRecorder(models[j], layout) for j in np.flatnonzero(record)}
    qa = layout.wrist_qadr
    for i, data in enumerate(datas):
        data.qpos[qa:qa + 3], data.qpos[qa + 3:qa + 7] = pos[i, 0], quat[i, 0]
        data.mocap_pos[layout.mocap], data.mocap_quat[layout.mocap] = pos[i, 0], quat[i, 0]
        if not layout.suction:
            data.ctrl[layout.actuator] = gripper.stroke
        mujoco.mj_forward(models[i], data)
        block.warnings0[i] = data.warning[layout.badqacc].number
        block.observe(i)
    obs = block.observation()
    state = initial_state(np, schedule, rules, obs)
    start = obs.object_pose[:, :, :3].copy()
    held_q = np.stack([d.qpos[layout.object_q].copy() for d in datas])

    def gaps(obj, need):
        g = np.full((b, len(shared.rim_local)), np.inf)
        for i in np.flatnonzero(need):
            g[i] = _rim_gaps(models[i], datas[i], layout, int(obj[i]), gripper, shared.rim_local)
        return g

    for k in range(schedule.n_steps):
        live = np.flatnonzero(~state.stopped)
        if len(live) == 0:
            break
        kin = block.pull_kinematics() if rules.needs_kinematics else None
        controls = rules.controls(np, schedule, state, k, kin, max_pull)
        for i in live.tolist():
            data = datas[i]
            data.mocap_pos[layout.mocap] = pos[i, k]
            data.mocap_quat[layout.mocap] = quat[i, k]
            if k < schedule.release:                            # free-floating objects held until released
                data.qpos[layout.object_q] = held_q[i]
                data.qvel[layout.object_v] = 0.0
            if controls.ctrl is not None:
                data.ctrl[layout.actuator] = controls.ctrl[i]
            if controls.xfrc is not None:
                data.xfrc_applied[block.pulled] = controls.xfrc[i]
            mujoco.mj_step(models[i], data)
            if i in recorders:
                recorders[i](data, int(state.object[i]))
            block.observe(i)
        obs = block.observation()
        state = update(np, schedule, rules, state, obs, k, gaps)
        for i in live.tolist():
            if i in recorders:
                recorders[i].seal(state.sealed[i], state.seal_gap[i])
    fields = outcome_fields(schedule, rules, state, risen(np, state, start, obs.object_pose, lift_dirs))
    return fields, {j: r.steps() for j, r in recorders.items()}


def run_trials(scene: Scene, grasps: GraspSet, gripper, config: TrialConfig | None = None, *,
               object_index: int | None = None, scales=None, workers: int | None = 1, record=None) -> Outcomes:
    """Run one trial per valid grasp on MuJoCo C and label it (jaw or cup: module docstring).

    Each trial starts from the scene's settled state with the wrist (free joint) and its
    mocap target at the pre-grasp pose (:func:`~mjxgrasp.trials.protocol.wrist_target` at t = 0),
    gripper open, then follows the trial of ``config``.

    Args:
      scene: the objects and their support.
      grasps: N grasps in the world frame (TCP position (N, 3) m, rotation (N, 3, 3) with x
        closing and z approach); invalid (padding) rows get ``invalid: no contact`` without
        simulation.
      gripper: a :class:`mjxgrasp.ParallelJaw` or :class:`mjxgrasp.SuctionCup`.
      config: the trial; default ``trials.protocol.DEFAULT_CONFIG`` for a jaw, ``trials.protocol.SUCTION_CONFIG``
        (2 mm press) for a cup.
      object_index: the object to grasp; default: the one the pads touch at the end of the
        close phase (the cup: the one it seals on, else the one its lip last touched).
      scales: optional (N, 3) per-trial factors on friction, object mass and vacuum (module
        docstring); default all 1.
      workers: processes (None: every core this process may use); the results do not depend on it.
      record: optional distinct valid rows whose trials are recorded step by step as they run
        (:mod:`mjxgrasp.trials.trace`), into ``Outcomes.traces``.

    Returns:
      :class:`~mjxgrasp.outcomes.Outcomes` of N trials: ``time_held`` (s from the lift's
      start until no pad touches the object any more, or the seal broke: a jaw contact lost
      for a few steps and regained, as at the lift's abrupt stop, is not a drop), ``slip``
      (m, the object's displacement in the TCP frame from the end of the close phase to the
      end or the drop), ``peak_force`` (N, largest sum of normal forces between gripper and
      object, ``mj_contactForce``), ``final_pose`` (object position and quaternion at the end).
    """
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        fail("workers", "None or an integer >= 1", repr(workers))
    config, _ = checked_inputs(scene, grasps, gripper, config, object_index, scales)
    if config.fix_neighbours:
        return run_by_target(run_trials, scene, grasps, gripper, config, object_index=object_index, scales=scales,
                             record=None if record is None else check_record(record, grasps), workers=workers)
    plan = plan_trials(scene, grasps, gripper, config, object_index=object_index, scales=scales, record=record,
                       blocks_at_least=workers)
    if not plan.blocks:
        return finish_trials(plan, [])
    workers = max(1, min(workers, len(plan.rows)))
    if workers == 1:
        parts = []
        with progress(len(plan.rows), "trials") as bar:
            for args, b in zip(plan.block_args, plan.blocks):
                parts.append(_run_block(plan.shared, *args))
                bar.update(len(b))
    else:
        with process_pool(workers, _set_worker_shared, (plan.shared,)) as pool, \
                progress(len(plan.rows), "trials") as bar:                              # forked before the bar's thread
            futures = {pool.submit(_run_worker_block, *args): len(b) for args, b in zip(plan.block_args, plan.blocks)}
            for future in as_completed(futures):
                bar.update(futures[future])
            parts = [f.result() for f in futures]
    return finish_trials(plan, parts)


class TrialPlan(NamedTuple):
    """A call's trials prepared on the host (:func:`plan_trials`): everything but the stepping.

    ``shared`` and each of ``block_args`` go to :func:`run_plan_block` (in any process: it uses
    MuJoCo and NumPy only, no JAX); :func:`finish_trials` puts the blocks' results together."""

    scene: Scene
    n: int
    object_index: int | None
    config: TrialConfig
    rows: np.ndarray
    shared: _Shared | None
    blocks: list
    block_args: list


def plan_trials(scene: Scene, grasps: GraspSet, gripper, config: TrialConfig | None = None, *,
                object_index: int | None = None, scales=None, record=None, blocks_at_least: int = 1) -> TrialPlan:
    """The host's part of :func:`run_trials` (arguments as there): the inputs checked, the trial
    model, the wrist targets (JAX), the schedule, and the trials split into blocks of about
    ``_BLOCK_TRIALS``, at least ``blocks_at_least`` (one per worker)."""
    config, scales = checked_inputs(scene, grasps, gripper, config, object_index, scales)
    one_model(config, "run_trials")
    recorded = check_record(record, grasps)
    rows = np.flatnonzero(grasps.valid)
    if not len(rows):
        return TrialPlan(scene, len(grasps), object_index, config, rows, None, [], [])
    model, names = prepared_model(scene, gripper, config)
    pos, quat = _trajectories(config, grasps.position[rows], grasps.rotation[rows])
    lift = lift_directions(config, grasps.rotation[rows])
    schedule = Schedule.of(config, len(scene.objects), object_index)
    shared = _Shared(model, names, schedule, gripper_rules(gripper), _rim_local(gripper))
    # blocks of about _BLOCK_TRIALS trials in lockstep, at least one per worker, taking every
    # n_blocks-th trial: neighbouring candidates tend to end alike (say, all in a collision at
    # the pre-grasp pose), and a block of trials that stop early leaves its worker idle
    n_blocks = max(1, min(int(blocks_at_least), len(rows)), int(np.ceil(len(rows) / _BLOCK_TRIALS)))
    blocks = [np.arange(j, len(rows), n_blocks) for j in range(n_blocks)]
    block_args = [(pos[b], quat[b], lift[b], scales[rows][b], np.isin(rows[b], recorded)) for b in blocks]
    return TrialPlan(scene, len(grasps), object_index, config, rows, shared, blocks, block_args)


def run_plan_block(shared: _Shared, args: tuple):
    """One block of a :class:`TrialPlan` (``shared``, one of its ``block_args``), in any process."""
    return _run_block(shared, *args)


def finish_trials(plan: TrialPlan, parts: list) -> Outcomes:
    """The :class:`~mjxgrasp.outcomes.Outcomes` of a plan from its blocks' results, in block order."""
    out = unsimulated(plan.scene, plan.n, plan.object_index)
    steps, gripper_body = {}, None
    if parts:
        rows, blocks = plan.rows, plan.blocks
        order = rows[np.concatenate(blocks)]
        for key in parts[0][0]:
            out[key][order] = np.concatenate([p[0][key] for p in parts])
        steps = {int(rows[b[j]]): s for (_, part), b in zip(parts, blocks) for j, s in part.items()}
        gripper_body = TrialLayout(plan.shared.model, plan.shared.names, len(plan.scene.objects)).gripper_body
    return with_traces(Outcomes(**out, engine="mujoco"), steps, plan.config, gripper_body)


def run_jaw_trials(scene: Scene, grasps: GraspSet, gripper: ParallelJaw, config: TrialConfig = DEFAULT_CONFIG, *,
                   object_index: int | None = None, workers: int | None = 1) -> Outcomes:
    """:func:`run_trials` for a :class:`mjxgrasp.ParallelJaw` (checked as such)."""
    if not isinstance(gripper, ParallelJaw):
        fail("gripper", "an mjxgrasp.ParallelJaw", type(gripper).__name__)
    return run_trials(scene, grasps, gripper, config, object_index=object_index, workers=workers)


def run_suction_trials(scene: Scene, grasps: GraspSet, cup: SuctionCup, config: TrialConfig = SUCTION_CONFIG, *,
                       object_index: int | None = None, workers: int | None = 1) -> Outcomes:
    """:func:`run_trials` for a :class:`mjxgrasp.SuctionCup` (checked as such); the default config
    presses the lip 2 mm onto the surface (``trials.protocol.SUCTION_CONFIG``), so that grasps placed
    exactly on the surface, as the candidate generators place them, touch and seal."""
    if not isinstance(cup, SuctionCup):
        fail("cup", "an mjxgrasp.SuctionCup", type(cup).__name__)
    return run_trials(scene, grasps, cup, config, object_index=object_index, workers=workers)
