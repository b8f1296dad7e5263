"""MuJoCo C engine for grasp trials, jaw and suction (the reference the MJX engine is checked against).

The trial itself (phases, wrist trajectory, closure command) is :mod:`mjxgrasp.trial`; this
module only *runs* it: the wrist trajectory of every trial is precomputed once with
:func:`mjxgrasp.trial.wrist_target` (vectorised over steps and trials) and written into
``data.mocap_pos`` / ``data.mocap_quat`` step by step, the jaw's control follows
:func:`mjxgrasp.trial.gripper_command` (0 -> open, ``ctrl = stroke``; 1 -> closed,
``ctrl = 0``: the pads squeeze with the actuator's force limit).

Labels (codes of :mod:`mjxgrasp.outcomes`), decided by the physics:

- ``invalid: collision at pre-grasp``: at t = 0 (wrist and target at the pre-grasp pose,
  jaws open, objects at the scene's settled poses) a gripper geom touches or penetrates
  any other geom;
- ``invalid: still closing`` (jaw): at the end of the close phase the opening still shrinks
  faster than :data:`~mjxgrasp.outcomes.STILL_CLOSING_FRACTION` of the jaw's speed (a close
  phase set too short for the pads to reach the object from the full opening);
- ``invalid: no contact``: at the end of the close phase no pad touches the object;
- ``invalid: unstable simulation``: NaN / inf in ``qpos`` / ``qvel``, an object faster than
  :data:`MAX_OBJECT_SPEED`, or MuJoCo's bad-acceleration reset (``mjWARN_BADQACC``, which
  would otherwise silently reset the state);
- ``held``: at the end both pads touch the object (each at some step of the last
  ``TrialConfig.grip_window``) and it has risen by at least half the lift height;
  ``dropped`` otherwise.

The object grasped is ``object_index`` if given, else the object the pads touch at the end
of the close phase (the one touched by both pads, else by more pad contacts, else the
lowest index).

Why a plain loop and not ``mujoco.rollout``: ``mujoco.rollout`` steps open-loop control and
mocap sequences fast, but it cannot run per-step logic (contact bookkeeping for the drop
time, the slip and the peak force, the NaN / explosion check that must stop a trial, the
vacuum's pull and seal) and does not return contacts. Each trial therefore gets its own
``MjData`` and a Python loop over ``mj_step``. Cores are used by a process pool
(``workers``; threads do not help: the per-step Python bookkeeping holds the GIL, and two
threads measured ~2.8x slower than one). Each worker process gets a contiguous block of
trials and its own copy of the model. No randomness anywhere: the same inputs give bitwise
identical :class:`Outcomes`, whatever the number of workers.

Per-trial physics (the robustness perturbations of :func:`mjxgrasp.evaluate`): ``scales``
(N, 3) multiplies, for one trial, the sliding friction of every geom (so every contact's
friction, the gripper's at the pads and the lip, the larger of the two geoms' elsewhere,
scales by the same factor), the mass and inertia of
every object, and the cup's vacuum pull. The derived constants of the model (``mj_setConst``)
are not recomputed, exactly as in the MJX engine.

Free-floating trials (``TrialConfig.free_floating``): the support's geoms do not collide,
every object is held at its initial pose (``qpos`` reset, ``qvel`` zeroed before each step)
until the end of the close phase, then released; the lift goes along -approach and "risen"
is measured along it.

The model (:func:`mjxgrasp.trial_model.prepared_model`) is the one the MJX engine runs too:
cylinders collide as prism hulls there (:mod:`mjxgrasp.collision`).

Suction (:func:`run_suction_trials`; the same vacuum model is meant for the MJX engine):

- **seal**: at every step of the close phase at which the cup is not sealed, if its lip geom
  touches an object (a MuJoCo contact: the TCP must reach the surface;
  ``trial.SUCTION_CONFIG`` presses 2 mm), the rim rays of :func:`mjxgrasp.vacuum.rim_rays`
  are cast from the lip site's pose now with ``mj_ray`` against the render geoms
  (primitives, visual meshes; past the cup's own body); the cup seals on *that* object at the
  first such step at which every rim point finds it first, within the lip tolerance of the
  lip plane (the MJX engine casts the same rays with :func:`mjxgrasp.vacuum.scene_seal_gaps`).
  A cup whose lip touched but is not sealed at the end of the close phase (never sealed, or
  its seal broke and did not form again) is ``invalid: unsealed``; no lip contact by then ->
  ``invalid: no contact``. The seal forms at any step of the press, not only at the first
  touch, as a pressed bellows conforms: a lip that meets a flat face a little tilted first
  touches on one side, and the label must not hang on which step that was (the engines'
  contact routines differ there by a step); for the same reason a seal that breaks during
  the press may form again, and what counts is the seal the lift starts with (of the 15 of
  the 512 standard trials on which the engines disagreed on a GPU, 4 rerun on a CPU had MJX's
  seal form and break within the press);
- **pull**: while sealed and ``gripper_command == 1``, ``data.xfrc_applied`` puts
  ``vacuum * area`` N (times the trial's vacuum scale; rising linearly over the cup's
  ``evacuation_time`` from the latest seal on, as the ejector evacuates the cup) on the
  object at the lip centre along -approach (towards the cup), with its moment about the
  object's COM, and the opposite on the cup body. Set before each
  ``mj_step`` from the kinematics of the previous step (one step of lag in the lever arm);
- **break** (for good once the lift has begun): when some rim point has leaked for
  ``TrialConfig.leak_window`` (20 ms) without interruption, a leak being the object's
  surface under a rim point more than ``lip_tolerance`` beyond the lip plane (the seal
  check's criterion, applied every step with ``mj_ray`` from the rim points along the
  approach: :func:`_rim_gaps`) — which is what happens when the load exceeds the pull and
  the object separates, or when the object rocks or slides until the lip no longer covers a
  surface;
- **held**: still sealed at the end, the lip touching the object (within the grip window),
  risen by at least half the lift height; ``dropped`` otherwise. ``time_held`` runs to the
  break.

Shear and moment limits are not separate thresholds: shear is carried by the lip contact's
friction (normal force = pull - load), moments by the contact patch and the pull's lever arm.

Source: the suction contact model of Mahler et al., "Dex-Net 3.0: Computing Robust Vacuum
Suction Grasp Targets in Point Clouds using a New Analytic Model and Deep Learning" (ICRA
2018): a seal forms where the cup's ring can conform to the surface (here: every rim ray within
``lip_tolerance``), and a sealed cup resists a wrench whose pull is bounded by the vacuum force,
its shear by friction and its moments by the ring of contact; the vacuum force is the
theoretical holding force of suction-cup sizing, pressure difference x cup area. Where that
model bounds shear and moments analytically, this one lets MuJoCo's lip contact carry them
(tested: the pull limit within 10% of dP A / (g + a); a plate held on its side face, the load
all shear, held at 0.8 and dropped at 1.5 x mu dP A / (g + a) with the lip's mu = 1; measured,
the drop comes between 1.1 and 1.25 x, the bellows' push adding to the pull's normal force).
Not modelled: pressure-dependent area, leakage flow, the
bellows' tilt and lateral compliance (the lip is a rigid 16-gon on an axial spring, so on
curved surfaces it rocks where a real bellows would conform, and shake twists can open a rim
gap). The vacuum-limit transition measures within 10% of dP A / (g + a)
(``tests/test_rollout_suction.py``).
"""

