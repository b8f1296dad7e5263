"""Per-trial contact statistics from flat contact rows (both MJX data layouts reduce through them)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from mjxgrasp.trials.mjx_contacts import ContactRows, contact_stats

# geoms: 0 left pad, 1 right pad (gripper), 2 object 0, 3 object 1, 4 the floor
GRIPPER = np.array([True, True, False, False, False])
PAD = np.array([1, 2, 0, 0, 0])
OBJECT = np.array([-1, -1, 0, 1, -1])


def test_counts_forces_and_gripper_contacts_per_trial():
    rows = ContactRows(
        world=jnp.array([0, 0, 0, 1, 1, 1]),
        geom=jnp.array([[0, 2], [2, 1], [2, 4], [0, 3], [4, 1], [3, 1]]),   # pad / object in either order
        active=jnp.array([True, True, True, False, True, True]),
        normal=jnp.array([3.0, 4.0, 10.0, 99.0, 2.0, 0.5]))
    st = contact_stats(rows, GRIPPER, PAD, OBJECT, (1, 2), n_batch=3, n_objects=2)
    # trial 0: left and right pad on object 0; trial 1: the right pad on object 1 (the left pad's
    # contact with object 1 is not active); trial 2: no rows
    np.testing.assert_array_equal(st.pad_counts, [[[1, 0], [1, 0]], [[0, 0], [0, 1]], [[0, 0], [0, 0]]])
    np.testing.assert_allclose(st.force, [[7.0, 0.0], [0.0, 0.5], [0.0, 0.0]])   # object-floor force not counted
    np.testing.assert_array_equal(st.gripper_other, [True, True, False])          # trial 1: pad on the floor too
    np.testing.assert_array_equal(st.n_active, [3, 2, 0])


def test_other_gripper_geoms_count_in_force_and_unfilled_rows_are_dropped():
    gripper, pad, obj = np.append(GRIPPER, True), np.append(PAD, 0), np.append(OBJECT, -1)   # geom 5: the shaft
    rows = ContactRows(
        world=jnp.array([0, 0, 7, 0]),                        # an unfilled Warp row may name any trial
        geom=jnp.array([[5, 3], [1, 3], [0, 2], [5, 4]]),
        active=jnp.array([True, True, False, True]),
        normal=jnp.array([1.5, 2.0, 50.0, 8.0]))
    st = contact_stats(rows, gripper, pad, obj, (1, 2), n_batch=2, n_objects=2)
    np.testing.assert_array_equal(st.pad_counts, [[[0, 0], [0, 1]], [[0, 0], [0, 0]]])   # the shaft is no pad
    np.testing.assert_allclose(st.force, [[0.0, 3.5], [0.0, 0.0]])   # shaft and pad on object 1; not the floor
    np.testing.assert_array_equal(st.gripper_other, [True, False])
    np.testing.assert_array_equal(st.n_active, [3, 0])
