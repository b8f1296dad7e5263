"""Every jitted kernel that may run on a GPU multiplies float32 matrices at full precision.

GPUs multiply float32 in TF32 (10-bit mantissa) unless told otherwise; the checks run on the
CPU by lowering each kernel and reading the precision of every ``dot_general`` it contains.
"""

from __future__ import annotations

import re

import jax.numpy as jnp
import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.candidates import support
from mjxgrasp.world import render
from mjxgrasp.kernels import boxes as kb
from mjxgrasp.kernels import suction as ks
from mjxgrasp.trials.mujoco_engine import _trajectory_fn
from mjxgrasp.trials.protocol import SUCTION_CONFIG


def dot_precisions(lowered) -> list[str]:
    """The operand precisions of every dot_general of a lowered function (an entry per dot)."""
    text = lowered.as_text()
    found = re.findall(r"stablehlo\.dot_general[^\n]*?precision = \[(\w+), (\w+)\]", text)
    assert len(found) == text.count("stablehlo.dot_general"), "a dot_general without a precision attribute"
    return [p for pair in found for p in pair]


def _suction():
    params = ks.SuctionParams(*(jnp.float32(x) for x in (0.9, 0.1, 0.01, 0.002, 0.05)))
    return ks.suction_batch.lower(jnp.ones((1, 24, 24)), jnp.array([[30.0, 30.0, 12.0, 12.0]]),
                                  jnp.ones((1, 24, 24), bool), params, max_candidates=8, top_k=4)


def _render():
    scene = mg.Scene.packaged_food(2, seed=0)
    poses = jnp.asarray(scene.poses[None], jnp.float32)
    return render.render_arrays.lower(scene.geometry.arrays, poses, jnp.zeros((1, 3)), jnp.eye(3)[None],
                                      jnp.array([[10.0, 10.0, 4.0, 4.0]]), height=8, width=8)


def _support():
    return support._fit.lower(jnp.ones((16, 16)), jnp.array([20.0, 20.0, 8.0, 8.0]), jnp.zeros(2, jnp.uint32),
                              jnp.float32(0.005))


def _trajectories():
    return _trajectory_fn(SUCTION_CONFIG).lower(jnp.zeros((2, 3)), jnp.tile(jnp.eye(3), (2, 1, 1)))


def _boxes():
    return kb.decompose_batch.lower(jnp.zeros((2, 64, 3)), jnp.ones((2, 64), bool))


@pytest.mark.parametrize("lower", [_suction, _render, _support, _trajectories, _boxes],
                         ids=["suction_batch", "render_arrays", "support_fit", "wrist_trajectories", "boxes"])
def test_kernel_matrix_products_are_full_precision(lower):
    precisions = dot_precisions(lower())
    assert precisions, "the kernel has no matrix product: the check would check nothing"
    assert set(precisions) == {"HIGHEST"}


def test_the_check_sees_default_precision():
    import jax

    lowered = jax.jit(lambda a, b: a @ b).lower(np.ones((3, 3), np.float32), np.ones((3, 3), np.float32))
    assert dot_precisions(lowered) == ["DEFAULT", "DEFAULT"]
