"""MJX engine for parallel-jaw grasp trials: the same trial and labels as :mod:`mjxgrasp.rollout_mujoco`.

The model is the C engine's (:func:`mjxgrasp.rollout_mujoco.trial_model`, put on the device
with ``mjx.put_model``). Every trial is one ``jax.lax.scan`` over the steps of the trial,
and trials run as one ``jax.vmap`` over a batch. Inside the scan, step ``k`` sets the mocap
target from :func:`mjxgrasp.trial.wrist_target` and the jaw's control from
:func:`mjxgrasp.trial.gripper_command` at ``t_k = k * timestep`` (the very functions, not
precomputed arrays), calls ``mjx.step`` and updates, in the carry, exactly the quantities
the C engine's loop keeps:

- pre-grasp collision: any active gripper / non-gripper contact after ``mjx.forward`` of
  the initial state (t = 0);
- per-object peak of the summed contact normal force between gripper and object (the
  elliptic cone's normal row of ``efc_force``, as ``mj_contactForce`` reads it);
- at the end of the close phase: the object grasped (``object_index``, else the one touched
  by both pads, else by most pad contacts, lowest index on ties) or ``no contact``, and the
  object's position in the TCP frame;
- after it: the step at which the pads lost the object (reset when they touch it again)
  and the object's TCP-frame position then;
- instability (non-finite ``qpos`` / ``qvel`` or an object faster than
  :data:`~mjxgrasp.rollout_mujoco.MAX_OBJECT_SPEED`), which stops the trial's bookkeeping
  (the C engine returns at that step; here the trial's state is frozen at it);
- at the end: pads touching the object, its height risen, its final pose.

A contact is "there" when ``dist < includemargin`` (MuJoCo C keeps exactly the contacts
with ``dist < margin``; the trial models have no ``gap``). Like the C engine, contacts and
kinematics (``xpos``, ``site_xpos``) after a step belong to the state the step started from.

Not in this engine (yet): MuJoCo's bad-acceleration warning (``mjWARN_BADQACC``) has no
MJX counterpart, so only the NaN and speed checks mark a trial unstable; suction; the
free-floating mode. MJX runs in float32 (unless ``jax_enable_x64`` is on) while the C
engine runs in float64: labels agree away from the physical limits, metrics (slip, peak
force, time held) agree only approximately.

Compilation: the jitted rollout is cached per (scene MJCF, gripper, config, object_index,
batch size); a second call with the same ones does not retrace (:func:`trace_count`).
"""

from __future__ import annotations

from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from ._checks import fail
from .grasps import GraspSet
from .grippers import ParallelJaw
from .outcomes import (
    COLLISION,
    DROPPED,
    HELD,
    INVALID,
    is_held,
    NO_CONTACT,
    NONE,
    UNSTABLE,
    Outcomes,
)
from .kernels import raycast as kr
from .rollout_mujoco import DEFAULT_CONFIG, MAX_OBJECT_SPEED, check_trial_args, trial_model
from .scene import Scene
from .trial import TrialConfig, gripper_command, wrist_target

__all__ = ["run_jaw_trials_mjx", "trace_count"]

_TRACES = [0]


def trace_count() -> int:
    """How many times the MJX rollout has been traced (compiled) in this process."""
    return _TRACES[0]


class _Layout:
    """Static indices of the trial model and of MJX's (fixed) contact list."""

    def __init__(self, model, names, n_objects: int, data0):
        self.wrist_qadr = int(model.jnt_qposadr[model.joint(names["free_joint"]).id])
        self.mocap = int(model.body_mocapid[model.body(names["target"]).id])
        self.actuator = int(model.actuator(names["actuator"]).id)
        self.tcp = int(model.site(names["tcp"]).id)
        wrist = model.body(names["wrist"]).id
        geom_gripper = model.body_rootid[model.geom_bodyid] == wrist
        geom_pad = np.zeros(model.ngeom, np.int8)
        geom_pad[model.geom(names["left_pad"]).id] = 1
        geom_pad[model.geom(names["right_pad"]).id] = 2
        geom_object = np.full(model.ngeom, -1, np.int32)
        self.object_qadr = np.zeros(n_objects, np.int64)
        self.object_vadr = np.zeros(n_objects, np.int64)
        self.object_body = np.zeros(n_objects, np.int64)
        for i, body_name in enumerate(names["objects"]):
            body = model.body(body_name).id
            self.object_body[i] = body
            geom_object[model.geom_bodyid == body] = i
            jnt = model.body_jntadr[body]
            self.object_qadr[i], self.object_vadr[i] = model.jnt_qposadr[jnt], model.jnt_dofadr[jnt]
        self.geom_gripper, self.geom_pad, self.geom_object = geom_gripper, geom_pad, geom_object
        # MJX's contact list has a static length and constraint layout (its geom ids are filled by collision)
        self.c_efc = np.asarray(data0._impl.contact.efc_address)     # row of the normal force (elliptic cone)
        self.lin = np.concatenate([np.arange(a, a + 3) for a in self.object_vadr]) if n_objects else np.zeros(0, int)


