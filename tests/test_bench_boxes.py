"""``mjxgrasp bench boxes``: the NumPy baseline agrees with the JAX box kernels, and a smoke run.

The L-shape test and the smoke run decompose (2048, 3) point sets through
:func:`mjxgrasp.bench.boxes.decompose_jax`, so they share one compiled function.
"""

from __future__ import annotations

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from mjxgrasp.bench import boxes as bench
from mjxgrasp.bench import numpy_boxes as nb
from mjxgrasp.kernels import boxes as kb


def _inside(points, centre, rotation, half, tol=1e-5):
    """Are all (M, 3) points inside the box, up to ``tol`` metres?"""
    local = (np.asarray(points) - np.asarray(centre)) @ np.asarray(rotation)
    return bool(np.all(np.abs(local) <= np.asarray(half) + tol))


def test_min_volume_box_matches_jax_on_a_rotated_cuboid():
    rng = np.random.default_rng(0)
    half = np.array([0.06, 0.03, 0.015])
    q = rng.normal(size=4)
    rotation = trimesh.transformations.quaternion_matrix(q / np.linalg.norm(q))[:3, :3]
    points = (rng.uniform(-half, half, (2000, 3)) @ rotation.T + [0.1, -0.2, 0.3]).astype(np.float32)
    box = nb.min_volume_box(points)
    ref = kb.min_volume_box(jnp.asarray(points), jnp.ones(len(points), bool))
    volume, ref_volume = np.prod(2 * box.half_extents), float(kb.box_volume(ref))
    assert volume == pytest.approx(ref_volume, rel=0.02)
    assert volume <= np.prod(2 * half) * 1.02                         # near the true cuboid
    assert np.all(np.diff(box.half_extents) <= 0)
    np.testing.assert_allclose(box.rotation.T @ box.rotation, np.eye(3), atol=1e-5)
    assert np.linalg.det(box.rotation) == pytest.approx(1.0, abs=1e-5)
    assert _inside(points, *box)


def test_numpy_decompose_matches_jax_on_an_l_shape():
    points = bench.l_shape().sample(bench.QUICK_SINGLE_POINTS, seed=1).astype(np.float32)
    boxes = nb.decompose(points)
    ref = bench.decompose_jax(points)
    assert len(boxes) == int(ref.count) == 2                          # the bar and the post
    members = np.concatenate([m for *_, m in boxes])
    np.testing.assert_array_equal(np.sort(members), np.arange(len(points)))   # a partition
    for centre, rotation, half, m in boxes:
        assert _inside(points[m], centre, rotation, half)
    volumes = sorted(np.prod(2 * h) for _, _, h, _ in boxes)
    ref_volumes = sorted(np.prod(2 * np.asarray(ref.boxes.half_extents[:2]), axis=1))
    np.testing.assert_allclose(volumes, ref_volumes, rtol=0.02)


def test_bench_boxes_quick_run():
    lines = []
    rows = bench.run(quick=True, out=lines.append)
    assert [(r["case"], r["backend"]) for r in rows] == [("single", "numpy"), ("single", "jax"),
                                                         ("batch", "numpy"), ("batch", "jax")]
    assert [r["objects"] for r in rows] == [1, 1, *bench.QUICK_BATCH_SIZES * 2]
    for r in rows:
        assert math.isfinite(r["ms_per_object"]) and r["ms_per_object"] > 0, r
        assert math.isfinite(r["speedup_vs_numpy"]) and r["speedup_vs_numpy"] > 0, r
        assert r["agree"] is True, r
        assert r["repeats"] == 1 and r["compile_s"] >= 0 and r["boxes"] >= r["objects"]
        assert isinstance(r["device"], str) and r["device"]
    assert all(r["compile_s"] > 0 for r in rows if r["backend"] == "jax")
    json.dumps(rows)
    assert any("ms/object" in line for line in lines)


def test_bench_boxes_rejects_bad_batch_sizes():
    with pytest.raises(ValueError, match="batch_sizes"):
        bench.run(quick=True, batch_sizes=(0,), out=None)
