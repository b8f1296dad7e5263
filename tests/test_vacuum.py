"""The suction seal check against true object geometry (analytic cases)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from mjxgrasp.trials import vacuum
from mjxgrasp.kernels import raycast as kr

CUP_R, TOL = 0.01, 0.003
DOWN = jnp.array([0.0, 0.0, -1.0])


def _one(kind, size, pos=(0.0, 0.0, 0.0)):
    return {kind: kr.GeomGroup(jnp.asarray([size], jnp.float32), jnp.asarray([pos], jnp.float32),
                               jnp.eye(3)[None], jnp.zeros(1, jnp.int32))}


BOX = _one("box", (0.05, 0.04, 0.03))                      # top face at z = 0.03


def _seals(geoms, tcp, approach=DOWN):
    return bool(vacuum.seals(jnp.asarray(tcp, jnp.float32), approach, CUP_R, TOL, geoms))


def test_centred_on_a_face_seals_and_gaps_are_zero():
    assert _seals(BOX, (0.0, 0.0, 0.03))
    gaps = vacuum.seal_gaps(jnp.array([0.01, 0.0, 0.03]), DOWN, CUP_R, TOL, BOX)
    np.testing.assert_allclose(np.asarray(gaps), 0.0, atol=1e-6)


def test_lifted_by_less_than_the_tolerance_still_seals_more_does_not():
    assert _seals(BOX, (0.0, 0.0, 0.03 + 0.8 * TOL))
    assert not _seals(BOX, (0.0, 0.0, 0.03 + 1.5 * TOL))


def test_across_an_edge_does_not_seal():
    assert _seals(BOX, (0.05 - CUP_R - 0.001, 0.0, 0.03))
    assert not _seals(BOX, (0.05 - 0.5 * CUP_R, 0.0, 0.03))


@pytest.mark.parametrize("radius, expected", [(0.04, True), (0.02, True), (0.012, False)])
def test_spheres_seal_while_the_rim_sag_is_within_the_tolerance(radius, expected):
    """Sag R - sqrt(R^2 - r^2): 1.3 mm (R = 40 mm), 2.7 mm (20 mm), 5.4 mm (12 mm) for r = 10 mm."""
    ball = _one("sphere", (radius, 0.0, 0.0))
    assert _seals(ball, (0.0, 0.0, radius)) == expected


@pytest.mark.parametrize("tilt_deg, expected", [(5.0, True), (30.0, False)])
def test_a_tilted_cup_seals_only_while_the_rim_stays_within_the_tolerance(tilt_deg, expected):
    """On a flat face the rim's height varies by r tan(tilt): 0.9 mm at 5 degrees, 5.8 mm at 30."""
    a = np.radians(tilt_deg)
    approach = jnp.array([np.sin(a), 0.0, -np.cos(a)], jnp.float32)
    assert _seals(BOX, (0.0, 0.0, 0.03), approach) == expected
