"""The per-step rules of a grasp trial, written once for both engines.

A trial's bookkeeping (instability, peak force, which object is grasped, touch, the seal and
its leak window, the vacuum pull, the drop, the slip and the end-of-trial label inputs) is a
set of pure functions over a batch of B trials: a typed state (:class:`TrialState`), what the
engine observed after a step (:class:`Observation`) and the step index. They are written
against an array namespace ``xp``: the MJX engine calls them with ``jax.numpy`` inside its
``lax.scan``, the MuJoCo C engine with ``numpy`` on a block of trials stepped in lockstep.
Nothing here knows an engine; the engines only step, observe and write the controls back.

What is particular to a gripper lives in its rules class (:class:`JawRules`,
:class:`CupRules`, :func:`gripper_rules`): its contact pads, what it commands before a step,
how it grasps during the close phase and loses the object after it, and how its close can
fail. A new gripper is one new class with that interface.

Conventions (both engines): step ``k`` integrates from ``t_k = k * timestep`` and ends at
``step_end = k + 1``; after it the contacts and the kinematics (``xpos``, ``site_xpos``) belong
to the state the step started from, positions and velocities (``qpos``, ``qvel``) to the new
one. The close phase ends when ``step_end == end_close`` (the first step of the lift).

Labels (codes of :mod:`mjxgrasp.outcomes`), decided by the physics:

- ``invalid: collision at pre-grasp``: at t = 0 (wrist and target at the pre-grasp pose, jaws
  open, objects at the scene's settled poses) a gripper geom touches any other geom;
- ``invalid: unstable simulation``: non-finite positions or velocities, an object faster than
  :data:`MAX_OBJECT_SPEED` (or, on MuJoCo C, its bad-acceleration reset); the trial's
  bookkeeping stops at that step;
- ``invalid: still closing`` (jaw): at the end of the close phase the opening still shrinks
  faster than :data:`~mjxgrasp.outcomes.STILL_CLOSING_FRACTION` of the jaw's speed;
- ``invalid: no contact``: at the end of the close phase no pad (the cup: its lip, ever during
  the close) touches the object;
- ``invalid: unsealed`` (cup): the lip touched but the cup is not sealed when the lift starts;
- ``held``: at the end the gripper still holds the object (both pads touched it within
  ``TrialConfig.grip_window``; a cup is also still sealed) and it has risen by at least
  :data:`~mjxgrasp.outcomes.HELD_RISE_FRACTION` of the lift; ``dropped`` otherwise.

The object grasped is ``object_index`` if given, else for a jaw the one both pads touch at the
end of the close (else the one with most pad contacts, lowest index on ties), for a cup the one
its lip touches when it tries to seal.

The vacuum (:class:`CupRules`):

- **seal**: at every step of the close at which the cup is not sealed and its lip touches an
  object, the rim rays of :func:`mjxgrasp.trials.vacuum.rim_rays` are cast from the lip site's pose
  (the lip tilts on the bellows' hinges) against the true geometry; the cup seals on that
  object when every rim point finds it first and the ring passes
  :func:`mjxgrasp.trials.seal_model.ring_seals` (each rim point within the lip tolerance of
  the lip plane, no perimeter spring stretched past the cup's ``max_stretch``). The seal may
  form at any step of the press (a pressed bellows conforms: a lip meeting a tilted face
  first touches on one side and turns onto it, and the engines' contact routines may differ
  there by a step), and a seal that breaks during the press may form again: what counts is
  the seal the lift starts with;
- **pull**: while sealed and commanded closed, ``vacuum * area`` (times the trial's vacuum
  scale, rising linearly over the cup's ``evacuation_time`` from the latest seal) on the object
  at the lip centre towards the cup, with its moment about the object's centre of mass, and the
  opposite on the cup, from the previous step's kinematics;
- **break**: when some rim point has leaked (the object's surface under it more than
  ``lip_tolerance`` beyond the lip plane) for ``TrialConfig.leak_window`` without interruption;
  after the close that is the drop. ``time_held`` runs to the break.

Shear and moment are not separate thresholds: shear is carried by the lip contact's friction
(normal force = pull - load), moments by the contact patch and the pull's lever arm. Source: the
suction contact model of Mahler et al., "Dex-Net 3.0: Computing Robust Vacuum Suction Grasp
Targets in Point Clouds using a New Analytic Model and Deep Learning" (ICRA 2018): a seal forms
where the cup's ring can conform to the surface (here: every rim ray within ``lip_tolerance``),
and a sealed cup resists a wrench whose pull is bounded by the vacuum force, its shear by
friction and its moments by the ring of contact; the vacuum force is the theoretical holding
force of suction-cup sizing, pressure difference x cup area. Where that model bounds shear and
moments analytically, this one lets MuJoCo's lip contact carry them (the tests pin the pull
limit within 10% of dP A / (g + a), and a plate held on its side face, the load all shear, held
at 0.8 and dropped at 1.5 x mu dP A / (g + a)). The bellows' axial and tilt compliance are
joints of the cup (:class:`mjxgrasp.SuctionCup`); not modelled: pressure-dependent area,
leakage flow, the bellows' lateral (shear) compliance and its stiffening under vacuum.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from ..grippers import ParallelJaw, SuctionCup
from ..outcomes import (COLLISION, NO_CONTACT, NONE, STILL_CLOSING, UNSEALED, UNSTABLE, grip_at_end, held_time,
                       label_from_quantities, still_closing)
from .protocol import TrialConfig, gripper_command
from .model import PAD_LEFT, PAD_LIP, PAD_RIGHT
from .seal_model import ring_seals

__all__ = ["MAX_OBJECT_SPEED", "Controls", "CupRules", "JawRules", "Observation", "PullKinematics", "Schedule",
           "TrialState", "gripper_rules", "initial_state", "outcome_fields", "risen", "update"]

#: An object faster than this (m/s) marks the simulation as unstable.
MAX_OBJECT_SPEED = 20.0


@dataclass(frozen=True)
class Schedule:
    """The static numbers of a call's trials (the same for every trial of the call).

    Attributes:
      config: the trial (its gripper-dependent settings filled in).
      n_objects: the scene's objects.
      fixed_obj: the object to grasp (``object_index``), -1 for the engine's choice.
      command: (T,) float32 closure command of every step (:func:`mjxgrasp.trials.protocol.gripper_command`).

      n_steps: steps of a trial; end_close: ``step_end`` of the close phase's last step.
      release: free-floating trials: the first step at which the objects are free
      (:attr:`~mjxgrasp.trials.protocol.TrialConfig.release`); 0 on a support.
    """

    config: TrialConfig
    n_objects: int
    fixed_obj: int
    command: np.ndarray
    n_steps: int
    end_close: int
    release: int

    @classmethod
    def of(cls, config: TrialConfig, n_objects: int, object_index: int | None) -> "Schedule":
        import jax.numpy as jnp

        t = np.arange(config.n_steps) * config.timestep
        command = np.asarray(gripper_command(config, jnp.asarray(t, jnp.float32)))
        end_close = int(np.rint(config.boundaries()[3] / config.timestep))
        start_close = int(np.rint(config.boundaries()[2] / config.timestep))
        release = 0 if not config.free_floating else end_close if config.release == "closed" else start_close
        return cls(config, n_objects, -1 if object_index is None else int(object_index), command, config.n_steps,
                   end_close, release)


class TrialState(NamedTuple):
    """The bookkeeping of B trials (leading axis B everywhere; P pad codes, n objects)."""

    stopped: object        #: (B,) bool, the trial's result is decided (invalid); nothing changes after
    reason: object         #: (B,) int32 invalid reason code (0 none)
    obj: object            #: (B,) int32 the object the rules work with (``fixed_obj`` or 0 until picked)
    object: object         #: (B,) int32 the trial's object, -1 until one is picked
    peak: object           #: (B, n) largest summed gripper-object normal force per object, N
    touched: object        #: (B, P) int32 last ``step_end`` each pad touched ``obj``, -1 never
    drop_step: object      #: (B,) int32 step the object left the gripper after the close, -1 none
    rel_close: object      #: (B, 3) the object in the TCP frame at the end of the close, m
    rel_drop: object       #: (B, 3) ... at the drop
    rel_end: object        #: (B, 3) ... at the last step
    final: object          #: (B, 7) pose of ``obj`` when the trial was last live
    lip_touched: object    #: (B,) bool, a cup's lip touched an object during the close
    sealed: object         #: (B,) bool, a cup is sealed
    sealed_at: object      #: (B,) float, time the latest seal formed, s (-1 none)
    leak_since: object     #: (B,) int32 ``step_end`` at which the current leak began, -1 none
    seal_gap: object       #: (B,) float, a cup's largest rim gap |g| of this step's seal check, m (NaN unchecked)
    most_contacts: object  #: (B,) int32 most active contacts at one step


class PullKinematics(NamedTuple):
    """What a cup's pull is computed from before a step (B trials, n objects)."""

    lip_pos: object        #: (B, 3) the lip site, m
    lip_rot: object        #: (B, 3, 3) its rotation (z: the approach)
    pulled_xipos: object   #: (B, n + 1, 3) centres of mass of the objects and the cup, m