from __future__ import annotations

import multiprocessing
import os
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from functools import lru_cache
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._checks import fail
from .grasps import GraspSet
from . import vacuum
from .grippers import ParallelJaw, SuctionCup
from .kernels import raycast as kr
from .kernels.precision import full_precision
from .outcomes import (
    COLLISION,
    INVALID,
    NO_CONTACT,
    NONE,
    STILL_CLOSING,
    UNSEALED,
    UNSTABLE,
    Outcomes,
    grip_at_end,
    held_time,
    label_from_quantities,
    still_closing,
)
from .progress import progress
from .scene import RENDER_GROUPS, Scene
from .trial import DEFAULT_CONFIG, SUCTION_CONFIG, TrialConfig, gripper_command, wrist_target
from .trial_inputs import checked_inputs, unsimulated
from .trial_model import (PAD_LEFT, PAD_LIP, PAD_RIGHT, TrialLayout, gripper_object_contacts, lift_directions,
                          pad_codes, prepared_model)

__all__ = ["MAX_OBJECT_SPEED", "run_jaw_trials", "run_suction_trials", "run_trials"]

#: An object faster than this (m/s) marks the simulation as unstable.
MAX_OBJECT_SPEED = 20.0
# Trajectories are computed for this many trials at a time (bounds memory: T x 12 floats each).
_CHUNK = 256
# Blocks of trials per worker process in one call (progress and load balance).
_BLOCKS_PER_WORKER = 8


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


