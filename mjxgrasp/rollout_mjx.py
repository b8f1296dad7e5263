"""MJX engine for grasp trials, jaw and suction: the same trial and labels as :mod:`mjxgrasp.rollout_mujoco`.

The model is the C engine's (:func:`mjxgrasp.trial_model.prepared_model`, put on the
device with ``mjx.put_model``). A batch of trials is one ``jax.lax.scan`` over the steps of
the trial with the batch's states in its carry. Step ``k`` sets, per trial (``jax.vmap``), the
mocap target from :func:`mjxgrasp.trial.wrist_target` and the gripper's command from
:func:`mjxgrasp.trial.gripper_command` at ``t_k = k * timestep`` (the very functions, not
precomputed arrays), calls the batched ``mjx.step``, reduces the batch's contacts per trial
(:mod:`mjxgrasp.mjx_contacts`, either data layout) and updates, per trial, exactly the
quantities the C engine's loop keeps:

- pre-grasp collision: any active gripper / non-gripper contact after ``mjx.forward`` of
  the initial state (t = 0);
- per-object peak of the summed contact normal force between gripper and object (the
  elliptic cone's normal row of ``efc_force``, as ``mj_contactForce`` reads it);
- jaw: at the end of the close phase, ``still closing`` (the opening's rate, the finger joints'
  velocities summed, as the C engine reads it), else the object grasped (``object_index``, else
  the one touched by both pads, else by most pad contacts, lowest index on ties) or ``no contact``;
  after it, the step at which the pads lost the object (reset when they touch it again);
- cup (the vacuum model of :mod:`mjxgrasp.rollout_mujoco`): the pull as ``xfrc_applied``
  on the object and the cup while sealed (ramped over the cup's evacuation time), from the
  previous step's kinematics; the seal at any step of the close phase at which the cup is not
  sealed, its lip touches an object and every rim point lies within tolerance (``unsealed`` if
  the lip touched but the cup is not sealed at the end of the close phase) and the break once a
  rim point has leaked for ``TrialConfig.leak_window``, both by
  :func:`mjxgrasp.vacuum.scene_seal_gaps` (JAX rays against the scene's render geoms, where
  the C engine's per-step check uses ``mj_ray``: the same geometry and criterion);
- the object's position in the TCP frame at the end of the close phase, at the drop and at
  the end (the slip);
- instability (non-finite ``qpos`` / ``qvel`` or an object faster than
  :data:`~mjxgrasp.rollout_mujoco.MAX_OBJECT_SPEED`), which stops the trial's bookkeeping
  (the C engine returns at that step; here the trial's bookkeeping is frozen at it). Trials
  of a batch are independent: a trial that blows up leaves the others' results unchanged (on
  MuJoCo Warp, whose trials share one contact list, as long as that list does not overflow:
  the engine warns when it does);
- free-floating mode: objects held at their initial pose until the end of the close phase.

Per-trial ``scales`` (friction, mass, vacuum) become batched model fields (friction, body
mass and inertia with a leading batch axis, the rest of the model shared through ``vmap``'s
``in_axes``), so perturbed copies share one compiled program.

A contact is "there" when ``dist < includemargin`` (MuJoCo C keeps exactly the contacts
with ``dist < margin``; the trial models have no ``gap``). Like the C engine, contacts and
kinematics (``xpos``, ``site_xpos``) after a step belong to the state the step started from.

Solver (:data:`SOLVERS`): the trial model's physics (elliptic cones, ``impratio`` 10,
tolerance, at most 100 iterations), solved with Newton, as the C engine does, on MuJoCo Warp
and with conjugate gradients on the JAX implementation: the same constraint problem. On an
H100, Warp with Newton ran the standard set 3.8x faster than Warp with CG (1,486 against 388
trials/s at batch 16,384) with the same agreement with C (99.8% of 512). The JAX
implementation's line search runs as a ``scan`` of ``lax.cond`` that ``vmap``
turns into selects, so every step pays for all ``ls_iterations``; the engine sets
:data:`LS_ITERATIONS` (8, MuJoCo's default 50; Warp with 4 was no faster). Measured on the JAX
implementation: CG with 8 line-search iterations
runs the 512 standard trials in 100 s on an H200 against 229 s with 50 (H100), and agrees with
C on 98.2% of them (H100; 95.5% before the seal was tried at every step of the press, could
form again within it, and the scene settled with prism hulls; 84.2% with 50 and before the
leak window). Newton needs ~3 iterations a step to CG's ~26 (float32, CPU), yet on the GPU it
did not finish those 512 trials in 420 s, and on a CPU it is 2x slower than CG; capping CG at
30 iterations flipped 6 of 8 labels (its 99th percentile is 52), and a looser tolerance saves
almost none (mean 27.7, 26.9, 25.9 iterations at 1e-8, 1e-6, 1e-5: the elliptic cones'
conditioning, not the stopping rule, sets the count), so the model's tolerance is kept.
MuJoCo Warp's solver loop: as MJX sets it up, every step runs all ``opt.iterations`` (100)
solver iterations, kernels launched for the whole batch that trials already converged skip;
the engine turns on MuJoCo Warp's ``graph_conditional`` instead, a loop that ends once every
trial of the batch has converged (a conditional node of the step's CUDA graph, CUDA >= 12.4;
:func:`_solver_loop_conditional`). Each trial does the same iterations either way, so results
do not change: 8 standard trials on a 2-core CPU gave the same labels in 23 s against 98 s, and
on an H200 a step of 16,384 resting trials took 4.8 ms against 23.0 ms (BENCHMARKS.md).
Matrix products are traced at full float32 precision
(:func:`mjxgrasp.kernels.precision.full_precision`), not the TF32 GPUs default to.

Not in this engine: MuJoCo's bad-acceleration warning (``mjWARN_BADQACC``) has no MJX
counterpart, so only the NaN and speed checks mark a trial unstable. MJX runs in float32
(unless ``jax_enable_x64`` is on) while the C engine runs in float64: labels agree away from
the physical limits, metrics (slip, peak force, time held) agree only approximately.

``impl``: ``"jax"`` (MJX's JAX implementation) or ``"warp"`` (MuJoCo Warp, which
mujoco-mjx bundles; needs NVIDIA Warp, ``warp-lang``: the ``warp`` and ``test`` extras install
it); ``impl=None`` picks ``"warp"`` where warp-lang is installed, else ``"jax"``
(:func:`default_impl`). Both run the same model, trial and bookkeeping; what differs:

- contacts: the JAX implementation evaluates a fixed list per trial, the
  :data:`~mjxgrasp.trial_model.MJX_MAX_CONTACTS` closest candidates (a warning tells how many
  trials' active contacts filled it); MuJoCo Warp one list for the whole batch with room for
  that many contacts per trial on average, and up to that many contacts' constraint rows per
  trial (:func:`_warp_data_sizes`; a warning tells when a call overflowed either, which Warp
  flags per batch, not per trial);
- sleeping (:attr:`~mjxgrasp.trial.TrialConfig.sleep`, :func:`_sleeps`): MuJoCo Warp on a GPU
  puts resting objects to sleep as MuJoCo C does (16,384 standard trials 1.22x faster on an H100,
  99.85% of labels as without it); MJX's JAX implementation has no sleeping, and MuJoCo Warp on a
  CPU runs without it too (its sleeping path ran 4 and 36x slower there: 8 standard trials in
  88.8 s against 20.2 s, the 4 small ones in 94.6 s against 2.6 s, 2-core CPU); without it
  resting objects are simulated awake: the same physics up to their creep below the sleep
  tolerance (MuJoCo C's labels of 128 standard trials are the same either way);
- speed and agreement, measured against MuJoCo C on the machine's 16 cores (standard set of
  ``mjxgrasp bench rollout``, BENCHMARKS.md): on an H100, MuJoCo Warp with Newton and sleeping
  ran 16,384 trials as one batch at 1,818 trials/s (62x C's rate in the same run; 2,102 trials/s
  of 2 s trials; 1,490 without sleeping on the same card) and gave C's labels on 99.8% of 512
  (H200, before sleeping: 1,549 trials/s; with CG: 388 trials/s, H100); the JAX implementation
  ran 22.9 trials/s at batch 4,096 (H100) and agreed on 97.5% of 512;
- determinism: MuJoCo Warp fills its contact list with atomic operations, so the order of a
  trial's contacts, and with it the last bits of its solution, changes from run to run: 0.16%
  of 16,384 labels changed between two identical runs on the H100. Both implementations sum
  the contact forces per trial with scatter-adds (:mod:`mjxgrasp.mjx_contacts`), which GPUs run
  in no fixed order, so peak forces may differ in their last bits between runs there (the
  labels do not depend on them). Bitwise-repeatable results come from the C engine.

Compilation: the jitted rollout is cached per (scene MJCF, gripper, config, object_index,
impl) and compiled once per batch size; a second call with the same ones does not retrace
(:func:`trace_count`).
"""