class Controls(NamedTuple):
    """What a gripper sets before a step (None: nothing of that kind)."""

    ctrl: object           #: (B,) a jaw's drive set-point (opening, m)
    xfrc: object           #: (B, n + 1, 6) a cup's applied forces and torques on the objects and the cup


class Observation(NamedTuple):
    """What an engine observed of B trials after a step (or before the first one)."""

    finite: object         #: (B,) bool, finite positions and velocities (and, on MuJoCo C, no bad-acceleration reset)
    object_speed: object   #: (B,) largest linear speed of an object, m/s
    object_pos: object     #: (B, n, 3) objects' body positions (kinematics), m
    object_pose: object    #: (B, n, 7) objects' positions and quaternions (a free one's joint, a fixed one's body)
    tcp_pos: object        #: (B, 3) the TCP site, m
    tcp_rot: object        #: (B, 3, 3) the TCP site's rotation
    opening_rate: object   #: (B,) a jaw's opening rate (the finger joints' velocities summed), m/s; 0 for a cup
    pad_counts: object     #: (B, P, n) int contacts between each pad code and each object
    force: object          #: (B, n) summed normal force of gripper-object contacts, N
    n_active: object       #: (B,) int contacts
    gripper_other: object  #: (B,) bool, a gripper geom touches a non-gripper geom


