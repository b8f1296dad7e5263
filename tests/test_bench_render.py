"""``mjxgrasp bench render``: smoke run, the batch of scene states, and JAX and MuJoCo depth of its frames agree."""

from __future__ import annotations

import math
import subprocess
import sys

import jax
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from mjxgrasp.bench import render as bench  # noqa: E402
from mjxgrasp.world.render import render_depth_mujoco  # noqa: E402
from mjxgrasp.world.render import RENDER_GROUPS  # noqa: E402


def _check_rows(rows, width, height):
    for r in rows:
        for key in ("ms_per_frame", "frames_per_s", "speedup_vs_mujoco"):
            assert math.isfinite(r[key]) and r[key] > 0, (key, r)
        assert isinstance(r["device"], str) and r["device"]
        assert (r["width"], r["height"]) == (width, height)
        assert r["repeats"] >= 1 and r["compile_s"] >= 0
    assert rows[0]["backend"] == "mujoco" and rows[0]["speedup_vs_mujoco"] == 1.0


def _warp_rows_expected() -> bool:
    from mjxgrasp.trials.mjx_engine import warp_unavailable

    return warp_unavailable() is None


def test_bench_render_smoke():
    lines = []
    rows = bench.run(quick=True, out=lines.append)
    warp = [("warp", 1), ("warp", 4)] if _warp_rows_expected() else []
    assert [(r["backend"], r["batch"]) for r in rows] == [("mujoco", 1)] * 2 + [("jax", 1), ("jax", 4)] + warp
    assert "cores" in rows[0]["note"] and "on 1 thread," in rows[1]["note"]
    _check_rows(rows, 160, 120)
    assert all(r["repeats"] == 1 for r in rows)
    assert any("ms/frame" in line for line in lines) and any("mujoco" in line for line in lines)


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the batch cap applies to a CPU-only JAX")
def test_default_big_batch_capped_on_cpu_only(monkeypatch):
    monkeypatch.setattr(bench, "DEFAULT_BATCH_SIZES", (1, 3))
    monkeypatch.setattr(bench, "CPU_BATCH_CAP", 2)
    rows = bench.run(repeats=1, out=None)                      # full 640x480 frame
    _check_rows(rows, 640, 480)
    big = [r for r in rows if r["backend"] == "jax"][-1]
    assert (big["batch"], big["requested_batch"]) == (2, 3) and "capped" in big["note"]
    rows = bench.run(batch_sizes=(3,), repeats=1, quick=True, out=None)   # explicit sizes: no cap
    assert [(r["batch"], "capped" in r["note"]) for r in rows[2:]] == [(3, False)] * (len(rows) - 2)


def test_jittered_poses_are_a_seeded_batch_near_the_settled_state():
    scene = bench.benchmark_scene()
    poses = bench.jittered_poses(scene.poses, 8, seed=0)
    assert poses.shape == (8, *scene.poses.shape)
    np.testing.assert_array_equal(poses[0], scene.poses)
    np.testing.assert_array_equal(poses, bench.jittered_poses(scene.poses, 8, seed=0))
    shift = np.abs(poses[1:, :, :3] - scene.poses[:, :3])
    assert shift.max() <= bench.JITTER_M + 1e-12 and shift.max() > 0.5 * bench.JITTER_M
    np.testing.assert_allclose(np.linalg.norm(poses[..., 3:], axis=-1), 1.0, atol=1e-12)
    cos_half = np.abs(np.sum(poses[1:, :, 3:] * scene.poses[:, 3:], -1))   # angle between orientations
    angle = np.degrees(2 * np.arccos(np.clip(cos_half, -1, 1)))
    assert angle.max() <= bench.JITTER_DEG + 1e-6 and angle.max() > 0.5 * bench.JITTER_DEG