def _active(d):
    c = d._impl.contact
    return c.dist < c.includemargin


def _classify(layout, d):
    """Per MJX contact row: (gripper vs other geom, object index of gripper-object rows else -1, pad 1 / 2 else 0)."""
    geom = d._impl.contact.geom.reshape(-1, 2)
    g1, g2 = geom[:, 0], geom[:, 1]
    gg, gp, go = (jnp.asarray(a) for a in (layout.geom_gripper, layout.geom_pad, layout.geom_object))
    grip1, grip2 = gg[g1], gg[g2]
    other = grip1 != grip2
    obj = jnp.where(other, jnp.where(grip1, go[g2], go[g1]), -1)
    pad = jnp.where(obj >= 0, jnp.where(grip1, gp[g1], gp[g2]), 0)
    return other, obj, pad


def _object_in_tcp(layout, d, obj):
    point = d.xpos[jnp.asarray(layout.object_body)[obj]]
    return d.site_xmat[layout.tcp].reshape(3, 3).T @ (point - d.site_xpos[layout.tcp])


def _make_rollout(model, layout: _Layout, config: TrialConfig, stroke: float, object_index, n_objects: int):
    """jit(vmap(trial)) for one model / config / object choice; the mjx model is an argument."""
    from mujoco import mjx

    dt = config.timestep
    b = config.boundaries()
    n_steps = config.n_steps
    end_close = int(np.rint(b[3] / dt))
    c_efc = jnp.asarray(np.maximum(layout.c_efc, 0))
    c_has_efc = jnp.asarray(layout.c_efc >= 0)
    obj_ids = jnp.arange(n_objects)
    qa = layout.wrist_qadr
    obj_qadr = jnp.asarray(layout.object_qadr)
    fixed_obj = -1 if object_index is None else int(object_index)

    def pose(d, obj):
        return jax.lax.dynamic_slice(d.qpos, (obj_qadr[obj],), (7,))

    def contact_stats(d):
        act = _active(d)
        _, c_obj, c_pad = _classify(layout, d)
        on_obj = act[None, :] & (c_obj[None, :] == obj_ids[:, None])             # (n_obj, ncon)
        on_pad = on_obj & (c_pad[None, :] > 0)
        left = jnp.any(on_pad & (c_pad[None, :] == 1), axis=1)
        right = jnp.any(on_pad & (c_pad[None, :] == 2), axis=1)
        normal = jnp.where(c_has_efc, d._impl.efc_force[c_efc], 0.0)
        force = jnp.sum(jnp.where(on_obj, normal[None, :], 0.0), axis=1)
        return on_pad, left, right, force

    def trial(m, d0, position, rotation):
        _TRACES[0] += 1
        p0, r0 = wrist_target(config, position, rotation, jnp.float32(0.0))
        q0 = kr.mat_to_quat(r0)
        d = d0.replace(
            qpos=d0.qpos.at[qa:qa + 3].set(p0).at[qa + 3:qa + 7].set(q0),
            mocap_pos=d0.mocap_pos.at[layout.mocap].set(p0),
            mocap_quat=d0.mocap_quat.at[layout.mocap].set(q0),
            ctrl=d0.ctrl.at[layout.actuator].set(stroke))
        d = mjx.forward(m, d)
        collision = jnp.any(_active(d) & _classify(layout, d)[0])
        start_z = d.qpos[obj_qadr + 2]
        zero3 = jnp.zeros(3, d.qpos.dtype)
        carry0 = {
            "d": d, "stopped": collision, "reason": jnp.where(collision, COLLISION, NONE).astype(jnp.int32),
            "obj": jnp.int32(max(fixed_obj, 0)), "peak": jnp.zeros(n_objects, d.qpos.dtype),
            "rel_close": zero3, "rel_drop": zero3, "drop_step": jnp.int32(-1), "final": pose(d, max(fixed_obj, 0)),
            "pads_left": jnp.bool_(False), "pads_right": jnp.bool_(False), "rel_end": zero3}

        def body(c, k):
            d = c["d"]
            t = k.astype(jnp.float32) * jnp.float32(dt)
            p, r = wrist_target(config, position, rotation, t)
            ctrl = jnp.where(gripper_command(config, t) >= 0.5, 0.0, stroke)
            d = d.replace(mocap_pos=d.mocap_pos.at[layout.mocap].set(p),
                          mocap_quat=d.mocap_quat.at[layout.mocap].set(kr.mat_to_quat(r)),
                          ctrl=d.ctrl.at[layout.actuator].set(ctrl))
            d = mjx.step(m, d)
            live = ~c["stopped"]
            speed = jnp.max(jnp.linalg.norm(d.qvel[layout.lin].reshape(-1, 3), axis=1)) if n_objects else 0.0
            bad = ~(jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))) | (speed > MAX_OBJECT_SPEED)
            unstable = live & bad
            on_pad, left, right, force = contact_stats(d)
            ok = live & ~bad
            peak = jnp.where(ok, jnp.maximum(c["peak"], force), c["peak"])
            step_end = k + 1
            at_close = ok & (step_end == end_close)
            # the object: fixed, else touched by both pads, else by most pad contacts (lowest index on ties)
            counts = jnp.sum(on_pad, axis=1)
            both = left & right
            chosen = jnp.where(jnp.any(both), jnp.argmax(both), jnp.argmax(counts)).astype(jnp.int32)
            obj = jnp.where(at_close & (fixed_obj < 0), chosen, c["obj"])
            touching = jnp.any(on_pad[obj])
            no_contact = at_close & ~touching
            rel = _object_in_tcp(layout, d, obj)
            rel_close = jnp.where(at_close, rel, c["rel_close"])
            after = ok & (step_end > end_close)
            new_drop = after & ~touching & (c["drop_step"] < 0)
            drop_step = jnp.where(after & touching, -1, jnp.where(new_drop, step_end, c["drop_step"]))
            rel_drop = jnp.where(new_drop, rel, c["rel_drop"])
            reason = jnp.where(unstable, UNSTABLE, jnp.where(no_contact, NO_CONTACT, c["reason"]))
            stop_now = unstable | no_contact
            final = jnp.where(live, pose(d, obj), c["final"])   # the C engine's pose at its return
            last = ok & (step_end == n_steps)
            return {"d": d, "stopped": c["stopped"] | stop_now, "reason": reason.astype(jnp.int32), "obj": obj, "peak": peak,
                        "rel_close": rel_close, "rel_drop": rel_drop, "drop_step": drop_step.astype(jnp.int32), "final": final,
                        "pads_left": jnp.where(last, left[obj], c["pads_left"]),
                        "pads_right": jnp.where(last, right[obj], c["pads_right"]),
                        "rel_end": jnp.where(last, rel, c["rel_end"])}, None

        c, _ = jax.lax.scan(body, carry0, jnp.arange(n_steps, dtype=jnp.int32))
        d = c["d"]
        obj = c["obj"]
        risen = d.qpos[obj_qadr[obj] + 2] - start_z[obj]
        return {"reason": c["reason"], "obj": obj, "left": c["pads_left"], "right": c["pads_right"], "risen": risen,
                    "drop_step": c["drop_step"], "rel_close": c["rel_close"], "rel_drop": c["rel_drop"],
                    "rel_end": c["rel_end"], "peak": c["peak"][obj], "final": c["final"]}

    return jax.jit(jax.vmap(trial, in_axes=(None, None, 0, 0)))