def _take(xp, values, index):
    """``values[b, index[b]]`` for (B, n, ...) values and (B,) indices."""
    return values[xp.arange(index.shape[0]), index]


def _in_tcp_frame(xp, obs: Observation, point):
    """(B, 3) ``point`` (B, 3) in the TCP frame."""
    return xp.einsum("bji,bj->bi", obs.tcp_rot, point - obs.tcp_pos)


class JawRules:
    """A parallel jaw: two pads; closes on the command and grasps what both pads touch."""

    def __init__(self, jaw: ParallelJaw):
        self.gripper = jaw
        self.pads = (PAD_LEFT, PAD_RIGHT)
        self.close_failure = STILL_CLOSING
        self.stroke = float(jaw.stroke)

    suction = False
    needs_kinematics = False

    def controls(self, xp, schedule: Schedule, state: TrialState, k, kin=None, max_pull=None) -> "Controls":
        """The drive's set-point before step ``k``: (B,) opening, the stroke until commanded closed, then 0."""
        closed = xp.asarray(schedule.command)[k] >= 0.5
        return Controls(ctrl=xp.where(closed, 0.0, self.stroke) + xp.zeros(state.stopped.shape), xfrc=None)

    def knows_object(self, state: TrialState, step_end, schedule: Schedule):
        """Whether the rules' ``obj`` is the trial's object before this step's update."""
        return step_end > schedule.end_close

    def grip(self, xp, schedule, state, obs, step_end, ok, closed, gaps):
        """The jaw's update: at the end of the close ``still closing``, else the object (both pads,
        else most pad contacts, lowest index on ties) or ``no contact``; after it, the drop."""
        at_close = ok & (step_end == schedule.end_close)
        after = ok & (step_end > schedule.end_close)
        failed = at_close & still_closing(obs.opening_rate, self.gripper.speed)
        pad_contacts = obs.pad_counts.sum(axis=1)                               # (B, n)
        both = xp.all(obs.pad_counts > 0, axis=1)
        chosen = xp.where(xp.any(both, axis=1), xp.argmax(both, axis=1), xp.argmax(pad_contacts, axis=1))
        settled = at_close & ~failed
        free = schedule.fixed_obj < 0
        obj = xp.where(settled & free, chosen, state.obj).astype(np.int32)
        picked = settled & free & xp.any(pad_contacts > 0, axis=1)
        touching = _take(xp, pad_contacts, obj) > 0
        no_contact = settled & ~touching
        new_drop = after & ~touching & (state.drop_step < 0)
        drop_step = xp.where(after & touching, -1, xp.where(new_drop, step_end, state.drop_step)).astype(np.int32)
        return state._replace(obj=obj, drop_step=drop_step), picked, failed, no_contact, new_drop

    def kept(self, sealed, grip):
        """Whether a trial with no drop still had the object at the end: a jaw always."""
        return np.ones_like(np.asarray(grip), bool)