from __future__ import annotations

import os
import warnings
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from ._checks import fail
from .grasps import GraspSet
from .grippers import SuctionCup
from .outcomes import (
    COLLISION,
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
from .kernels import raycast as kr
from .kernels.precision import full_precision
from . import vacuum
from .progress import progress
from .rollout_mujoco import MAX_OBJECT_SPEED
from .scene import Scene
from .trial import TrialConfig, gripper_command, wrist_target
from .trial_inputs import checked_inputs, unsimulated
from .mjx_contacts import contact_rows, contact_stats, is_warp
from .trial_model import (MJX_MAX_CONTACTS, PAD_LEFT, PAD_LIP, PAD_RIGHT, TrialLayout, lift_directions, pad_codes,
                          prepared_model)

__all__ = ["IMPLS", "LS_ITERATIONS", "SOLVERS", "available_impls", "default_batch_size", "default_impl", "label_from_quantities", "run_trials_mjx", "trace_count"]

IMPLS = ("jax", "warp")
#: Line-search iterations of MJX's solver per solver iteration (module docstring: "Solver").
LS_ITERATIONS = 8
#: The constraint solver per implementation, ``mujoco.mjtSolver`` names (module docstring: "Solver").
SOLVERS = {"jax": "mjSOL_CG", "warp": "mjSOL_NEWTON"}
_TRACES = [0]
# MuJoCo Warp's overflow bits (mujoco_warp OverflowType) that drop contacts or constraint rows or
# leave the step undefined: NEFC, NJMAX_NNZ, BROADPHASE, NARROWPHASE, CCD, HFIELD (bits 0-5) and
# NVMAX (bit 7); not the solver's iteration limits, which CG and Newton reach as MuJoCo C does.
_WARP_DROPPED = 0b10111111


def _solver_loop_conditional() -> bool:
    """Whether MuJoCo Warp's solver loop can stop once every trial has converged (module docstring:
    "Solver"): always on a CPU, on a GPU where CUDA supports conditional graph nodes (CUDA >= 12.4)."""
    import warp as wp

    return jax.default_backend() == "cpu" or wp.is_conditional_graph_supported()


def _quiet_warp() -> None:
    """NVIDIA Warp's messages off (its ``config.quiet``): without it, every MJX call on MuJoCo Warp
    printed a line per kernel module loaded (~45 on the first call of a process) to standard
    output. ``MJXGRASP_WARP_VERBOSE=1`` in the environment keeps them."""
    import warp as wp

    if os.environ.get("MJXGRASP_WARP_VERBOSE", "0").strip().lower() in ("0", "", "false", "no", "off"):
        wp.config.quiet = True


def _sleeps(impl: str) -> bool:
    """Whether the engine keeps the trial model's sleeping (module docstring: "sleeping"): on
    MuJoCo Warp on a GPU only."""
    return impl == "warp" and jax.default_backend() != "cpu"


def trace_count() -> int:
    """How many times the MJX rollout has been traced (compiled) in this process."""
    return _TRACES[0]


def available_impls() -> tuple[str, ...]:
    """The MJX implementations this process can run: ``"jax"``, and ``"warp"`` where warp-lang is
    installed and imports (MJX's own test, ``mujoco.mjx.warp.WARP_INSTALLED``)."""
    from mujoco.mjx import warp as mjx_warp

    return IMPLS if mjx_warp.WARP_INSTALLED else IMPLS[:1]


def default_impl() -> str:
    """The implementation ``impl=None`` picks: ``"warp"`` where warp-lang is installed, else ``"jax"``."""
    return available_impls()[-1]


def default_batch_size(n: int, impl: str = "jax") -> int:
    """Trials per vmapped call for ``n`` trials: the next power of two >= n (few distinct compiles),
    capped on an accelerator at 4,096 for ``impl="jax"`` (fits a 80 GB GPU with room) and 16,384
    for ``"warp"`` (an H100 ran 16,384 default-scene trials 15% faster as one batch than as two of
    8,192), and on a CPU at 8 for ``"jax"`` and 32 for ``"warp"``.

    The CPU cap of ``"jax"`` is a workaround: on a 2-core CPU (jax 0.10.2), batches of 16 and 32
    trials of the default scene hung in XLA's CPU runtime after compiling (4 of 4 runs: 0% CPU,
    the main thread waiting for the result, every XLA worker idle; neither
    ``--xla_cpu_multi_thread_eigen=false`` nor ``jax_cpu_enable_async_dispatch=False`` helped),
    while batches of 8 finished (3 of 3); a batch of 16 hung again after the batch became one scan
    of vmapped steps. MuJoCo Warp on the same CPU ran a batch of 32 (in 49 s,
    compilation included, against 115 s for four batches of 8). The C engine is the CPU path.
    """
    on_cpu = jax.default_backend() == "cpu"
    cap = (32 if on_cpu else 16384) if impl == "warp" else (8 if on_cpu else 4096)
    return int(min(cap, 1 << max(0, int(np.ceil(np.log2(max(n, 1)))))))


_KINEMATICS = ("qpos", "qvel", "xpos", "xquat", "xipos", "site_xpos", "site_xmat", "xfrc_applied", "mocap_pos",
               "mocap_quat", "ctrl")


def _kinematics(d) -> dict:
    """The fields of a batch of states that the per-trial bookkeeping reads (leading batch axis)."""
    kin = {name: getattr(d, name) for name in _KINEMATICS}
    kin["overflow"] = d._impl.overflow if is_warp(d) else jnp.zeros(d.qpos.shape[0], jnp.int32)
    return kin


def _in_frame(kin, site: int, point):
    return kin["site_xmat"][site].reshape(3, 3).T @ (point - kin["site_xpos"][site])


def _scaled_models(m, scale, obj_body):
    """The batch's models (per-trial friction, object mass and inertia, leading axis B) and the
    ``in_axes`` that vmap them over those three fields only."""
    def batched(x):
        return jnp.broadcast_to(x, (len(scale),) + x.shape)

    friction = batched(m.geom_friction).at[:, :, 0].multiply(scale[:, :1])
    mass = batched(m.body_mass).at[:, obj_body].multiply(scale[:, 1:2])
    inertia = batched(m.body_inertia).at[:, obj_body].multiply(scale[:, 1:2, None])
    models = m.replace(geom_friction=friction, body_mass=mass, body_inertia=inertia)
    axes = jax.tree_util.tree_map(lambda _: None, m).replace(geom_friction=0, body_mass=0, body_inertia=0)
    return models, axes


def _make_rollout(layout: TrialLayout, config: TrialConfig, gripper, object_index, n_objects: int, geometry,
                  efc_address):
    """jit of the batched trial for one model / config / object choice; the mjx model and data are arguments.

    The scan runs over the steps of the trial with the whole batch in its carry: the controls of
    every trial (vmapped), one batched ``mjx.step``, the batch's contact statistics
    (:mod:`mjxgrasp.mjx_contacts`, either data layout) and every trial's bookkeeping (vmapped).
    """
    from mujoco import mjx

    suction = layout.suction
    dt = config.timestep
    b = config.boundaries()
    n_steps = config.n_steps
    end_close = int(np.rint(b[3] / dt))
    obj_ids = jnp.arange(n_objects)
    qa = layout.wrist_qadr
    obj_qadr = jnp.asarray(layout.object_qadr)
    obj_body = jnp.asarray(layout.object_body)
    fixed_obj = -1 if object_index is None else int(object_index)
    stroke = 0.0 if suction else float(gripper.stroke)
    finger_dofs = None if suction else jnp.asarray(layout.finger_dofs)
    close_failure = UNSEALED if suction else STILL_CLOSING    # the close's own failure: no seal, jaws still moving
    pads = pad_codes(suction)
    leak_steps = config.leak_window_steps
    if suction:
        arrays, geom_object = geometry
        arrays = jax.tree_util.tree_map(jnp.asarray, arrays)
        geom_object = jnp.asarray(geom_object)
        radius, tol = jnp.float32(gripper.radius), jnp.float32(gripper.lip_tolerance)
        pulled = jnp.asarray(np.append(layout.object_body, layout.cup_body))

    def stats_of(d):
        rows = contact_rows(d, efc_address)
        return contact_stats(rows, layout.geom_gripper, layout.geom_pad, layout.geom_object, pads,
                             d.qpos.shape[0], n_objects)

    def pose(kin, obj):
        return jax.lax.dynamic_slice(kin["qpos"], (obj_qadr[obj],), (7,))

    def gaps(kin, obj):
        poses = jnp.concatenate([kin["xpos"][obj_body], kin["xquat"][obj_body]], axis=1)
        axis = kin["site_xmat"][layout.lip_site].reshape(3, 3)[:, 2]
        return vacuum.scene_seal_gaps(arrays, geom_object, poses, kin["site_xpos"][layout.lip_site], axis, radius,
                                      tol, obj)

    def pull_forces(kin, obj, pull):
        """xfrc_applied rows of the objects and the cup: the vacuum pull (zero where ``pull`` is 0)."""
        point = kin["site_xpos"][layout.lip_site]
        force = -pull * kin["site_xmat"][layout.lip_site].reshape(3, 3)[:, 2]
        on = jnp.zeros((n_objects + 1, 3), force.dtype).at[obj].set(force).at[n_objects].set(-force)
        torque = jnp.cross(point[None, :] - kin["xipos"][pulled], on)
        return kin["xfrc_applied"].at[pulled].set(jnp.concatenate([on, torque], axis=1))

    def placed(kin, position, rotation):
        """One trial's state fields at t = 0: the wrist and its target at the pre-grasp pose, the jaw open."""
        p0, r0 = wrist_target(config, position, rotation, jnp.float32(0.0))
        q0 = kr.mat_to_quat(r0)
        fields = {"qpos": kin["qpos"].at[qa:qa + 3].set(p0).at[qa + 3:qa + 7].set(q0),
                  "mocap_pos": kin["mocap_pos"].at[layout.mocap].set(p0),
                  "mocap_quat": kin["mocap_quat"].at[layout.mocap].set(q0)}
        if not suction:
            fields["ctrl"] = kin["ctrl"].at[layout.actuator].set(stroke)
        return fields

    def carry0(kin, stats):
        collision = stats.gripper_other
        zero3 = jnp.zeros(3, kin["qpos"].dtype)
        false = jnp.bool_(False)
        return {
            "stopped": collision, "reason": jnp.where(collision, COLLISION, NONE).astype(jnp.int32),
            "obj": jnp.int32(max(fixed_obj, 0)), "peak": jnp.zeros(n_objects, kin["qpos"].dtype),
            "object": jnp.where(collision, -1, fixed_obj).astype(jnp.int32),   # the C engine's obj, -1 for None
            "rel_close": zero3, "rel_drop": zero3, "drop_step": jnp.int32(-1), "final": pose(kin, max(fixed_obj, 0)),
            "touched": jnp.full(len(pads), -1, jnp.int32), "rel_end": zero3, "lip_touched": false,
            "sealed": false, "most_contacts": jnp.int32(0), "leak_since": jnp.int32(-1),
            "sealed_at": jnp.float32(-1.0),                     # the latest seal's time (< 0: none yet)
            "start": kin["qpos"][obj_qadr[:, None] + jnp.arange(3)], "held_q": kin["qpos"][layout.object_q],
            "overflow": jnp.int32(0)}

    def controls(c, kin, position, rotation, pull, k, t, closed):
        """One trial's state fields before step ``k`` (at time ``t``, the gripper commanded closed or
        not): wrist target, jaw command or vacuum pull, free-floating hold."""
        p, r = wrist_target(config, position, rotation, t)
        fields = {"mocap_pos": kin["mocap_pos"].at[layout.mocap].set(p),
                  "mocap_quat": kin["mocap_quat"].at[layout.mocap].set(kr.mat_to_quat(r))}
        if config.free_floating:
            hold = k < end_close
            fields["qpos"] = kin["qpos"].at[layout.object_q].set(
                jnp.where(hold, c["held_q"], kin["qpos"][layout.object_q]))
            fields["qvel"] = kin["qvel"].at[layout.object_v].set(jnp.where(hold, 0.0, kin["qvel"][layout.object_v]))
        if suction:
            ramp = jnp.minimum(1.0, (t - c["sealed_at"]) / gripper.evacuation_time)
            fields["xfrc_applied"] = pull_forces(kin, c["obj"], jnp.where(c["sealed"] & closed, pull * ramp, 0.0))
        else:
            fields["ctrl"] = kin["ctrl"].at[layout.actuator].set(jnp.where(closed, 0.0, stroke))
        return fields

    def update(c, kin, stats, k, closed):
        """One trial's bookkeeping after step ``k`` (the C engine's loop body)."""
        live = ~c["stopped"]
        speed = jnp.max(jnp.linalg.norm(kin["qvel"][layout.object_lin].reshape(-1, 3), axis=1))
        bad = ~(jnp.all(jnp.isfinite(kin["qpos"])) & jnp.all(jnp.isfinite(kin["qvel"]))) | (speed > MAX_OBJECT_SPEED)
        unstable = live & bad
        counts = dict(zip(pads, stats.pad_counts))
        ok = live & ~bad
        peak = jnp.where(ok, jnp.maximum(c["peak"], stats.force), c["peak"])
        step_end = k + 1
        at_close = ok & (step_end == end_close)
        after = ok & (step_end > end_close)
        lip_touched, sealed = c["lip_touched"], c["sealed"]
        known = (fixed_obj >= 0) | (lip_touched if suction else step_end > end_close)   # the C engine's obj
        touch_now = jnp.stack([counts[code][c["obj"]] > 0 for code in pads])
        touched = jnp.where(ok & known & touch_now, step_end, c["touched"]).astype(jnp.int32)
        leak_since, sealed_at = c["leak_since"], c["sealed_at"]
        if suction:
            lip = counts[PAD_LIP] if fixed_obj < 0 else jnp.where(obj_ids == fixed_obj, counts[PAD_LIP], 0)
            trying = ok & ~sealed & closed & (step_end <= end_close) & jnp.any(lip > 0)
            obj = jnp.where(trying, jnp.argmax(lip), c["obj"]).astype(jnp.int32)
            picked = trying
            g = gaps(kin, obj)
            seals = trying & jnp.all(jnp.abs(g) <= tol)
            leaking = ok & sealed & jnp.any(g > tol)
            leak_since = jnp.where(leaking, jnp.where(leak_since < 0, step_end, leak_since), -1).astype(jnp.int32)
            broke = leaking & (step_end - leak_since + 1 >= leak_steps)
            lip_touched = lip_touched | trying
            sealed = seals | (sealed & ~broke)
            no_contact = at_close & ~lip_touched
            sealed_at = jnp.where(seals, step_end.astype(jnp.float32) * jnp.float32(dt), sealed_at)
            close_failed = at_close & lip_touched & ~sealed                          # unsealed
            new_drop = broke & (step_end > end_close)
            drop_step = jnp.where(new_drop, step_end, c["drop_step"])
        else:
            close_failed = at_close & still_closing(jnp.sum(kin["qvel"][finger_dofs]), gripper.speed)
            pad_contacts = counts[PAD_LEFT] + counts[PAD_RIGHT]
            both = (counts[PAD_LEFT] > 0) & (counts[PAD_RIGHT] > 0)
            chosen = jnp.where(jnp.any(both), jnp.argmax(both), jnp.argmax(pad_contacts))
            settled = at_close & ~close_failed
            obj = jnp.where(settled & (fixed_obj < 0), chosen, c["obj"]).astype(jnp.int32)
            picked = settled & (fixed_obj < 0) & jnp.any(pad_contacts > 0)
            touching = pad_contacts[obj] > 0
            no_contact = settled & ~touching
            new_drop = after & ~touching & (c["drop_step"] < 0)
            drop_step = jnp.where(after & touching, -1, jnp.where(new_drop, step_end, c["drop_step"]))
        rel = _in_frame(kin, layout.tcp, kin["xpos"][obj_body[obj]])
        reason = jnp.where(unstable, UNSTABLE, jnp.where(close_failed, close_failure,
                                                         jnp.where(no_contact, NO_CONTACT, c["reason"])))
        last = ok & (step_end == n_steps)
        return {**c, "stopped": c["stopped"] | unstable | close_failed | no_contact,
                "reason": reason.astype(jnp.int32), "obj": obj, "peak": peak,
                "object": jnp.where(picked, obj, c["object"]).astype(jnp.int32),
                "rel_close": jnp.where(at_close, rel, c["rel_close"]),
                "rel_drop": jnp.where(new_drop, rel, c["rel_drop"]), "drop_step": drop_step.astype(jnp.int32),
                "final": jnp.where(live, pose(kin, obj), c["final"]),     # the C engine's pose at its return
                "touched": touched, "rel_end": jnp.where(last, rel, c["rel_end"]),
                "lip_touched": lip_touched, "sealed": sealed,
                "most_contacts": jnp.maximum(c["most_contacts"], stats.n_active),
                "leak_since": leak_since, "sealed_at": sealed_at, "overflow": c["overflow"] | kin["overflow"]}

    def result(c, kin, lift_dir):
        obj = c["obj"]
        risen = (kin["qpos"][obj_qadr[obj] + jnp.arange(3)] - c["start"][obj]) @ lift_dir
        return {"reason": c["reason"], "touched": c["touched"], "sealed": c["sealed"], "risen": risen,
                "drop_step": c["drop_step"], "rel_close": c["rel_close"], "rel_drop": c["rel_drop"],
                "rel_end": c["rel_end"], "peak": c["peak"][obj], "final": c["final"], "object": c["object"],
                "most_contacts": c["most_contacts"], "overflow": c["overflow"]}

    def rollout(m, d0, position, rotation, scale, lift_dir):
        _TRACES[0] += 1
        models, axes = _scaled_models(m, scale, obj_body)
        step = jax.vmap(mjx.step, in_axes=(axes, 0))
        pull = (gripper.max_pull if suction else 0.0) * scale[:, 2]
        d = jax.vmap(lambda _: d0)(jnp.arange(len(position)))
        d = d.replace(**jax.vmap(placed)(_kinematics(d), position, rotation))
        d = jax.vmap(mjx.forward, in_axes=(axes, 0))(models, d)
        lanes = jax.vmap(carry0)(_kinematics(d), stats_of(d))

        def body(carry, k):
            d, lanes = carry
            t = k.astype(jnp.float32) * jnp.float32(dt)
            closed = gripper_command(config, t) >= 0.5
            fields = jax.vmap(controls, in_axes=(0, 0, 0, 0, 0, None, None, None))(
                lanes, _kinematics(d), position, rotation, pull, k, t, closed)
            d = step(models, d.replace(**fields))
            lanes = jax.vmap(update, in_axes=(0, 0, 0, None, None))(lanes, _kinematics(d), stats_of(d), k, closed)
            return (d, lanes), None

        (d, lanes), _ = jax.lax.scan(body, (d, lanes), jnp.arange(n_steps, dtype=jnp.int32))
        return jax.vmap(result)(lanes, _kinematics(d), lift_dir)

    return jax.jit(full_precision(rollout))


def _warp_data_sizes(model, batch_size: int) -> dict:
    """MuJoCo Warp's contact and constraint capacities for a batch: :data:`MJX_MAX_CONTACTS`
    contacts per trial on average (one list for the batch), and per trial the constraint rows of
    that many contacts of the model's largest condim (elliptic cones) plus its equality and joint rows."""
    condim = int(np.max(model.geom_condim)) if model.ngeom else 1
    njmax = MJX_MAX_CONTACTS * condim + 6 * model.neq + model.njnt
    return {"naconmax": batch_size * MJX_MAX_CONTACTS, "njmax": int(njmax)}


class _Engine:
    """The trial model on the device, its compiled rollout and its initial data per batch size."""

    def __init__(self, scene: Scene, gripper, config: TrialConfig, object_index, impl: str):
        import mujoco
        from mujoco import mjx

        if impl == "warp":
            _quiet_warp()
        model, names = prepared_model(scene, gripper, config)
        model.opt.solver = getattr(mujoco.mjtSolver, SOLVERS[impl])    # module docstring: "Solver"
        model.opt.ls_iterations = LS_ITERATIONS
        if not _sleeps(impl):
            model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self.model, self.impl = model, impl
        m = mjx.put_model(model, impl=impl)
        self._data = {}                                        # batch size (0: any) -> initial data
        if impl == "warp":                                     # overflows are read from the data and warned about
            m = m.replace(opt=m.opt.replace(_impl=m.opt._impl.replace(warn_overflow=0,
                                                                        graph_conditional=_solver_loop_conditional())))
            efc_address = None
        else:
            self._data[0] = mjx.make_data(m)
            efc_address = np.asarray(self._data[0]._impl.contact.efc_address)
        self.m = m
        self.layout = TrialLayout(model, names, len(scene.objects))
        geometry = scene._geometry
        self.rollout = _make_rollout(self.layout, config, gripper, object_index, len(scene.objects),
                                     (geometry.arrays, geometry.geom_object), efc_address)

    def data(self, batch_size: int):
        """The unbatched initial ``mjx.Data`` (Warp's is sized for ``batch_size`` trials)."""
        from mujoco import mjx

        if self.impl != "warp":
            return self._data[0]
        if batch_size not in self._data:
            self._data[batch_size] = mjx.make_data(self.model, impl="warp", **_warp_data_sizes(self.model, batch_size))
        return self._data[batch_size]


@lru_cache(maxsize=8)
def _engine(mjcf: str, gripper, config: TrialConfig, object_index, impl: str, _scene_ref) -> _Engine:
    return _Engine(_scene_ref[0], gripper, config, object_index, impl)


class _Ref(tuple):
    """A tuple holding the scene that compares equal for any scene (the cache key is its MJCF)."""

    def __eq__(self, other):
        return isinstance(other, _Ref)

    def __hash__(self):
        return 0


def _check_impl(impl) -> str:
    if impl is None:
        return default_impl()
    if impl not in IMPLS:
        fail("impl", f"None or one of {IMPLS}", repr(impl))
    if impl not in available_impls():
        fail("impl", '"jax", or "warp" with NVIDIA Warp (warp-lang) installed', '"warp" without warp-lang')
    return impl


def run_trials_mjx(scene: Scene, grasps: GraspSet, gripper, config: TrialConfig | None = None, *,
                   object_index: int | None = None, scales=None, batch_size: int | None = None,
                   impl: str | None = None) -> Outcomes:
    """Run one trial per valid grasp on MJX (a ``lax.scan`` over the steps of a batch) and label it, jaw or cup.

    Same trial, labels and metrics as :func:`mjxgrasp.rollout_mujoco.run_trials` (see the
    module docstring for what differs).

    Args:
      scene: the scene.
      grasps: N grasps in the world frame; invalid rows get ``invalid: no contact`` without simulation.
      gripper: a :class:`mjxgrasp.ParallelJaw` or :class:`mjxgrasp.SuctionCup`.
      config: the trial; default as :func:`~mjxgrasp.rollout_mujoco.run_trials`.
      object_index: the object to grasp; default: the one the gripper touches (C engine's rule).
      scales: optional (N, 3) per-trial factors on friction, object mass and vacuum.
      batch_size: trials per vmapped call (the last chunk is padded; :func:`default_batch_size`
        by default). Bounds device memory: a chunk holds ``batch_size`` MJX states. The
        compiled rollout is reused for every chunk and every later call with the same scene,
        gripper, config, object_index, impl and batch size.
      impl: MJX implementation, "jax" or "warp"; None: :func:`default_impl` (module docstring).

    Returns:
      :class:`~mjxgrasp.outcomes.Outcomes` of N trials.
    """
    config, scales = checked_inputs(scene, grasps, gripper, config, object_index, scales)
    n = len(grasps)
    impl = _check_impl(impl)
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer))
                                   or batch_size < 1):
        fail("batch_size", "None or a positive integer", repr(batch_size))
    out = unsimulated(scene, n, object_index)
    rows = np.flatnonzero(grasps.valid)
    if len(rows) == 0:
        return Outcomes(**out, engine=f"mjx-{impl}")
    oi = None if object_index is None else int(object_index)
    engine = _engine(scene.to_mjcf(), gripper, config, oi, impl, _Ref((scene,)))
    bs = int(batch_size or default_batch_size(len(rows), impl))
    d0 = engine.data(bs)
    inputs = (np.asarray(grasps.position[rows], np.float32), np.asarray(grasps.rotation[rows], np.float32),
              np.asarray(scales[rows], np.float32), lift_directions(config, grasps.rotation[rows]).astype(np.float32))
    parts = []
    with progress(len(rows), "trials") as bar:
        for start in range(0, len(rows), bs):
            chunk = [a[start:start + bs] for a in inputs]
            k = len(chunk[0])
            chunk = [np.concatenate([a, np.repeat(a[:1], bs - k, 0)]) for a in chunk]   # pad to the static batch size
            chunk_out = jax.device_get(engine.rollout(engine.m, d0, *(jnp.asarray(a) for a in chunk)))
            parts.append({key: np.asarray(v)[:k] for key, v in chunk_out.items()})
            bar.update(k)
    res = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    full_lists = int(np.count_nonzero(res["most_contacts"] >= MJX_MAX_CONTACTS))
    if impl == "jax" and full_lists:
        warnings.warn(f"{full_lists} MJX trials filled the contact list ({MJX_MAX_CONTACTS} contacts, "
                      "trial_model.MJX_MAX_CONTACTS): contacts beyond it were dropped", stacklevel=2)
    if np.any(res["overflow"] & _WARP_DROPPED):          # Warp's flags: the batch's shared list or a trial's rows
        warnings.warn("MuJoCo Warp overflowed its contact or constraint capacity in this call "
                      "(rollout_mjx._warp_data_sizes): contacts or constraints beyond it were dropped", stacklevel=2)
    rea = res["reason"].astype(np.int8)
    suction = isinstance(gripper, SuctionCup)
    grip, drop_step = grip_at_end(res["touched"], res["sealed"], suction, res["drop_step"], config)
    lab = label_from_quantities(rea, grip, res["risen"], config.lift_height)
    valid = rea == NONE
    kept = grip | res["sealed"] | (not suction)
    th = held_time(drop_step, kept, config)
    rel_end = np.where((drop_step < 0)[:, None], res["rel_end"], res["rel_drop"])
    fin = res["final"].astype(np.float64)
    fin = np.where(np.all(np.isfinite(fin), axis=1, keepdims=True), fin, np.nan)
    out["label"][rows], out["reason"][rows], out["final_pose"][rows] = lab, rea, fin
    out["object"][rows] = res["object"]
    out["time_held"][rows] = np.where(valid, th, 0.0)
    out["slip"][rows] = np.where(valid, np.linalg.norm(rel_end - res["rel_close"], axis=1), 0.0)
    out["peak_force"][rows] = np.where(valid, res["peak"], 0.0)
    return Outcomes(**out, engine=f"mjx-{impl}")

