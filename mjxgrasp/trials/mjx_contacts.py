"""Contacts of a batch of MJX states, for both of MJX's data layouts, and the per-trial contact
statistics the MJX engine's bookkeeping needs.

The two layouts:

- ``impl="jax"``: every state of the batch has its own fixed-size contact list (``(B, ncon)``
  candidates; a candidate is a contact when ``dist < includemargin``) and its normal force sits
  in row ``efc_address`` of its ``efc_force`` (elliptic cones: the cone's first row).
- ``impl="warp"`` (MuJoCo Warp): one contact list for the whole batch, ``naconmax`` rows of
  which the first ``min(nacon, naconmax)`` are filled (``nacon`` counts past the end when the
  list overflows), each naming its trial (``worldid``); the normal force sits in row
  ``efc_address[:, 0]`` of that trial's ``efc_force``.

:func:`contact_rows` flattens either into the same :class:`ContactRows`; :func:`contact_stats`
reduces them per trial and object with one segment sum, so the cost is linear in the rows whatever
the layout (under ``vmap`` each Warp trial would otherwise scan the whole batch's list).
:func:`trace_contacts` gathers the gripper-object contacts of a few recorded trials with their
points and forces (:mod:`mjxgrasp.trials.trace`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .model import classify_contacts

__all__ = ["ContactRows", "ContactStats", "TraceContacts", "contact_rows", "contact_stats", "is_warp", "trace_contacts"]


class ContactRows(NamedTuple):
    """R contact rows of a batch of B trials (R = B x ncon for ``jax``, ``naconmax`` for ``warp``)."""

    world: jax.Array     #: (R,) int32, the trial (batch index) of each row
    geom: jax.Array      #: (R, 2) int32, the two geom ids
    active: jax.Array    #: (R,) bool, the row is a contact (within its margin, and filled)
    normal: jax.Array    #: (R,) float, normal force (N); 0 where the contact has no constraint row


class ContactStats(NamedTuple):
    """Per-trial contact statistics of a batch of B trials and n_objects objects."""

    pad_counts: jax.Array     #: (B, P, n_objects) int32, contacts between the p-th pad code and each object
    force: jax.Array          #: (B, n_objects) float, summed normal force (N) of gripper-object contacts
    gripper_other: jax.Array  #: (B,) bool, any contact between a gripper geom and a non-gripper geom
    n_active: jax.Array       #: (B,) int32, contacts of the trial


def is_warp(d) -> bool:
    """Whether ``d`` (an ``mjx.Data``) has MuJoCo Warp's layout."""
    return hasattr(d._impl, "contact__worldid")


def contact_rows(d, efc_address: np.ndarray | None = None) -> ContactRows:
    """The contact rows of a batch of states ``d`` (leading batch axis B).

    Args:
      d: batched ``mjx.Data`` of either layout.
      efc_address: ``jax`` layout only: (ncon,) row of each candidate's normal force, the model's
        fixed contact-list layout (-1 where none), as read from an unbatched ``mjx.make_data``.
    """
    impl = d._impl
    if is_warp(d):
        filled = jnp.arange(impl.contact__dist.shape[0]) < impl.nacon[0]
        world = impl.contact__worldid.astype(jnp.int32)
        row = impl.contact__efc_address[:, 0]
        has_row = filled & (row >= 0)
        normal = impl.efc__force[jnp.where(has_row, world, 0), jnp.maximum(row, 0)]
        active = filled & (impl.contact__dist < impl.contact__includemargin)
        return ContactRows(world, impl.contact__geom.astype(jnp.int32), active, jnp.where(has_row, normal, 0.0))
    c = impl.contact
    n_batch, n_con = c.dist.shape
    row = jnp.asarray(np.maximum(efc_address, 0))
    normal = jnp.where(jnp.asarray(efc_address >= 0), impl.efc_force[:, row], 0.0)
    world = jnp.repeat(jnp.arange(n_batch, dtype=jnp.int32), n_con)
    return ContactRows(world, c.geom.reshape(-1, 2).astype(jnp.int32), (c.dist < c.includemargin).reshape(-1),
                       normal.reshape(-1))