class CupRules:
    """A suction cup: seals during the close where the lip touches and every rim point lies
    within tolerance, pulls while sealed, and drops when a leak outlasts the leak window."""

    def __init__(self, cup: SuctionCup):
        self.gripper = cup
        self.pads = (PAD_LIP,)
        self.close_failure = UNSEALED

    suction = True
    needs_kinematics = True

    def controls(self, xp, schedule: Schedule, state: TrialState, k, kin: "PullKinematics", max_pull) -> "Controls":
        """The vacuum's ``xfrc_applied`` rows (B, n + 1, 6) of the n objects and the cup before step
        ``k``: ``max_pull`` (B,) N (the trial's vacuum scale applied; ramped over the evacuation
        time from the latest seal) on the sealed object at the lip centre towards the cup, the
        opposite on the cup, each with its moment about the body's centre of mass; zero where not
        pulling. ``kin``: the lip site and the bodies' centres of mass now (the previous step's
        kinematics: one step of lag in the lever arm)."""
        lip_pos, lip_rot, pulled_xipos = kin
        dtype = lip_pos.dtype
        closed = xp.asarray(schedule.command)[k] >= 0.5
        pulling = state.sealed & closed
        t = xp.asarray(k, dtype) * xp.asarray(schedule.config.timestep, dtype)
        ramp = xp.minimum(1.0, (t - state.sealed_at) / self.gripper.evacuation_time)
        pull = xp.where(pulling, max_pull * ramp, 0.0)
        force = (-pull)[:, None] * lip_rot[:, :, 2]                              # along -approach
        n = schedule.n_objects
        rows = xp.arange(n + 1)[None, :]
        on_object = (rows == state.obj[:, None]) & (rows < n) & pulling[:, None]
        on_cup = (rows == n) & pulling[:, None]
        lin = xp.where(on_object[..., None], force[:, None, :], xp.where(on_cup[..., None], -force[:, None, :], 0.0))
        torque = xp.cross(lip_pos[:, None, :] - pulled_xipos, lin)
        torque = xp.where((on_object | on_cup)[..., None], torque, 0.0)
        return Controls(ctrl=None, xfrc=xp.concatenate([lin, torque], axis=-1))

    def knows_object(self, state: TrialState, step_end, schedule: Schedule):
        return state.lip_touched

    def grip(self, xp, schedule, state, obs, step_end, ok, closed, gaps):
        """The cup's update: a seal tried at every step of the close at which it is not sealed and
        the lip touches an object; while sealed, the leak window and the break."""
        c = schedule.config
        tol = self.gripper.lip_tolerance
        lip = obs.pad_counts[:, 0]                                               # (B, n)
        if schedule.fixed_obj >= 0:
            lip = xp.where(xp.arange(schedule.n_objects)[None, :] == schedule.fixed_obj, lip, 0)
        trying = ok & ~state.sealed & closed & (step_end <= schedule.end_close) & xp.any(lip > 0, axis=1)
        obj = xp.where(trying, xp.argmax(lip, axis=1), state.obj).astype(np.int32)
        g = gaps(obj, trying | (ok & state.sealed))
        seals = trying & ring_seals(g, self.gripper, xp)
        leaking = ok & state.sealed & xp.any(g > tol, axis=1)
        leak_since = xp.where(leaking, xp.where(state.leak_since < 0, step_end, state.leak_since), -1).astype(np.int32)
        broke = leaking & (step_end - leak_since + 1 >= c.leak_window_steps)
        lip_touched = state.lip_touched | trying
        sealed = seals | (state.sealed & ~broke)
        dtype = state.sealed_at.dtype
        sealed_at = xp.where(seals, xp.asarray(step_end, dtype) * xp.asarray(c.timestep, dtype), state.sealed_at)
        at_close = ok & (step_end == schedule.end_close)
        no_contact = at_close & ~lip_touched
        failed = at_close & lip_touched & ~sealed
        new_drop = broke & (step_end > schedule.end_close)
        drop_step = xp.where(new_drop, step_end, state.drop_step).astype(np.int32)
        checked = trying | (ok & state.sealed)
        seal_gap = xp.where(checked, xp.max(xp.abs(xp.where(checked[:, None], g, 0.0)), axis=1), xp.nan)
        new = state._replace(obj=obj, drop_step=drop_step, lip_touched=lip_touched, sealed=sealed,
                             sealed_at=sealed_at, leak_since=leak_since, seal_gap=seal_gap.astype(dtype))
        return new, trying, failed, no_contact, new_drop

    def kept(self, sealed, grip):
        """Whether a trial with no drop still had the object at the end: a cup while sealed or touching."""
        return np.asarray(grip) | np.asarray(sealed)