def _object_in_tcp(layout: TrialLayout, data, obj: int) -> np.ndarray:
    """The object's position in the TCP frame.

    Both from the kinematics of ``data`` (which, after ``mj_step``, belong to the state the
    step started from, like the contacts), not ``qpos``: mixing the two would be one step apart.
    """
    return data.site_xmat[layout.tcp].reshape(3, 3).T @ (data.xpos[layout.object_body[obj]] - data.site_xpos[layout.tcp])


def _rim_gaps(model, data, layout: TrialLayout, obj: int, cup: SuctionCup, rim_local: np.ndarray) -> np.ndarray:
    """Gaps (n_rim,) between the lip plane and object ``obj`` under each rim point, now (MuJoCo rays).

    The rays of :func:`mjxgrasp.vacuum.rim_rays` (``rim_local``: their origins in the lip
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


def _apply_pull(layout: TrialLayout, data, obj: int | None, pull: float) -> None:
    """The vacuum's ``xfrc_applied``: ``pull`` N on object ``obj`` at the lip centre towards the cup,
    the opposite on the cup (each with its moment about the body's COM); none for ``obj=None``."""
    bodies = np.append(layout.object_body, layout.cup_body)
    data.xfrc_applied[bodies] = 0.0
    if obj is None:
        return
    point = data.site_xpos[layout.lip_site]
    force = -pull * data.site_xmat[layout.lip_site].reshape(3, 3)[:, 2]      # along -approach
    for body, f in ((layout.object_body[obj], force), (layout.cup_body, -force)):
        data.xfrc_applied[body, :3] = f
        data.xfrc_applied[body, 3:] = np.cross(point - data.xipos[body], f)


def _pick(cobj: np.ndarray, n_objects: int) -> int:
    """The object with the most of the given contacts (lowest index on ties)."""
    return int(np.argmax(np.bincount(cobj, minlength=n_objects)))


class _Trial(NamedTuple):
    """What one trial needs besides the model: wrist targets (T, 3) / (T, 4), command (T,),
    lift direction (3,) and vacuum pull (N)."""

    pos: np.ndarray
    quat: np.ndarray
    command: np.ndarray
    lift_dir: np.ndarray
    pull: float


def _run_one(model, layout: TrialLayout, config: TrialConfig, gripper, trial: _Trial, object_index: int | None,
             rim_local: np.ndarray | None, recorder=None):
    """One trial (jaw or cup); returns (label, reason, time_held, slip, peak_force, final_pose (7,),
    object index or -1).

    ``rim_local``: the cup's rim-ray origins in the lip frame (:func:`_rim_local`), None for a jaw.

    ``recorder(data, obj)``, if given, is called after every step with the grasped object's
    index (None before it is known).
    """
    import mujoco

    data = mujoco.MjData(model)
    n_objects = len(layout.object_qadr)
    suction = layout.suction
    pos, quat, command = trial.pos, trial.quat, trial.command
    dt = config.timestep
    end_close = int(np.rint(config.boundaries()[3] / dt))        # first step of the lift
    qa = layout.wrist_qadr
    data.qpos[qa:qa + 3], data.qpos[qa + 3:qa + 7] = pos[0], quat[0]
    data.mocap_pos[layout.mocap], data.mocap_quat[layout.mocap] = pos[0], quat[0]
    if not suction:
        data.ctrl[layout.actuator] = gripper.stroke
    mujoco.mj_forward(model, data)

    def pose(i):
        a = layout.object_qadr[i]
        return data.qpos[a:a + 7].copy()

    def result(label, reason, time_held=0.0, slip=0.0, peak=0.0, obj=None):
        final = pose(obj if obj is not None else (object_index if object_index is not None else 0))
        if not np.all(np.isfinite(final)):
            final = np.full(7, np.nan)
        return label, reason, float(time_held), float(slip), float(peak), final, -1 if obj is None else int(obj)

    geom = data.contact.geom
    if len(geom) and np.any(layout.geom_gripper[geom[:, 0]] != layout.geom_gripper[geom[:, 1]]):
        return result(INVALID, COLLISION)

    start = np.array([data.qpos[a:a + 3] for a in layout.object_qadr])
    held_q = data.qpos[layout.object_q].copy()
    peak = np.zeros(n_objects)
    force = np.zeros(6)
    obj = object_index
    rel_close = rel_drop = None
    drop_step = None
    # vacuum state: lip_touched (in the close phase), sealed (pull on)
    lip_touched = sealed = False
    sealed_at = None                              # time the latest seal formed (the pull ramps up from it)
    leak_since = None                             # step_end at which the current leak began
    touched = np.full(PAD_LIP + 1, -1)            # per pad code: last step_end it touched the object
    warnings0 = data.warning[layout.badqacc].number
    open_ctrl = 0.0 if suction else gripper.stroke
    for k in range(config.n_steps):
        data.mocap_pos[layout.mocap] = pos[k]
        data.mocap_quat[layout.mocap] = quat[k]
        if config.free_floating and k < end_close:          # objects held in place until closed
            data.qpos[layout.object_q] = held_q
            data.qvel[layout.object_v] = 0.0
        if suction:
            pulling = sealed and command[k] >= 0.5
            ramp = min(1.0, (k * dt - sealed_at) / gripper.evacuation_time) if pulling else 0.0
            _apply_pull(layout, data, obj if pulling else None, trial.pull * ramp)
        else:
            data.ctrl[layout.actuator] = 0.0 if command[k] >= 0.5 else open_ctrl
        mujoco.mj_step(model, data)
        if recorder is not None:
            recorder(data, obj)
        if (not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
                or data.warning[layout.badqacc].number != warnings0
                or np.max(np.linalg.norm(data.qvel[layout.object_lin].reshape(-1, 3), axis=1)) > MAX_OBJECT_SPEED):
            return result(INVALID, UNSTABLE, obj=obj)
        idx, cobj, cpad = gripper_object_contacts(layout, data)
        if len(idx):
            total = np.zeros(n_objects)
            for i, o in zip(idx.tolist(), cobj.tolist()):
                mujoco.mj_contactForce(model, data, i, force)
                total[o] += force[0]
            np.maximum(peak, total, out=peak)
        step_end = k + 1                          # data.time == step_end * dt
        if obj is not None:
            touched[cpad[(cobj == obj) & (cpad > 0)]] = step_end
        if suction:
            on_lip = cobj[cpad == PAD_LIP]
            if not sealed and command[k] >= 0.5 and step_end <= end_close:
                if object_index is not None:
                    on_lip = on_lip[on_lip == object_index]
                if len(on_lip):                   # a touch before the seal: try to seal
                    obj = _pick(on_lip, n_objects)
                    lip_touched = True
                    gaps = _rim_gaps(model, data, layout, obj, gripper, rim_local)
                    if np.all(np.abs(gaps) <= gripper.lip_tolerance):
                        sealed, sealed_at, leak_since = True, step_end * dt, None
            elif sealed:                          # the seal breaks when a leak lasts (for good after the close phase)
                if np.any(_rim_gaps(model, data, layout, obj, gripper, rim_local) > gripper.lip_tolerance):
                    leak_since = step_end if leak_since is None else leak_since
                    if step_end - leak_since + 1 >= config.leak_window_steps:
                        sealed = False
                        if step_end > end_close:
                            drop_step = step_end
                            rel_drop = _object_in_tcp(layout, data, obj)
                else:
                    leak_since = None
            if step_end == end_close:
                if not lip_touched:
                    return result(INVALID, NO_CONTACT, obj=obj)
                if not sealed:
                    return result(INVALID, UNSEALED, obj=obj)
                rel_close = _object_in_tcp(layout, data, obj)
            continue
        if step_end == end_close:
            if still_closing(float(np.sum(data.qvel[layout.finger_dofs])), gripper.speed):
                return result(INVALID, STILL_CLOSING, obj=object_index)
            if obj is None:
                on_pad = cobj[cpad > 0]
                if len(on_pad) == 0:
                    return result(INVALID, NO_CONTACT)
                both = [o for o in np.unique(on_pad)
                        if {PAD_LEFT, PAD_RIGHT} <= set(cpad[(cobj == o) & (cpad > 0)].tolist())]
                obj = int(both[0]) if both else _pick(on_pad, n_objects)
            elif not np.any((cobj == obj) & (cpad > 0)):
                return result(INVALID, NO_CONTACT, obj=obj)
            rel_close = _object_in_tcp(layout, data, obj)
        elif step_end > end_close:
            if touched[PAD_LEFT] == step_end or touched[PAD_RIGHT] == step_end:
                drop_step = None
            elif drop_step is None:               # lost the pads: a drop unless they touch again
                drop_step = step_end
                rel_drop = _object_in_tcp(layout, data, obj)
    if rel_close is None:                          # trial shorter than the close phase
        return result(INVALID, NO_CONTACT, obj=obj)
    a = layout.object_qadr[obj]
    risen = float((data.qpos[a:a + 3] - start[obj]) @ trial.lift_dir)
    grip, drop = grip_at_end(touched[list(pad_codes(suction))], sealed, suction,
                             -1 if drop_step is None else drop_step, config)
    grip, drop_step = bool(grip), (None if drop < 0 else int(drop))
    label = int(label_from_quantities(NONE, grip, risen, config.lift_height))
    time_held = float(held_time(-1 if drop_step is None else drop_step, grip or sealed or not suction, config))
    rel_end = _object_in_tcp(layout, data, obj) if drop_step is None else rel_drop
    return result(label, NONE, time_held, np.linalg.norm(rel_end - rel_close), peak[obj], obj=obj)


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
    """What every block of a call shares: the trial model and its names, the number of objects, the
    trial, the gripper, the object choice, the cup's rim-ray origins and the closure command (T,)."""

    model: object
    names: dict
    n_objects: int
    config: TrialConfig
    gripper: object
    object_index: int | None
    rim_local: np.ndarray | None
    command: np.ndarray


_WORKER_SHARED: list = []          # a worker process's _Shared, set once by its pool initializer


def _set_worker_shared(shared: _Shared) -> None:
    _WORKER_SHARED[:] = [shared]


def _run_worker_block(pos, quat, lift_dirs, scales):
    """:func:`_run_block` in a worker process, on the call's :class:`_Shared` given at its start."""
    return _run_block(_WORKER_SHARED[0], pos, quat, lift_dirs, scales)


def _run_block(shared: _Shared, pos, quat, lift_dirs, scales, recorder_factory=None, first: int = 0):
    """Trials of one block on one model; returns their result tuples. ``first``: the index among
    the call's valid trials of the block's first trial (what ``recorder_factory`` is given)."""
    model, names, n_objects, config, gripper, object_index, rim_local, command = shared
    layout = TrialLayout(model, names, n_objects)
    base = {"friction": model.geom_friction[:, 0].copy(), "mass": model.body_mass[layout.object_body].copy(),
            "inertia": model.body_inertia[layout.object_body].copy()}
    max_pull = gripper.max_pull if layout.suction else 0.0
    results = []
    try:
        for j in range(len(pos)):
            _scale_model(model, base, layout, scales[j])
            recorder = recorder_factory(first + j, model, layout) if recorder_factory is not None else None
            trial = _Trial(pos[j], quat[j], command, lift_dirs[j], max_pull * scales[j, 2])
            results.append(_run_one(model, layout, config, gripper, trial, object_index, rim_local, recorder))
    finally:
        _scale_model(model, base, layout, np.ones(3))         # the next block starts from the unscaled model
    return results


def _pool(workers: int, shared: _Shared) -> ProcessPoolExecutor:
    """A process pool of ``workers`` holding ``shared`` (sent once per worker), forked where the
    platform can (workers then need no ``__main__`` guard in the caller's script); workers run only
    MuJoCo C, never JAX, so JAX's warning about forking a multithreaded process does not apply and
    is silenced."""
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_set_worker_shared, initargs=(shared,))
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*fork.*", category=RuntimeWarning)
        for _ in range(workers):                   # start the workers now, inside the filter
            pool.submit(int)
    return pool


