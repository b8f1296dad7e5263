"""Depth kernels: inpainting (against OpenCV's Telea), back-projection, normals, support plane."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.world import synthetic as sy
from mjxgrasp.kernels import depth as kd

from conftest import test_camera


def _holes(shape, seed, n=12, size=(3, 12)):
    rng = np.random.default_rng(seed)
    hole = np.zeros(shape, bool)
    for _ in range(n):
        h, w = rng.integers(*size, 2)
        r, c = rng.integers(0, shape[0] - h), rng.integers(0, shape[1] - w)
        hole[r:r + h, c:c + w] = True
    return hole


@pytest.fixture(scope="module")
def smooth_depth():
    """Depth of a tilted camera looking at a sphere on a table: smooth patches and edges."""
    cam = test_camera().with_pose(sy.look_at((0.15, -0.2, 0.4), (0, 0, 0)))
    frame, _ = sy.render(cam, [sy.Primitive("box", (0, 0, -0.01), (0.5, 0.5, 0.01)),
                               sy.Primitive("sphere", (0.0, 0.0, 0.05), (0.05,))])
    return frame.depth


def test_inpainting_error_is_comparable_to_telea(smooth_depth):
    cv2 = pytest.importorskip("cv2")
    hole = _holes(smooth_depth.shape, seed=0)
    holed = np.where(hole, 0.0, smooth_depth).astype(np.float32)
    ours = np.asarray(kd.inpaint(jnp.asarray(holed)))
    # Telea on 16-bit depth scaled to the full range (the float32 path of cv2.inpaint is not usable)
    units = 65000.0 / float(smooth_depth.max())
    telea = cv2.inpaint(np.round(holed * units).astype(np.uint16), hole.astype(np.uint8), 3,
                        cv2.INPAINT_TELEA).astype(np.float32) / units
    err_ours = np.abs(ours - smooth_depth)[hole]
    err_telea = np.abs(telea - smooth_depth)[hole]
    print(f"\ninpainting MAE over {hole.sum()} hole pixels: ours {1e3 * err_ours.mean():.3f} mm, "
          f"Telea {1e3 * err_telea.mean():.3f} mm; p95 ours {1e3 * np.percentile(err_ours, 95):.3f} mm, "
          f"Telea {1e3 * np.percentile(err_telea, 95):.3f} mm")
    assert np.all(np.isfinite(ours)) and np.all(ours > 0)
    np.testing.assert_array_equal(ours[~hole], holed[~hole])
    assert err_ours.mean() <= max(1.5 * err_telea.mean(), 2e-4)


def test_inpainting_fills_nan_and_is_harmonic_on_a_plane():
    """A hole in a linear ramp is filled with the ramp (harmonic functions reproduce planes)."""
    v, u = np.mgrid[0:60, 0:80]
    ramp = (0.5 + 0.001 * u + 0.0005 * v).astype(np.float32)
    holed = ramp.copy()
    holed[20:26, 30:36] = np.nan
    filled = np.asarray(kd.inpaint(jnp.asarray(holed), smoothing_iterations=400))
    np.testing.assert_allclose(filled, ramp, atol=2e-5)


def test_backproject_and_project_are_inverse():
    k = jnp.array([400.0, 410.0, 160.0, 120.0])
    depth = jnp.full((240, 320), 0.5).at[10, 20].set(0.7)
    pts = kd.backproject(depth, k)
    uv, z = kd.project(pts, k)
    u, v = kd.pixel_grid(240, 320)
    np.testing.assert_allclose(np.asarray(uv[..., 0]), np.asarray(u), atol=1e-3)
    np.testing.assert_allclose(np.asarray(uv[..., 1]), np.asarray(v), atol=1e-3)
    np.testing.assert_allclose(np.asarray(z), np.asarray(depth))


def test_normals_of_a_noisy_tilted_plane_are_within_a_few_degrees():
    """1 mm noise at 0.6 m, the D435-like camera: per-pixel normals stay within ~6 degrees."""
    cam = sy.overhead_camera(0.6, 320, 240, 307.5).with_pose(sy.look_at((0.2, 0.0, 0.55), (0, 0, 0)))
    frame, _ = sy.render(cam, [sy.Primitive("box", (0, 0, -0.01), (1.0, 1.0, 0.01))])
    noisy = sy.add_noise(frame, 0.001, seed=3)
    n, _ = kd.normals_from_depth(kd.inpaint(jnp.asarray(noisy.depth)), jnp.asarray(cam.intrinsics), 7)
    truth = np.array([0, 0, 1.0]) @ cam.pose[:3, :3]          # table normal in the camera frame
    cos = np.asarray(n)[10:-10, 10:-10] @ truth
    angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    assert np.median(angle) < 4.0 and np.percentile(angle, 95) < 8.0
    assert np.all(np.asarray(n)[..., 2] < 0)                     # facing the camera


def test_support_plane_is_the_table(box_scene):
    frame, seg = box_scene
    bare = mg.DepthFrame(sy.add_noise(frame, 0.001, 0.01, seed=0).depth, frame.camera)
    plane = mg.fit_support_plane(bare)
    np.testing.assert_allclose(plane.normal, [0, 0, -1], atol=0.01)       # camera looks straight down
    assert abs(plane.offset - 0.45) < 0.002
    masked = mg.remove_support(bare)
    agree = np.mean(masked.mask[bare.observed] == (seg >= 0)[bare.observed])
    assert agree > 0.99


def test_support_plane_from_an_oblique_camera():
    cam = test_camera().with_pose(sy.look_at((0.25, 0.1, 0.35), (0, 0, 0)))
    frame, seg = sy.render(cam, [sy.Primitive("box", (0, 0, -0.01), (0.6, 0.6, 0.01), support=True),
                                 sy.Primitive("box", (0, 0, 0.03), (0.05, 0.04, 0.03))])
    plane = mg.fit_support_plane(frame)
    world_normal = cam.pose[:3, :3] @ plane.normal
    np.testing.assert_allclose(world_normal, [0, 0, 1], atol=0.01)
    assert abs(plane.offset - 0.35) < 0.002                    # camera height above the table
    assert np.mean(mg.remove_support(frame).mask[frame.observed] == (seg >= 0)[frame.observed]) > 0.99


def test_support_threshold_must_be_positive(box_scene):
    with pytest.raises(ValueError, match="^threshold: expected"):
        mg.fit_support_plane(box_scene[0], threshold=0)
