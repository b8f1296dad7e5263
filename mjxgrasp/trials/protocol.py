"""One definition of a grasp trial: phases, set-points and the wrist trajectory.

A trial moves the gripper's wrist target (the mocap body of :mod:`mjxgrasp.grippers`)
through fixed phases, identical for every engine:

1. **pre-grasp** (``settle_time``): the wrist waits ``clearance`` metres back along the
   approach direction, gripper open;
2. **approach** at ``approach_speed`` to the grasp pose;
3. **close** (``close_time``): jaws close (or the cup seals) with the wrist still;
4. **lift** by ``lift_height`` straight up (world +z; in free-floating mode against the
   approach direction), with a constant-acceleration start (``lift_acceleration``) up to
   ``lift_speed``;
5. **shake**: the :data:`DEFAULT_SHAKE` sequence of sinusoidal translations and rotations
   of the wrist about the lifted pose, in the spirit of the shake test of large simulated
   grasp datasets (a grasp that only holds while nothing moves is not a grasp);
6. **hold** (``hold_time``) still, after which the label is read.

Everything is a pure function of time (``jax.numpy``, vectorisable with ``jax.vmap`` and
usable inside ``jax.lax.scan``), so MJX evaluates it inside its rollout and MuJoCo C gets
the same arrays precomputed.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import fail, flag, int_at_least, positive_number
from ..grippers import ParallelJaw, SuctionCup

__all__ = ["ShakeStep", "DEFAULT_SHAKE", "TrialConfig", "DEFAULT_CONFIG", "SUCTION_CONFIG", "SUCTION_PRESS",
           "SUCTION_CLOSE_TIME", "GRIP_SETTLE_TIME", "FLEX_LIKE_CONFIG", "RELEASES", "Phase", "gripper_close_time", "wrist_target", "gripper_command",
           "phase_at"]


#: When a free-floating trial lets its objects go (:attr:`TrialConfig.release`).
RELEASES = ("closed", "close_start")


class ShakeStep(NamedTuple):
    """One sinusoid of the shake phase, in the gripper (TCP) frame at the lifted pose.

    Attributes:
      axis: "x", "y" or "z" (gripper axes: x closing, z approach).
      kind: "translate" (amplitude in metres) or "rotate" (amplitude in radians).
      amplitude: peak displacement.
      frequency: Hz.
      cycles: whole periods (the motion starts and ends at rest at the lifted pose).
    """

    axis: str
    kind: str
    amplitude: float
    frequency: float
    cycles: int


#: Along the approach (peak acceleration 0.006 m x (2 pi 4 Hz)^2 = 3.8 m/s^2, i.e. the
#: object feels up to 1.4 g), across the jaws, then a 15-degree twist about the approach
#: axis; 0.75 s in all.
DEFAULT_SHAKE = (
    ShakeStep("z", "translate", 0.006, 4.0, 1),
    ShakeStep("x", "translate", 0.006, 4.0, 1),
    ShakeStep("z", "rotate", 0.26, 4.0, 1),
)


class Phase:
    """Phase indices (``phase_at`` returns them)."""

    PREGRASP, APPROACH, CLOSE, LIFT, SHAKE, HOLD, DONE = range(7)
    NAMES = ("pregrasp", "approach", "close", "lift", "shake", "hold", "done")


# TrialConfig's fields by check: True / False; a number > 0 or None; the rest are checked one by
# one, and every other field is a number > 0.
_FLAGS = ("free_floating", "sleep", "gravity", "fix_neighbours")
_OPTIONAL_POSITIVE = ("close_time", "solver_tolerance")
_NOT_POSITIVE = frozenset({"shake", "press", "release", "ccd_iterations", *_FLAGS, *_OPTIONAL_POSITIVE})


@dataclass(frozen=True)
class TrialConfig:
    """Timings, distances and speeds of a trial (seconds, metres, m/s, m/s^2).

    Attributes:
      timestep: simulation step; the grippers are tuned for 2 ms.
      settle_time: wait at the pre-grasp pose (transients of the spawn die out).
      clearance: pre-grasp distance back along the approach direction.
      approach_speed: speed of the approach.
      close_time: time for the jaws to close or the cup to seal, wrist still. ``None`` (the
        default) is the gripper's own (:meth:`for_gripper`): for a jaw the time its pads need
        to travel from fully open to closed at its speed plus :data:`GRIP_SETTLE_TIME` (1.0 s
        for the Franka Hand, 80 mm at 0.1 m/s; 1.05 s for the default jaw), so that a thin
        object is reached from the full opening; :data:`SUCTION_CLOSE_TIME` for a cup (the
        press, the seal and the evacuation take well under it). A set value is kept; jaws still
        closing when it ends make the trial ``invalid: still closing``.
      lift_height: how far the object is lifted.
      lift_acceleration: acceleration of the lift's start (the jaw friction limit is
        m (g + a) < 2 mu F with this a).
      lift_speed: top speed of the lift.
      shake: the shake sequence (:class:`ShakeStep`); empty for none.
      hold_time: still time at the end.
      free_floating: no support; the object is held in place until ``release``, and lifted
        along -approach (as large simulated grasp datasets do).
      release: free-floating only: when the held objects are let go, ``"closed"`` (the
        default: at the end of the close phase, so the object cannot move while the jaws close)
        or ``"close_start"`` (at its start: the object is free while the gripper closes on it,
        as in FleX, the simulator of ACRONYM's labels, where even its successful grasps moved
        the object a median 20 mm while closing). :data:`FLEX_LIKE_CONFIG` is the FleX-like trial.
      gravity: free-floating only: False turns gravity off in the trial (then the lift and the
        shake, not the object's weight, test the grasp); on a support it is always on.
      press: metres the target moves past the grasp point along the approach at the start
        of the close phase (at ``approach_speed``), >= 0. A suction cup needs its lip pressed
        onto the surface to touch and seal; jaws close at the grasp point. ``None`` (the
        default) is the gripper's own press, filled in by the engines
        (:meth:`for_gripper`): ``SUCTION_PRESS`` (2 mm) for a cup, 0 for a jaw, so that a
        config written for one gripper (say a longer hold) still seals with a cup.
      grip_window: the label reads the grip over the trial's last ``grip_window`` seconds:
        a pad (or the cup's lip) holds the object at the end if it touched it at some step of
        that window, and a jaw's loss of contact within the window is no drop. The contact set
        of two resting faces can drop out for a single step (measured: every 14th step of a
        box held near its friction limit), and a drop is no one-step event.
      leak_window: a sealed cup's seal breaks when a rim point has leaked (the seal check's
        criterion) for this long without a break in the leak. A lip lifting at one point for
        a few milliseconds vents little air (the cup's pressure changes on the scale of its
        ``evacuation_time``, 50 ms by default), and without the window the label of a cup on a
        light object rocking under the shake hung on single steps.
      sleep: objects at rest sleep (MuJoCo's sleeping, both engines): a body whose
        velocities have stayed below the model's ``opt.sleep_tolerance`` (1e-3) for 10 steps
        (``mujoco.mjMINAWAKE``) is not simulated, no contacts and no degrees of freedom in the
        constraint solve, until an awake body touches it; the gripper never sleeps, and a body
        pulled by the vacuum stays awake. The neighbours of the grasped object then cost
        nothing while nothing touches them (on the default scene 25 contacts per step become
        5). It changes no physics a trial can see beyond a resting body's creep below the
        tolerance: on the first 128 trials of the standard set MuJoCo C gave the same label with
        and without it (``BENCHMARKS.md``). Off in free-floating mode (nothing rests there: the
        objects are held, then fall) and with ``fix_neighbours`` (below). The MJX engine keeps
        it on MuJoCo Warp on a GPU only (:mod:`mjxgrasp.trials.mjx_engine`, "sleeping").
      fix_neighbours: every trial runs with the objects other than the one it grasps fixed in
        place (:attr:`mjxgrasp.Scene.fixed`; :mod:`mjxgrasp.trials.neighbours`): the grasped
        object is ``object_index``, else the first object the approach ray meets (else the
        nearest). Neighbours then cost no degrees of freedom and no resting contacts (45 degrees
        of freedom become 15 on a tray of six objects with the default cup). It changes the physics where
        the gripper or the grasped object pushes a neighbour, which can then not give way.
        Measured against MuJoCo C on the full model (``BENCHMARKS.md``): the same labels on all
        2,048 suction trials of the standard set, but on 195 of 204 (95.6%) Franka-jaw grasps
        on box faces of 16 trays (with sleeping and without), where a finger closing on a small
        pack meets a neighbour that the full model pushes aside. Off by default; for cups, not
        for jaws in clutter; not with ``free_floating``. These trials run without sleeping,
        whatever ``sleep`` says: only the grasped object could fall asleep, and MuJoCo Warp's
        sleeping costs its island bookkeeping every step. On an H200, 16,384 standard trials
        ran 1.16x faster without it, and their labels matched MuJoCo C's on the full model on
        99.07% of 2,048 trials. On MuJoCo C the labels of all 2,048 were the full model's, at
        the same speed (``BENCHMARKS.md``).
      ccd_iterations: the convex collision's iteration cap (MuJoCo's ``opt.ccd_iterations``,
        GJK's and EPA's), an integer >= 1; ``None`` (the default) keeps the model's own (MuJoCo's
        default, 35). On MuJoCo Warp it also sizes the EPA's scratch per contact.
      solver_tolerance: the constraint solver's convergence tolerance (MuJoCo's
        ``opt.tolerance``), > 0; ``None`` (the default) keeps the model's own (1e-8). On MuJoCo
        Warp a step's solver loop runs until the batch's last trial has converged.
        Both change the physics in the last digits at most when the solve and the collisions
        converge well within them. On MuJoCo C's 2,048 standard trials, ``ccd_iterations`` 12
        gave all 2,048 labels of the default, 6 gave 96.6%; ``solver_tolerance`` 1e-6, 1e-5 and
        1e-4 gave 99.80%, 99.56% and 99.56% (``BENCHMARKS.md``).
    """

    timestep: float = 0.002
    settle_time: float = 0.05
    clearance: float = 0.05
    approach_speed: float = 0.25
    close_time: float | None = None
    lift_height: float = 0.10
    lift_acceleration: float = 2.0
    lift_speed: float = 0.25
    shake: tuple = DEFAULT_SHAKE
    hold_time: float = 0.25
    free_floating: bool = False
    press: float | None = None
    grip_window: float = 0.02
    leak_window: float = 0.02
    sleep: bool = True
    release: str = "closed"
    gravity: bool = True
    fix_neighbours: bool = False
    ccd_iterations: int | None = None
    solver_tolerance: float | None = None

    def __post_init__(self):
        for name in _FLAGS:
            object.__setattr__(self, name, flag(name, getattr(self, name)))
        if self.fix_neighbours and self.free_floating:
            fail("fix_neighbours", "False with free_floating=True (free-floating objects have no neighbours at rest)",
                 "True")
        if self.release not in RELEASES:
            fail("release", f"one of {RELEASES}", repr(self.release))
        for name, default in (("release", "closed"), ("gravity", True)):
            if getattr(self, name) != default and not self.free_floating:
                fail(name, f"{default!r} unless free_floating=True (on a support objects rest and fall)",
                     repr(getattr(self, name)))
        for f in fields(self):
            if f.name not in _NOT_POSITIVE:
                object.__setattr__(self, f.name, positive_number(f.name, getattr(self, f.name)))
        for name in _OPTIONAL_POSITIVE:
            if getattr(self, name) is not None:
                object.__setattr__(self, name, positive_number(name, getattr(self, name)))
        if self.ccd_iterations is not None:
            object.__setattr__(self, "ccd_iterations", int_at_least("ccd_iterations", self.ccd_iterations, 1))
        if self.press is not None and self.press != 0:
            object.__setattr__(self, "press", positive_number("press", self.press))
        try:
            steps = tuple(ShakeStep(*s) for s in self.shake)
        except TypeError:
            fail("shake", "steps of (axis, kind, amplitude, frequency, cycles)", repr(self.shake))
        for s in steps:
            if s.axis not in ("x", "y", "z") or s.kind not in ("translate", "rotate"):
                fail("shake", 'steps with axis "x" | "y" | "z" and kind "translate" | "rotate"', repr(s))
            positive_number("shake amplitude", s.amplitude)
            positive_number("shake frequency", s.frequency)
            if int(s.cycles) != s.cycles or s.cycles < 1:
                fail("shake", "whole numbers of cycles >= 1", repr(s))
        object.__setattr__(self, "shake", steps)
        phases = np.diff(self._boundaries(1.0 if self.close_time is None else self.close_time))
        if self.close_time is None:
            phases = np.delete(phases, Phase.CLOSE)     # the gripper's close, checked by for_gripper
        shortest = phases[phases > 0].min()
        if self.timestep > shortest:
            fail("timestep", f"seconds at most the shortest phase ({shortest:g} s)", repr(self.timestep))

    @classmethod
    def from_dict(cls, d: dict) -> "TrialConfig":
        """From a config mapping; unknown keys are an error naming them."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            fail("trial", f"keys among {sorted(known)}", f"unknown keys {unknown}")
        return cls(**d)

    def for_gripper(self, gripper) -> "TrialConfig":
        """This trial with what is unset (None) set to ``gripper``'s: ``press`` (``SUCTION_PRESS``
        for a :class:`mjxgrasp.SuctionCup`, 0 for a jaw) and ``close_time``
        (:func:`gripper_close_time`); set values are kept."""
        suction = isinstance(gripper, SuctionCup)
        press = self.press if self.press is not None else (SUCTION_PRESS if suction else 0.0)
        close = self.close_time if self.close_time is not None else gripper_close_time(gripper)
        if (press, close) == (self.press, self.close_time):
            return self
        return replace(self, press=press, close_time=close)

    @property
    def resolved(self) -> bool:
        """Whether every gripper-dependent setting is set (:meth:`for_gripper`), as running needs."""
        return self.press is not None and self.close_time is not None

    # ---- phase boundaries (seconds from the start) ------------------------------------
    @property
    def lift_time(self) -> float:
        """Duration of the lift: accelerate to ``lift_speed`` (or as far as the height allows), cruise."""
        ramp = self.lift_speed / self.lift_acceleration
        ramp_distance = 0.5 * self.lift_acceleration * ramp ** 2
        if ramp_distance >= self.lift_height:
            return float(np.sqrt(2 * self.lift_height / self.lift_acceleration))
        return ramp + (self.lift_height - ramp_distance) / self.lift_speed

    def boundaries(self) -> np.ndarray:
        """(7,) end times of pregrasp, approach, close, lift, shake, hold (and the start, 0);
        needs ``close_time`` (:meth:`for_gripper` sets the gripper's)."""
        if self.close_time is None:
            fail("config.close_time", "seconds (TrialConfig.for_gripper fills in the gripper's)", "None")
        return self._boundaries(self.close_time)

    def _boundaries(self, close_time: float) -> np.ndarray:
        durations = [self.settle_time, self.clearance / self.approach_speed, close_time, self.lift_time,
                     sum(s.cycles / s.frequency for s in self.shake), self.hold_time]
        return np.concatenate([[0.0], np.cumsum(durations)])

    @property
    def duration(self) -> float:
        """Total simulated time of a trial, seconds."""
        return float(self.boundaries()[-1])

    @property
    def n_steps(self) -> int:
        """Simulation steps of a trial."""
        return int(np.ceil(self.duration / self.timestep))

    def window_steps(self, seconds: float) -> int:
        """Whole steps covering ``seconds`` (rounded up, at least one)."""
        return max(1, int(np.ceil(seconds / self.timestep - 1e-9)))

    @property
    def grip_window_steps(self) -> int:
        """Steps of the grip window."""
        return self.window_steps(self.grip_window)

    @property
    def leak_window_steps(self) -> int:
        """Steps a leak must last to break the seal."""
        return self.window_steps(self.leak_window)