def gripper_rules(gripper):
    """The rules of ``gripper``: :class:`JawRules` or :class:`CupRules`."""
    return CupRules(gripper) if isinstance(gripper, SuctionCup) else JawRules(gripper)


def initial_state(xp, schedule: Schedule, rules, obs: Observation) -> TrialState:
    """The state of B trials at t = 0 from the observation after the initial forward pass: a
    gripper touching anything there is ``collision at pre-grasp`` (stopped, no object)."""
    collision = obs.gripper_other
    b = collision.shape[0]
    fixed = schedule.fixed_obj
    dtype = obs.object_pos.dtype
    obj = xp.full(b, max(fixed, 0), np.int32)
    zero3 = xp.zeros((b, 3), dtype)
    return TrialState(
        stopped=collision, reason=xp.where(collision, COLLISION, NONE).astype(np.int32), obj=obj,
        object=xp.where(collision, -1, fixed).astype(np.int32), peak=xp.zeros((b, schedule.n_objects), dtype),
        touched=xp.full((b, len(rules.pads)), -1, np.int32), drop_step=xp.full(b, -1, np.int32),
        rel_close=zero3, rel_drop=zero3, rel_end=zero3, final=_take(xp, obs.object_pose, obj),
        lip_touched=xp.zeros(b, bool), sealed=xp.zeros(b, bool), sealed_at=xp.full(b, -1.0, dtype),
        leak_since=xp.full(b, -1, np.int32), seal_gap=xp.full(b, np.nan, dtype), most_contacts=xp.zeros(b, np.int32))


