"""The NumPy baseline (mjxgrasp.bench.numpy_suction) agrees with the JAX suction kernels; bench smoke test."""

from __future__ import annotations

import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.world import synthetic as syn
from mjxgrasp.bench import numpy_suction as ns
from mjxgrasp.kernels import depth as kd
from mjxgrasp.kernels import suction as ks

CUP = mg.SuctionCup()
SCENES = ["packaged_food", "box_on_table", "box_unmasked"]


def _box_on_table():
    """A 120 x 80 x 80 mm box (yawed 15 degrees) on a table, 0.6 m below an overhead camera."""
    prims = [syn.Primitive("box", (0.0, 0.0, -0.01), (0.3, 0.3, 0.01), support=True),
             syn.Primitive("box", (0.02, -0.01, 0.04), (0.06, 0.04, 0.04), yaw_deg=15)]
    frame, seg = syn.render(syn.overhead_camera(), prims)
    return syn.add_noise(frame, 0.0005, 0.005, seed=3), seg


@pytest.fixture(scope="module")
def results():
    """Both implementations on three 640x480 scenes: one jitted JAX call, three NumPy calls."""
    food, food_seg = syn.packaged_food_depth_scene(noise=True, seed=0)
    box, box_seg = _box_on_table()
    scenes = {"packaged_food": (food, food_seg >= 0), "box_on_table": (box, box_seg >= 0),
              "box_unmasked": (box, np.ones(box_seg.shape, bool))}
    params = ks.SuctionParams(c=jnp.float32(0.9), floor=jnp.float32(0.5), cup_radius=jnp.float32(CUP.radius),
                              lip_tolerance=jnp.float32(CUP.lip_tolerance),
                              column_height=jnp.float32(CUP.column_height))
    frames = [scenes[name] for name in SCENES]
    res = ks.suction_batch(jnp.asarray(np.stack([f.depth for f, _ in frames])),
                           jnp.asarray(np.stack([f.camera.intrinsics for f, _ in frames])),
                           jnp.asarray(np.stack([m for _, m in frames])), params, with_maps=True)
    out = {}
    for b, name in enumerate(SCENES):
        frame, mask = scenes[name]
        jax_out = {k: np.asarray(getattr(res, k)[b]) for k in
                   ("position", "normal", "score", "uv", "valid", "quality_map", "score_map")}
        np_out = ns.suction_image_numpy(frame.depth, frame.camera.intrinsics, mask, cup_radius=CUP.radius,
                                        lip_tolerance=CUP.lip_tolerance, column_height=CUP.column_height)
        out[name] = (jax_out, np_out)
    return out


@pytest.mark.parametrize("scene", SCENES)
def test_quality_maps_agree(results, scene):
    j, n = results[scene]
    assert n["quality_map"].shape == j["quality_map"].shape == (480, 640)
    assert n["quality_map"].dtype == np.float32
    diff = np.abs(n["quality_map"] - j["quality_map"])
    # Float rounding can flip a cosine or quality sitting exactly on a threshold: allow a few pixels.
    assert np.mean(diff > 1e-4) < 1e-3, f"max diff {diff.max()}"
    assert np.quantile(diff, 0.999) < 1e-4


@pytest.mark.parametrize("scene", SCENES)
def test_score_maps_agree(results, scene):
    j, n = results[scene]
    diff = np.abs(n["score_map"] - j["score_map"])
    assert np.all(np.isfinite(n["score_map"]))
    assert np.mean(diff > 1e-4) < 1e-3, f"max diff {diff.max()}"
    assert 0.0 <= n["score_map"].min() and n["score_map"].max() <= 1.0


