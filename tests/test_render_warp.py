"""MuJoCo Warp's batch renderer (mjxgrasp.world.render_warp) against MuJoCo C rays, pixel by pixel."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.world import render
from mjxgrasp.world.scene import camera_profile, look_at

pytest.importorskip("warp")

from mjxgrasp.world.render_warp import WarpDepthRenderer, camera_mjcf_frame  # noqa: E402

#: Pixels whose ray grazes an edge may hit the neighbouring surface in one engine and not in the
#: other (float32 against float64 ray tests): at most this share of a frame.
EDGE_SHARE = 0.001


@pytest.fixture(scope="module")
def food():
    return mg.Scene.packaged_food(n_objects=6, seed=3)


def _states(scene, n: int) -> np.ndarray:
    """The settled poses, then n - 1 states with every object moved by up to 1 cm (seeded)."""
    rng = np.random.default_rng(0)
    poses = np.repeat(scene.poses[None], n, axis=0)
    poses[1:, :, :2] += rng.uniform(-0.01, 0.01, (n - 1, len(scene.objects), 2))
    return poses


def _mujoco_frames(scene, camera, poses):
    model = scene.model()
    data = mujoco.MjData(model)
    frames = []
    for state in poses:
        data.qpos[:] = state.reshape(-1)
        mujoco.mj_forward(model, data)
        frames.append(render.render_depth_mujoco(model, data, camera, render.RENDER_GROUPS))
    return frames


def _assert_same_frames(warp_frames, mujoco_frames):
    depth, geom = warp_frames
    for b, (ref_depth, ref_geom) in enumerate(mujoco_frames):
        same = geom[b] == ref_geom
        assert 1 - same.mean() <= EDGE_SHARE, f"state {b}: {(~same).sum()} pixels see another geom"
        hit = same & (ref_geom >= 0)
        assert hit.mean() > 0.5
        assert np.abs(depth[b] - ref_depth)[hit].max() < 2e-4
        assert np.all(depth[b][ref_geom < 0][same[ref_geom < 0]] == 0)


@pytest.fixture(scope="module")
def overhead(food):
    camera = food.cameras("test")["overhead"]
    return camera, WarpDepthRenderer(food, camera, batch=3)


def test_frames_match_mujoco_rays_on_the_food_scene(food, overhead):
    camera, renderer = overhead
    poses = _states(food, 3)
    _assert_same_frames(renderer.render(poses), _mujoco_frames(food, camera, poses))


def test_off_centre_principal_point_and_angled_view(food):
    """An angled camera whose principal point is 7 px right of and 4 px above the image centre:
    the sign conventions between the pinhole (y down, +z ahead) and MuJoCo (y up, -z ahead)."""
    angled = food.cameras("test")["angled"]
    camera = mg.Camera(angled.fx, angled.fy * 1.1, angled.cx + 7, angled.cy - 4, angled.width, angled.height,
                       angled.pose)
    poses = _states(food, 2)
    renderer = WarpDepthRenderer(food, camera, batch=2)
    _assert_same_frames(renderer.render(poses), _mujoco_frames(food, camera, poses))


def test_box_top_at_its_known_depth():
    box = mg.Object.box((0.04, 0.03, 0.02), name="box")
    scene = mg.Scene((box,), "table", np.array([[0.02, -0.01, 0.02, 1, 0, 0, 0]], float))
    w, h, f = camera_profile("test")
    camera = mg.Camera(f, f, (w - 1) / 2, (h - 1) / 2, w, h, look_at((0.02, -0.01, 0.5), (0.02, -0.01, 0.0)))
    depth, geom = WarpDepthRenderer(scene, camera, batch=1).render(scene.poses[None])
    np.testing.assert_allclose(depth[0, 59:61, 79:81], 0.5 - 0.04, atol=1e-5)   # the box is 4 cm tall
    assert scene.model().geom(int(geom[0, 60, 80])).name == "object0_geom"


def test_camera_frame_conversion():
    w, h, f = camera_profile("test")
    camera = mg.Camera(f, f, (w - 1) / 2 + 3, (h - 1) / 2, w, h, look_at((0, 0, 1), (0, 0, 0)))
    pos, quat, principal = camera_mjcf_frame(camera)
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, quat)
    np.testing.assert_allclose(rotation.reshape(3, 3)[:, 2], [0, 0, 1], atol=1e-12)   # MuJoCo's -z looks down
    np.testing.assert_allclose(pos, [0, 0, 1])
    np.testing.assert_allclose(principal, [-3, 0])


def test_bad_inputs_name_the_argument(food, overhead):
    camera, renderer = overhead
    with pytest.raises(ValueError, match=r"^object_poses: expected shape \(3, 6, 7\)"):
        renderer.render(food.poses[None])
    with pytest.raises(ValueError, match="^batch: expected"):
        WarpDepthRenderer(food, camera, batch=0)
    with pytest.raises(ValueError, match="^camera: expected a Camera with a pose"):
        WarpDepthRenderer(food, dataclasses.replace(camera, pose=None), batch=1)
    with pytest.raises(ValueError, match=r"^scene: expected a scene without fixed objects.*\[0\] fixed"):
        WarpDepthRenderer(food.with_fixed([0]), camera, batch=1)