def update(xp, schedule: Schedule, rules, state: TrialState, obs: Observation, k,
           gaps: Callable) -> TrialState:
    """The state of B trials after step ``k``.

    Args:
      xp: ``numpy`` or ``jax.numpy``.
      schedule, rules: the call's :class:`Schedule` and :func:`gripper_rules`.
      state: before the step; obs: observed after it.
      k: the step (an int, or a traced int32 scalar).
      gaps: ``gaps(obj, need)`` -> (B, n_rim) the cup's rim gaps under each rim point against
        object ``obj`` (B,) now, where ``need`` (B,) (anything, say inf, elsewhere); a jaw
        never calls it.
    """
    live = ~state.stopped
    bad = ~obs.finite | (obs.object_speed > MAX_OBJECT_SPEED)
    unstable = live & bad
    ok = live & ~bad
    step_end = k + 1
    closed = xp.asarray(schedule.command)[k] >= 0.5
    peak = xp.where(ok[:, None], xp.maximum(state.peak, obs.force), state.peak)
    known = (schedule.fixed_obj >= 0) | rules.knows_object(state, step_end, schedule)
    touch_now = _take(xp, xp.moveaxis(obs.pad_counts, 2, 1), state.obj) > 0      # (B, P)
    touched = xp.where((ok & known)[:, None] & touch_now, step_end, state.touched).astype(np.int32)
    new, picked, failed, no_contact, new_drop = rules.grip(xp, schedule, state._replace(touched=touched), obs,
                                                           step_end, ok, closed, gaps)
    obj = new.obj
    rel = _in_tcp_frame(xp, obs, _take(xp, obs.object_pos, obj))
    at_close = ok & (step_end == schedule.end_close)
    last = ok & (step_end == schedule.n_steps)
    reason = xp.where(unstable, UNSTABLE, xp.where(failed, rules.close_failure,
                                                   xp.where(no_contact, NO_CONTACT, state.reason)))
    return new._replace(
        stopped=state.stopped | unstable | failed | no_contact, reason=reason.astype(np.int32), peak=peak,
        object=xp.where(picked, obj, state.object).astype(np.int32),
        rel_close=xp.where(at_close[:, None], rel, state.rel_close),
        rel_drop=xp.where(new_drop[:, None], rel, state.rel_drop),
        rel_end=xp.where(last[:, None], rel, state.rel_end),
        final=xp.where(live[:, None], _take(xp, obs.object_pose, obj), state.final),
        most_contacts=xp.maximum(state.most_contacts, obs.n_active).astype(np.int32))


def risen(xp, state: TrialState, start, object_pose, lift_dir):
    """(B,) how far each trial's object (``state.obj``) rose along its lift direction ``lift_dir``
    (B, 3) from its ``start`` position (B, n, 3) to ``object_pose`` (B, n, 7), m."""
    return xp.einsum("bi,bi->b", _take(xp, object_pose[:, :, :3] - start, state.obj), lift_dir)


def outcome_fields(schedule: Schedule, rules, state: TrialState, risen) -> dict:
    """The :class:`~mjxgrasp.outcomes.Outcomes` fields of B finished trials (NumPy): label, reason,
    time held, slip, peak force of the trial's object, final pose (NaN where not finite) and object.

    ``risen`` (B,): how far the rules' object rose along the lift direction, m."""
    s = {name: np.asarray(v) for name, v in state._asdict().items()}
    reason = s["reason"].astype(np.int8)
    config = schedule.config
    grip, drop_step = grip_at_end(s["touched"], s["sealed"], rules.suction, s["drop_step"], config)
    label = label_from_quantities(reason, grip, np.asarray(risen), config.lift_height)
    valid = reason == NONE
    time_held = held_time(drop_step, rules.kept(s["sealed"], grip), config)
    rel_end = np.where((drop_step < 0)[:, None], s["rel_end"], s["rel_drop"])
    final = s["final"].astype(np.float64)
    final = np.where(np.all(np.isfinite(final), axis=1, keepdims=True), final, np.nan)
    peak = np.take_along_axis(s["peak"], s["obj"][:, None].astype(np.int64), axis=1)[:, 0]
    return dict(label=label, reason=reason, time_held=np.where(valid, time_held, 0.0),
                slip=np.where(valid, np.linalg.norm(rel_end - s["rel_close"], axis=1), 0.0),
                peak_force=np.where(valid, peak, 0.0), final_pose=final, object=s["object"].astype(np.int16))