def contact_stats(rows: ContactRows, geom_gripper, geom_pad, geom_object, pads: tuple[int, ...], n_batch: int,
                  n_objects: int) -> ContactStats:
    """Reduce contact rows per trial (and per object) with one segment sum.

    Every active row falls in one of its trial's ``(P + 1) * n_objects + 1`` bins (pad code p or
    another gripper geom, times the object touched; or none of them) and adds (1, its normal force
    where it touches an object, 1 where it is gripper / non-gripper) there; rows that are no
    contact get a segment id past the end, which ``segment_sum`` drops. On a GPU the sum is a
    scatter-add with atomics: rows sent to one shared spare bin instead (most rows of MuJoCo
    Warp's list are unfilled) would all contend for that one address.

    Args:
      rows: :func:`contact_rows` of a batch of ``n_batch`` trials.
      geom_gripper, geom_pad, geom_object: a :class:`~mjxgrasp.trials.model.TrialLayout`'s
        per-geom arrays (:func:`~mjxgrasp.trials.model.classify_contacts`).
      pads: the P pad codes to count (:func:`mjxgrasp.trials.model.pad_codes`).
      n_batch, n_objects: B and the scene's object count.
    """
    other, obj, pad = classify_contacts(*(jnp.asarray(a) for a in (geom_gripper, geom_pad, geom_object)), rows.geom,
                                        xp=jnp)
    n_pads = len(pads)
    is_code = pad[:, None] == jnp.asarray(pads, pad.dtype)[None, :]
    slot = jnp.where(jnp.any(is_code, axis=1), jnp.argmax(is_code, axis=1), n_pads)   # n_pads: another gripper geom
    n_bins = (n_pads + 1) * n_objects + 1
    touches = obj >= 0
    bin_ = jnp.where(touches, slot * n_objects + obj, n_bins - 1)
    seg = jnp.where(rows.active, rows.world * n_bins + bin_, n_batch * n_bins)          # past the end: dropped
    values = jnp.stack([jnp.ones_like(rows.normal), jnp.where(touches, rows.normal, 0.0),
                        other.astype(rows.normal.dtype)], axis=1)
    sums = jax.ops.segment_sum(values, seg, n_batch * n_bins).reshape(n_batch, n_bins, 3)
    count = sums[..., 0]
    per_object = (n_batch, n_pads + 1, n_objects)
    return ContactStats(pad_counts=count[:, :-1].reshape(per_object)[:, :n_pads].astype(jnp.int32),
                        force=sums[:, :-1, 1].reshape(per_object).sum(axis=1),
                        gripper_other=jnp.sum(sums[..., 2], axis=1) > 0,
                        n_active=jnp.sum(count, axis=1).astype(jnp.int32))


class TraceContacts(NamedTuple):
    """The gripper-object contacts of R recorded trials at one step, at most C per trial."""

    count: jax.Array     #: (R,) int32, contacts kept (the first ``count`` of the C slots)
    pos: jax.Array       #: (R, C, 3) world points (m)
    force: jax.Array     #: (R, C, 3) newtons, world frame: the gripper's force on the object


def _frame_and_force(d, idx, efc_layout):
    """Contact frames (..., 3, 3) and forces in them (..., 3: normal, two frictions; elliptic
    cones, as ``mj_contactForce`` reads them) of the contact rows ``idx`` of :func:`contact_rows`."""
    impl = d._impl
    if is_warp(d):
        frame, dim = impl.contact__frame[idx], impl.contact__dim[idx]
        address = impl.contact__efc_address[idx][..., :3]
        address = jnp.concatenate([address, jnp.full(address.shape[:-1] + (3 - address.shape[-1],), -1,
                                                     address.dtype)], axis=-1)
        world = impl.contact__worldid[idx]
        force = impl.efc__force[world[..., None], jnp.maximum(address, 0)]
        pos = impl.contact__pos[idx]
    else:
        efc_address, dims = efc_layout
        n_con = efc_address.shape[0]
        world, slot = idx // n_con, idx % n_con
        c = impl.contact
        frame, pos = c.frame.reshape(-1, n_con, 3, 3)[world, slot], c.pos[world, slot]
        dim, first = jnp.asarray(dims)[slot], jnp.asarray(efc_address)[slot]
        address = jnp.where(first[..., None] >= 0, first[..., None] + jnp.arange(3), -1)
        force = impl.efc_force[world[..., None], jnp.maximum(address, 0)]
    kept = (address >= 0) & (jnp.arange(3) < dim[..., None])
    return pos, frame, jnp.where(kept, force, 0.0)


def trace_contacts(d, rows: ContactRows, geom_gripper, geom_pad, geom_object, worlds, max_contacts: int,
                   efc_layout=None) -> TraceContacts:
    """The gripper-object contacts of the trials ``worlds`` (R,) of the batch ``d``, the first
    ``max_contacts`` of each (in row order), with their points and world-frame forces.

    Args:
      d: batched ``mjx.Data`` of either layout; ``rows``: its :func:`contact_rows`.
      geom_gripper, geom_pad, geom_object: a :class:`~mjxgrasp.trials.model.TrialLayout`'s arrays.
      worlds: (R,) int32 batch indices of the recorded trials.
      max_contacts: C, the contacts kept per trial and step.
      efc_layout: ``jax`` layout only: ``(efc_address, dim)``, (ncon,) each, of an unbatched
        ``mjx.make_data`` (the fixed contact list's constraint rows and dimensions).
    """
    _, obj, _ = classify_contacts(*(jnp.asarray(a) for a in (geom_gripper, geom_pad, geom_object)), rows.geom,
                                  xp=jnp)
    touches = rows.active & (obj >= 0)
    mine = touches[None, :] & (rows.world[None, :] == worlds[:, None])                 # (R, rows)
    idx = jax.vmap(lambda m: jnp.nonzero(m, size=max_contacts, fill_value=0)[0])(mine)
    count = jnp.minimum(jnp.sum(mine, axis=1), max_contacts).astype(jnp.int32)
    pos, frame, force = _frame_and_force(d, idx, efc_layout)
    on_second = jnp.einsum("...i,...ij->...j", force, frame)          # f in the contact frame -> on geom2
    gripper_first = jnp.asarray(geom_gripper)[rows.geom[idx, 0]]
    used = jnp.arange(max_contacts)[None, :] < count[:, None]
    world_force = jnp.where(gripper_first[..., None], on_second, -on_second)
    return TraceContacts(count, jnp.where(used[..., None], pos, 0.0), jnp.where(used[..., None], world_force, 0.0))