def phase_at(config: TrialConfig, t) -> jax.Array:
    """Phase index (:class:`Phase`) at time ``t`` (s; any shape)."""
    ends = jnp.asarray(config.boundaries()[1:])
    return jnp.sum(jnp.asarray(t)[..., None] >= ends, axis=-1)


def _lift_distance(config: TrialConfig, tau) -> jax.Array:
    """Distance lifted ``tau`` seconds into the lift (clamped to the lift height)."""
    a, v = config.lift_acceleration, config.lift_speed
    ramp = v / a
    accel = 0.5 * a * tau ** 2
    cruise = 0.5 * a * ramp ** 2 + v * (tau - ramp)
    return jnp.clip(jnp.where(tau < ramp, accel, cruise), 0.0, config.lift_height)


def _axis_angle(axis: jax.Array, angle) -> jax.Array:
    """(..., 3, 3) rotation by ``angle`` about the unit ``axis`` (3,) (Rodrigues)."""
    k = jnp.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    angle = jnp.asarray(angle)[..., None, None]
    return jnp.eye(3) + jnp.sin(angle) * k + (1 - jnp.cos(angle)) * (k @ k)


def wrist_target(config: TrialConfig, position, rotation, t):
    """Wrist (TCP) target pose at time ``t`` for a grasp at ``position`` (3,) / ``rotation`` (3, 3).

    ``rotation`` columns are the gripper frame (x closing, y, z approach) in the world;
    ``config.press`` must be set (:meth:`TrialConfig.for_gripper`).

    Returns:
      ``(position (..., 3), rotation (..., 3, 3))`` for ``t`` of shape (...).
    """
    position, rotation = jnp.asarray(position, jnp.float32), jnp.asarray(rotation, jnp.float32)
    t = jnp.asarray(t, jnp.float32)
    if config.press is None:
        fail("config.press", "a number of metres (TrialConfig.for_gripper fills in the gripper's)", "None")
    b = config.boundaries()
    approach = rotation[:, 2]
    # back off along the approach, then move in at constant speed
    back = config.clearance - config.approach_speed * jnp.clip(t - b[1], 0.0, b[2] - b[1])
    back = back - jnp.clip(config.approach_speed * (t - b[2]), 0.0, config.press)   # lip compression
    up = jnp.array([0.0, 0.0, 1.0]) if not config.free_floating else -approach
    lifted = _lift_distance(config, jnp.clip(t - b[3], 0.0, b[4] - b[3]))
    pos = position - back[..., None] * approach + lifted[..., None] * up
    rot = jnp.broadcast_to(rotation, t.shape + (3, 3))
    start = b[4]
    for step in config.shake:                         # static unrolled sequence
        length = step.cycles / step.frequency
        tau = jnp.clip(t - start, 0.0, length)
        wave = step.amplitude * jnp.sin(2 * jnp.pi * step.frequency * tau)
        axis = rotation[:, "xyz".index(step.axis)]
        if step.kind == "translate":
            pos = pos + wave[..., None] * axis
        else:
            rot = _axis_angle(axis, wave) @ rot
        start += length
    return pos, rot


