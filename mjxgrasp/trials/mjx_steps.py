"""The per-step work of a batch of grasp trials on MJX-layout data, apart from the step itself.

One trial step, for a batch of B trials (:mod:`mjxgrasp.trials.rules` for the rules): before
the physics step, the fields to write into the batch's data (:meth:`BatchSteps.before`: the
wrist targets of :func:`~mjxgrasp.trials.protocol.wrist_target`, the objects held in place in
free-floating mode, the gripper's controls); after it, the observation (contacts reduced per
trial, :mod:`mjxgrasp.trials.mjx_contacts`) and the rules' update (:meth:`BatchSteps.after`).
Both run on ``jax.numpy`` over the whole batch and read the data only through the attributes of
an ``mjx.Data`` (either layout: MJX's JAX implementation or MuJoCo Warp's), so two engines
share them: the MJX engine's ``lax.scan`` around the batched ``mjx.step``
(:mod:`mjxgrasp.trials.mjx_engine`) and the world engine's loop around MuJoCo Warp's step on
worlds of different scenes (:mod:`mjxgrasp.trials.worlds_engine`).

The cup's seal rays are cast against the scene's render geoms (:func:`mjxgrasp.trials.vacuum.scene_seal_gaps`):
one scene's arrays shared by the batch, or arrays with a leading batch axis, one scene per
trial (:meth:`BatchSteps.after`'s ``geometry``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..kernels import raycast as kr
from . import vacuum
from .mjx_contacts import contact_rows, contact_stats, trace_contacts
from .model import MJX_MAX_CONTACTS, TrialLayout
from .protocol import wrist_target
from .rules import Observation, PullKinematics, Schedule, initial_state, risen, update

__all__ = ["BatchSteps"]


class BatchSteps:
    """The per-step functions of one trial layout, schedule and gripper (module docstring).

    Args:
      layout: the trial model's :class:`~mjxgrasp.trials.model.TrialLayout`.
      schedule, rules: the trial's :class:`~mjxgrasp.trials.rules.Schedule` and gripper rules.
      efc_layout: MJX's JAX implementation: ``(efc_address, dim)`` of its fixed contact list
        (:func:`~mjxgrasp.trials.mjx_contacts.contact_rows`); None for MuJoCo Warp.
    """

    def __init__(self, layout: TrialLayout, schedule: Schedule, rules, efc_layout=None):
        self.layout, self.schedule, self.rules = layout, schedule, rules
        self.config = schedule.config
        self.efc_layout = efc_layout
        self.efc_address = None if efc_layout is None else efc_layout[0]
        self.obj_body = jnp.asarray(layout.object_body)
        self.object_q = jnp.asarray(layout.object_q)
        self.object_v = jnp.asarray(layout.object_v)
        self.finger_dofs = None if layout.suction else jnp.asarray(layout.finger_dofs)
        self.pulled = jnp.asarray(np.append(layout.object_body, layout.cup_body)) if layout.suction else None

    def max_pull(self, scale):
        """(B,) the cup's largest pull (N) of each trial, times its vacuum scale ``scale[:, 2]``; 0 for a jaw."""
        return (self.rules.gripper.max_pull if self.layout.suction else 0.0) * scale[:, 2]

    def risen(self, d, state, start, lift_dir):
        """(B,) how far each trial's object rose along ``lift_dir`` (B, 3) from ``start`` (B, n, 3)
        to its position in the final states ``d`` (:func:`~mjxgrasp.trials.rules.risen`), m."""
        return risen(jnp, state, start, self.layout.object_pose(jnp, d.qpos, d.xpos, d.xquat), lift_dir)

    def observe(self, d) -> Observation:
        """The rules' :class:`~mjxgrasp.trials.rules.Observation` of a batch of states ``d``."""
        layout, b = self.layout, d.qpos.shape[0]
        rows = contact_rows(d, self.efc_address)
        stats = contact_stats(rows, layout.geom_gripper, layout.geom_pad, layout.geom_object, self.rules.pads, b,
                              self.schedule.n_objects)
        velocity = layout.object_velocity(jnp, d.qvel)
        opening = (jnp.zeros(b, d.qvel.dtype) if self.finger_dofs is None
                   else jnp.sum(d.qvel[:, self.finger_dofs], axis=1))
        return Observation(
            finite=jnp.all(jnp.isfinite(d.qpos), axis=1) & jnp.all(jnp.isfinite(d.qvel), axis=1),
            object_speed=jnp.sqrt(jnp.max(jnp.sum(velocity * velocity, axis=2), axis=1)),
            object_pos=d.xpos[:, self.obj_body], object_pose=layout.object_pose(jnp, d.qpos, d.xpos, d.xquat),
            tcp_pos=d.site_xpos[:, layout.tcp], tcp_rot=d.site_xmat[:, layout.tcp].reshape(b, 3, 3),
            opening_rate=opening, pad_counts=stats.pad_counts, force=stats.force, n_active=stats.n_active,
            gripper_other=stats.gripper_other)

    def targets(self, position, rotation, t):
        """The wrist targets (B, 3), (B, 4) quaternion of every trial at time ``t`` (s)."""
        p, r = jax.vmap(lambda pos, rot: wrist_target(self.config, pos, rot, t))(position, rotation)
        return p, kr.mat_to_quat(r)

    def start(self, d, position, rotation) -> dict:
        """The fields that place every trial's wrist and target at the pre-grasp pose (jaws open)."""
        layout, qa = self.layout, self.layout.wrist_qadr
        p0, q0 = self.targets(position, rotation, jnp.float32(0.0))
        fields = {"qpos": d.qpos.at[:, qa:qa + 3].set(p0).at[:, qa + 3:qa + 7].set(q0),
                  "mocap_pos": d.mocap_pos.at[:, layout.mocap].set(p0),
                  "mocap_quat": d.mocap_quat.at[:, layout.mocap].set(q0)}
        if not layout.suction:
            fields["ctrl"] = d.ctrl.at[:, layout.actuator].set(float(self.rules.gripper.stroke))
        return fields

    def first_state(self, d):
        """(rules' initial state, objects' start positions (B, n, 3), their held qpos) after the start's forward."""
        obs0 = self.observe(d)
        return initial_state(jnp, self.schedule, self.rules, obs0), obs0.object_pose[:, :, :3], d.qpos[:, self.object_q]

    def before(self, d, state, k, position, rotation, max_pull, held_q) -> dict:
        """The fields to write before step ``k``: wrist targets, held objects, the gripper's controls."""
        layout, b = self.layout, d.qpos.shape[0]
        t = k.astype(jnp.float32) * jnp.float32(self.config.timestep)
        p, q = self.targets(position, rotation, t)
        fields = {"mocap_pos": d.mocap_pos.at[:, layout.mocap].set(p),
                  "mocap_quat": d.mocap_quat.at[:, layout.mocap].set(q)}
        if self.config.free_floating:                          # objects held in place until released
            hold = k < self.schedule.release
            fields["qpos"] = d.qpos.at[:, self.object_q].set(jnp.where(hold, held_q, d.qpos[:, self.object_q]))
            fields["qvel"] = d.qvel.at[:, self.object_v].set(jnp.where(hold, 0.0, d.qvel[:, self.object_v]))
        kin = (PullKinematics(d.site_xpos[:, layout.lip_site], d.site_xmat[:, layout.lip_site].reshape(b, 3, 3),
                              d.xipos[:, self.pulled]) if self.rules.needs_kinematics else None)
        controls = self.rules.controls(jnp, self.schedule, state, k, kin, max_pull)
        if controls.ctrl is not None:
            fields["ctrl"] = d.ctrl.at[:, layout.actuator].set(controls.ctrl)
        if controls.xfrc is not None:
            fields["xfrc_applied"] = d.xfrc_applied.at[:, self.pulled].set(controls.xfrc)
        return fields

    def after(self, d, state, k, geometry):
        """The rules' state after step ``k`` from the stepped states ``d``.

        ``geometry``: the cup's ``(arrays, geom_object, per_trial)`` (module docstring); None for a jaw.
        """
        return update(jnp, self.schedule, self.rules, state, self.observe(d), k, self._gaps_of(d, geometry))

    def _gaps_of(self, d, geometry):
        """The rules' ``gaps(obj, need)`` on the states ``d``: every trial's seal rays (``need`` unused)."""
        if geometry is None:
            return None
        arrays, geom_object, per_trial = geometry
        layout, gripper, obj_body = self.layout, self.rules.gripper, self.obj_body
        radius, tol = jnp.float32(gripper.radius), jnp.float32(gripper.lip_tolerance)

        def one(arrays, geom_object, xpos, xquat, lip_pos, lip_mat, obj):
            poses = jnp.concatenate([xpos[obj_body], xquat[obj_body]], axis=1)
            return vacuum.scene_seal_gaps(arrays, geom_object, poses, lip_pos, lip_mat.reshape(3, 3)[:, 2], radius,
                                          tol, obj)

        axis = 0 if per_trial else None

        def gaps(obj, need):
            return jax.vmap(one, in_axes=(axis, axis, 0, 0, 0, 0, 0))(
                arrays, geom_object, d.xpos, d.xquat, d.site_xpos[:, layout.lip_site],
                d.site_xmat[:, layout.lip_site], obj)
        return gaps

    def snapshot(self, d, state, after, record):
        """The recorded trials' part of a step (:class:`~mjxgrasp.trials.trace.TraceSteps`, one step):
        whether each was live, the object it knew, TCP, gripper and object poses, contacts (``state``:
        the rules' state the step began with), the seal and seal gap (``after``: its update)."""
        layout = self.layout
        contacts = trace_contacts(d, contact_rows(d, self.efc_address), layout.geom_gripper, layout.geom_pad,
                                  layout.geom_object, record, MJX_MAX_CONTACTS, self.efc_layout)
        tcp = jnp.concatenate([d.site_xpos[record, layout.tcp],
                               kr.mat_to_quat(d.site_xmat[record, layout.tcp].reshape(-1, 3, 3))], axis=-1)
        bodies = jnp.asarray(layout.gripper_body)
        return (~state.stopped[record], state.object[record], tcp,
                jnp.concatenate([d.xpos[record][:, bodies], d.xquat[record][:, bodies]], axis=-1),
                jnp.concatenate([d.xpos[record][:, self.obj_body], d.xquat[record][:, self.obj_body]], axis=-1),
                contacts.count, contacts.pos, contacts.force, d.qpos[record], after.sealed[record],
                after.seal_gap[record])