@lru_cache(maxsize=8)
def _engine(mjcf: str, gripper: ParallelJaw, config: TrialConfig, object_index, _scene_ref):
    from mujoco import mjx

    scene = _scene_ref[0]
    model, names = trial_model(scene, gripper)
    if abs(model.opt.timestep - config.timestep) > 1e-12:
        model.opt.timestep = config.timestep
    m = mjx.put_model(model)
    d0 = mjx.make_data(m)
    layout = _Layout(model, names, len(scene.objects), d0)
    fn = _make_rollout(model, layout, config, float(gripper.stroke), object_index, len(scene.objects))
    return m, d0, fn


class _Ref(tuple):
    """A tuple holding the scene that compares equal for any scene (the cache key is its MJCF)."""

    def __eq__(self, other):
        return isinstance(other, _Ref)

    def __hash__(self):
        return 0


def label_from_quantities(reason, left, right, risen, lift_height):
    """The C engine's label rule: held iff both pads touch the object at the end and it rose >= half the lift."""
    held = is_held(left & right, risen, lift_height)
    return np.where(reason != NONE, INVALID, np.where(held, HELD, DROPPED)).astype(np.int8)


def run_jaw_trials_mjx(scene: Scene, grasps: GraspSet, gripper: ParallelJaw, config: TrialConfig = DEFAULT_CONFIG,
                       *, object_index: int | None = None, batch_size: int | None = None) -> Outcomes:
    """Run one parallel-jaw trial per valid grasp on MJX (``jax.vmap`` of a ``lax.scan``) and label it.

    Same trial, labels and metrics as :func:`mjxgrasp.rollout_mujoco.run_jaw_trials` (see the
    module docstring for what differs).

    Args:
      scene: the scene (objects the jaws touch should be boxes, spheres, capsules or meshes:
        MJX has no box-cylinder collisions).
      grasps: N grasps in the world frame; invalid rows get ``invalid: no contact`` without simulation.
      gripper: the jaw.
      config: the trial (``free_floating`` not supported).
      object_index: the object to grasp; default: the one the pads touch at the end of the close phase.
      batch_size: trials per vmapped call (the last chunk is padded); default: all valid trials at once.
        The compiled rollout is reused for every chunk and every later call with the same
        scene, gripper, config, object_index and batch size.

    Returns:
      :class:`~mjxgrasp.outcomes.Outcomes` of N trials.
    """
    if not isinstance(scene, Scene):
        fail("scene", "an mjxgrasp.Scene", type(scene).__name__)
    if not isinstance(gripper, ParallelJaw):
        fail("gripper", "an mjxgrasp.ParallelJaw", type(gripper).__name__)
    check_trial_args(scene, grasps, config, object_index, engine="MJX")
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer))
                                   or batch_size < 1):
        fail("batch_size", "None or a positive integer", repr(batch_size))
    n = len(grasps)
    label = np.full(n, INVALID, np.int8)
    reason = np.full(n, NO_CONTACT, np.int8)
    time_held, slip, peak = np.zeros(n), np.zeros(n), np.zeros(n)
    final = np.tile(scene.poses[object_index or 0], (n, 1)).astype(np.float64)
    rows = np.flatnonzero(grasps.valid)
    if len(rows) == 0 or len(scene.objects) == 0:
        return Outcomes(label=label, reason=reason, time_held=time_held, slip=slip, peak_force=peak, final_pose=final)
    oi = None if object_index is None else int(object_index)
    m, d0, fn = _engine(scene.to_mjcf(), gripper, config, oi, _Ref((scene,)))
    bs = int(batch_size or len(rows))
    pos = np.asarray(grasps.position[rows], np.float32)
    rot = np.asarray(grasps.rotation[rows], np.float32)
    parts = []
    for start in range(0, len(rows), bs):
        p, r = pos[start:start + bs], rot[start:start + bs]
        k = len(p)
        if k < bs:                                   # pad to the static batch size
            p = np.concatenate([p, np.repeat(p[:1], bs - k, 0)])
            r = np.concatenate([r, np.repeat(r[:1], bs - k, 0)])
        out = jax.device_get(fn(m, d0, jnp.asarray(p), jnp.asarray(r)))
        parts.append({key: np.asarray(v)[:k] for key, v in out.items()})
    res = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    dt = config.timestep
    lift_start = config.boundaries()[3]
    rea = res["reason"].astype(np.int8)
    lab = label_from_quantities(rea, res["left"], res["right"], res["risen"], config.lift_height)
    valid = rea == NONE
    dropped_at = res["drop_step"]
    th = np.where(dropped_at < 0, config.n_steps * dt - lift_start, dropped_at * dt - lift_start)
    rel_end = np.where((dropped_at < 0)[:, None], res["rel_end"], res["rel_drop"])
    fin = res["final"].astype(np.float64)
    fin = np.where(np.all(np.isfinite(fin), axis=1, keepdims=True), fin, np.nan)
    label[rows], reason[rows] = lab, rea
    time_held[rows] = np.where(valid, np.maximum(th, 0.0), 0.0)
    slip[rows] = np.where(valid, np.linalg.norm(rel_end - res["rel_close"], axis=1), 0.0)
    peak[rows] = np.where(valid, res["peak"], 0.0)
    final[rows] = fin
    return Outcomes(label=label, reason=reason, time_held=time_held, slip=slip, peak_force=peak, final_pose=final)