def _default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def run_trials(scene: Scene, grasps: GraspSet, gripper, config: TrialConfig | None = None, *,
               object_index: int | None = None, scales=None, workers: int | None = 1,
               recorder_factory=None) -> Outcomes:
    """Run one trial per valid grasp on MuJoCo C and label it (jaw or cup: module docstring).

    Each trial starts from the scene's settled state with the wrist (free joint) and its
    mocap target at the pre-grasp pose (:func:`~mjxgrasp.trial.wrist_target` at t = 0),
    gripper open, then follows the trial of ``config``.

    Args:
      scene: the objects and their support.
      grasps: N grasps in the world frame (TCP position (N, 3) m, rotation (N, 3, 3) with x
        closing and z approach); invalid (padding) rows get ``invalid: no contact`` without
        simulation.
      gripper: a :class:`mjxgrasp.ParallelJaw` or :class:`mjxgrasp.SuctionCup`.
      config: the trial; default ``trial.DEFAULT_CONFIG`` for a jaw, ``trial.SUCTION_CONFIG``
        (2 mm press) for a cup.
      object_index: the object to grasp; default: the one the pads touch at the end of the
        close phase (the cup: the one it seals on, else the one its lip last touched).
      scales: optional (N, 3) per-trial factors on friction, object mass and vacuum (module
        docstring); default all 1.
      workers: processes (None: every core this process may use); the results do not depend on it.
      recorder_factory: for logging: ``recorder_factory(j, model, layout)`` gives the recorder
        of the j-th valid trial, given the trial model and its
        :class:`~mjxgrasp.trial_model.TrialLayout` (``recorder(data, obj)`` after every step);
        only with ``workers=1``.

    Returns:
      :class:`~mjxgrasp.outcomes.Outcomes` of N trials: ``time_held`` (s from the lift's
      start until no pad touches the object any more, or the seal broke: a jaw contact lost
      for a few steps and regained, as at the lift's abrupt stop, is not a drop), ``slip``
      (m, the object's displacement in the TCP frame from the end of the close phase to the
      end or the drop), ``peak_force`` (N, largest sum of normal forces between gripper and
      object, ``mj_contactForce``), ``final_pose`` (object position and quaternion at the end).
    """
    config, scales = checked_inputs(scene, grasps, gripper, config, object_index, scales)
    n = len(grasps)
    if workers is None:
        workers = _default_workers()
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        fail("workers", "None or an integer >= 1", repr(workers))
    if recorder_factory is not None and workers != 1:
        fail("workers", "1 when recording trials", repr(workers))
    out = unsimulated(scene, n, object_index)
    rows = np.flatnonzero(grasps.valid)
    if len(rows):
        model, names = prepared_model(scene, gripper, config)
        pos, quat = _trajectories(config, grasps.position[rows], grasps.rotation[rows])
        t = np.arange(config.n_steps) * config.timestep
        command = np.asarray(gripper_command(config, jnp.asarray(t, jnp.float32)))
        lift = lift_directions(config, grasps.rotation[rows])
        oi = None if object_index is None else int(object_index)
        shared = _Shared(model, names, len(scene.objects), config, gripper, oi, _rim_local(gripper), command)
        workers = max(1, min(int(workers), len(rows)))
        # blocks of a few trials each, so that the progress bar moves and the workers stay busy
        blocks = np.array_split(np.arange(len(rows)), min(len(rows), workers * _BLOCKS_PER_WORKER))
        block_args = [(pos[b], quat[b], lift[b], scales[rows][b]) for b in blocks]
        if workers == 1:
            results = []
            with progress(len(rows), "trials") as bar:
                for args in block_args:
                    results += _run_block(shared, *args, recorder_factory=recorder_factory, first=len(results))
                    bar.update(len(args[0]))
        else:
            with _pool(workers, shared) as pool, progress(len(rows), "trials") as bar:   # forked before the bar's thread
                futures = [pool.submit(_run_worker_block, *args) for args in block_args]
                for future in as_completed(futures):
                    bar.update(len(future.result()))
                results = [r for f in futures for r in f.result()]
        for row, result in zip(rows, results):
            for field, value in zip(("label", "reason", "time_held", "slip", "peak_force", "final_pose", "object"),
                                    result):
                out[field][row] = value
    return Outcomes(**out, engine="mujoco")