def test_jax_and_mujoco_depth_of_benchmark_frames_agree():
    scene = bench.benchmark_scene()
    camera = scene.default_camera()                            # the benchmark's 640x480 overhead view
    poses = bench.jittered_poses(scene.poses, 2, seed=0)       # the settled frame and a jittered one
    depth, geom = map(np.asarray, bench.render_jax(scene, camera, bench.device_inputs(camera, poses)))
    assert depth.shape == (2, 480, 640) and geom.shape == (2, 480, 640)
    model, _ = scene.render_model
    assert model.nq == poses[0].size
    for i in range(2):
        data = mujoco.MjData(model)
        data.qpos[:] = poses[i].reshape(-1)
        mujoco.mj_kinematics(model, data)
        d_mj, g_mj = render_depth_mujoco(model, data, camera, RENDER_GROUPS)
        hit_mj, hit_jax = d_mj > 0, depth[i] > 0
        both = hit_mj & hit_jax
        assert both.mean() > 0.9
        same = both & (g_mj == geom[i])                       # silhouette pixels may graze another geom
        assert np.abs(d_mj - depth[i])[same].max() < 1e-4     # 0.1 mm
        assert np.mean(hit_mj != hit_jax) < 1e-3
        assert np.mean(g_mj == geom[i]) > 0.99
    assert np.abs(depth[1] - depth[0]).max() > 1e-3            # the jittered state is another frame


def test_bench_render_imports_without_rerun():
    code = ("import sys; sys.modules['rerun'] = None; "
            "import mjxgrasp.bench.render as b; assert callable(b.run)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_unknown_scene_and_scene_for_other_benchmarks_are_refused(capsys):
    with pytest.raises(ValueError, match=r"^scene: expected one of \['packaged_food', 'ycb'\], got 'kitchen'"):
        bench.run(quick=True, scene="kitchen", out=None)
    with pytest.raises(ValueError, match=r"^scene: expected one of"):
        bench.benchmark_scene("kitchen")
    from mjxgrasp import cli

    assert cli.main(["bench", "suction", "--scene", "ycb", "--quick"]) == 2
    assert "--scene: only for 'bench render', given for 'bench suction'" in capsys.readouterr().err


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the mesh guard applies to a CPU-only JAX")
def test_heavy_mesh_scenes_skip_the_jax_rows_on_a_cpu_unless_asked(monkeypatch):
    monkeypatch.setattr(bench, "CPU_TESTS_PER_FRAME", -1.0)                # every scene counts as heavy
    lines = []
    warp = ["warp"] if _warp_rows_expected() else []                     # a BVH: no guard
    rows = bench.run(quick=True, out=lines.append)
    assert [r["backend"] for r in rows] == ["mujoco"] * 2 + warp * 2
    assert any("not run on a CPU-only JAX" in x for x in lines)
    rows = bench.run(batch_sizes=(1,), quick=True, out=None)            # explicit sizes run it
    assert [r["backend"] for r in rows] == ["mujoco"] * 2 + ["jax"] + warp


def test_renderers_pick_the_rows_and_bad_ones_are_named(capsys):
    rows = bench.run(quick=True, renderers=("jax",), out=None)
    assert [r["backend"] for r in rows] == ["mujoco", "mujoco", "jax", "jax"]
    with pytest.raises(ValueError, match=r"^renderers: expected some of \['jax', 'warp'\], got \['opengl'\]"):
        bench.run(quick=True, renderers=("opengl",), out=None)
    with pytest.raises(ValueError, match=r"^renderers: expected some of"):
        bench.run(quick=True, renderers=(), out=None)
    from mjxgrasp import cli

    assert cli.main(["bench", "suction", "--impls", "jax", "--quick"]) == 2
    assert "--impls: only for 'bench rollout' and 'bench render', given for 'bench suction'" in capsys.readouterr().err
    if _warp_rows_expected():
        assert cli.main(["bench", "render", "--impls", "warp", "--quick"]) == 0
        out = capsys.readouterr().out
        assert "warp " in out and "jax    batch" not in out