@pytest.mark.parametrize("scene", SCENES)
def test_candidates_agree(results, scene):
    j, n = results[scene]
    for key, shape in (("position", (32, 3)), ("normal", (32, 3)), ("score", (32,)), ("uv", (32, 2)),
                       ("valid", (32,))):
        assert n[key].shape == shape, key
    nv, jv = n["valid"], j["valid"]
    assert jv.sum() >= 3, "the scene should yield several grasps"
    assert abs(int(nv.sum()) - int(jv.sum())) <= 2
    assert np.all(nv[:nv.sum()]) and not np.any(nv[nv.sum():]), "valid rows first"
    assert np.all(np.diff(n["score"][nv]) <= 0), "best first"
    # The best grasp: same pixel up to tie-breaks, same score.
    assert np.abs(n["uv"][0] - j["uv"][0]).max() <= 2.0
    assert abs(n["score"][0] - j["score"][0]) < 1e-4
    # Every valid candidate of one implementation has a twin within 1 mm in the other (but for
    # at most two, where a threshold tie decided differently), with the same approach normal.
    pn, pj = n["position"][nv], j["position"][jv]
    dist = np.linalg.norm(pn[:, None] - pj[None], axis=-1)
    assert np.sum(dist.min(axis=1) > 1e-3) <= 2 and np.sum(dist.min(axis=0) > 1e-3) <= 2
    twin = dist.argmin(axis=1)
    close = dist.min(axis=1) <= 1e-3
    cos = np.sum(n["normal"][nv][close] * j["normal"][jv][twin[close]], axis=-1)
    assert np.all(cos > math.cos(math.radians(1.0)))
    np.testing.assert_allclose(np.linalg.norm(n["normal"][nv], axis=-1), 1.0, atol=1e-5)


def test_distance_transform_and_resize_agree():
    """Odd sizes exercise the coarse-grid padding and the bilinear upsampling (f = 1, 3 and 4)."""
    rng = np.random.default_rng(0)
    fn = jax.jit(ks.distance_to_outside)
    for shape in ((90, 100), (333, 517), (481, 170), (7, 400)):
        inside = rng.random(shape) > 0.002
        inside[shape[0] // 3:shape[0] // 2, shape[1] // 4:shape[1] // 3] = False
        ref = np.asarray(fn(jnp.asarray(inside)))
        np.testing.assert_allclose(ns.distance_to_outside(inside), ref, rtol=1e-5, atol=1e-4, err_msg=str(shape))


def test_inpaint_and_local_maxima_agree():
    rng = np.random.default_rng(1)
    depth = (0.5 + 0.01 * rng.random((37, 53))).astype(np.float32)
    depth[5:20, 10:40] = 0.0                              # a big hole
    depth[rng.random(depth.shape) < 0.05] = np.nan        # scattered dropouts
    np.testing.assert_allclose(ns.inpaint(depth), np.asarray(kd.inpaint(jnp.asarray(depth))), atol=1e-6)
    score = np.round(rng.random((40, 60)), 1).astype(np.float32)   # many ties
    np.testing.assert_array_equal(ns.local_maxima(score, 5), np.asarray(ks.local_maxima(jnp.asarray(score), 5)))


def test_bad_input_names_the_argument():
    depth = np.full((20, 30), 0.5, np.float32)
    with pytest.raises(ValueError, match="mask"):
        ns.suction_image_numpy(depth, [500.0, 500.0, 15.0, 10.0], np.ones((20, 31), bool), max_candidates=64)
    with pytest.raises(ValueError, match="intrinsics"):
        ns.suction_image_numpy(depth, [500.0, 500.0], np.ones((20, 30), bool), max_candidates=64)


def test_bench_smoke(tmp_path, capsys):
    import gzip
    import json

    from mjxgrasp import cli
    from mjxgrasp.bench import suction as bench

    lines = []
    rows = bench.run(quick=True, batch_sizes=(1, 2), out=lines.append, profile=tmp_path / "profile")
    for config in ("batch1", "batch1-no-ray", "batch2"):             # one trace per JAX configuration
        (trace,) = (tmp_path / "profile" / config).rglob("perfetto_trace.json.gz")
        assert json.load(gzip.open(trace))["traceEvents"]
    assert cli.main(["bench", "render", "--profile", str(tmp_path), "--quick"]) == 2
    assert cli.main(["bench", "suction", "--max-batch", "8", "--quick"]) == 2
    err = capsys.readouterr().err
    assert "--profile: only for 'bench suction', given for 'bench render'" in err
    assert "--max-batch: only for 'bench scenes' and 'bench rollout', given for 'bench suction'" in err
    assert {(r["backend"], r["batch"], r["ray_check"]) for r in rows} == {
        ("numpy", 1, True), ("jax", 1, True), ("jax", 1, False), ("jax", 2, True)}
    for r in rows:
        for key in ("ms_per_image", "images_per_s", "speedup_vs_numpy"):
            assert math.isfinite(r[key]) and r[key] > 0, (key, r)
        assert isinstance(r["device"], str) and r["device"]
    assert any("ms/image" in line for line in lines)


def test_bench_imports_without_mujoco_or_rerun():
    code = ("import sys; sys.modules['mujoco'] = None; sys.modules['rerun'] = None; "
            "import mjxgrasp.bench.suction as b; assert callable(b.run)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