def run_jaw_trials(scene: Scene, grasps: GraspSet, gripper: ParallelJaw, config: TrialConfig = DEFAULT_CONFIG, *,
                   object_index: int | None = None, workers: int | None = 1) -> Outcomes:
    """:func:`run_trials` for a :class:`mjxgrasp.ParallelJaw` (checked as such)."""
    if not isinstance(gripper, ParallelJaw):
        fail("gripper", "an mjxgrasp.ParallelJaw", type(gripper).__name__)
    return run_trials(scene, grasps, gripper, config, object_index=object_index, workers=workers)


def run_suction_trials(scene: Scene, grasps: GraspSet, cup: SuctionCup, config: TrialConfig = SUCTION_CONFIG, *,
                       object_index: int | None = None, workers: int | None = 1) -> Outcomes:
    """:func:`run_trials` for a :class:`mjxgrasp.SuctionCup` (checked as such); the default config
    presses the lip 2 mm onto the surface (``trial.SUCTION_CONFIG``), so that grasps placed
    exactly on the surface, as the candidate generators place them, touch and seal."""
    if not isinstance(cup, SuctionCup):
        fail("cup", "an mjxgrasp.SuctionCup", type(cup).__name__)
    return run_trials(scene, grasps, cup, config, object_index=object_index, workers=workers)