def gripper_command(config: TrialConfig, t) -> jax.Array:
    """Closure command at ``t``: 0 = open (or vacuum off) until the close phase, 1 after."""
    return (jnp.asarray(t) >= config.boundaries()[2]).astype(jnp.float32)


def gripper_close_time(gripper) -> float:
    """The gripper's close phase in seconds (``TrialConfig.close_time`` = None): a jaw's
    ``stroke / speed + GRIP_SETTLE_TIME`` (its pads start fully open and close at ``speed``),
    a cup's :data:`SUCTION_CLOSE_TIME`."""
    if isinstance(gripper, ParallelJaw):
        return float(gripper.stroke / gripper.speed + GRIP_SETTLE_TIME)
    return SUCTION_CLOSE_TIME


#: Metres a suction cup's lip is pressed past the grasp point by default (``TrialConfig.press``).
SUCTION_PRESS = 0.002
#: Seconds a jaw's close phase lasts beyond the travel from fully open to closed: the grip force
#: settles within ~30 ms of contact (:class:`mjxgrasp.ParallelJaw`), and an object that one pad
#: reaches first is pushed to the centre by the fingers' coupling before the other pad presses.
GRIP_SETTLE_TIME = 0.2
#: Seconds of a cup's close phase by default: the 2 mm press takes 8 ms at the approach speed, the
#: seal forms within it and the pull rises over the cup's evacuation time (50 ms by default); the
#: rest lets the bellows and the object settle under the full pull.
SUCTION_CLOSE_TIME = 0.6
#: The default trial of the default jaw (:class:`mjxgrasp.ParallelJaw`: a 1.05 s close).
DEFAULT_CONFIG = TrialConfig().for_gripper(ParallelJaw())
#: The default trial of a suction cup: the lip is pressed 2 mm onto the surface to seal.
SUCTION_CONFIG = TrialConfig().for_gripper(SuctionCup())
#: A FleX-like trial, as ACRONYM's labels were made (Eppner et al., ISRR 2021): a free-floating
#: object without gravity, free while the jaws close on it, then lifted and shaken.
FLEX_LIKE_CONFIG = TrialConfig(free_floating=True, release="close_start", gravity=False)
