"""Bad input on the depth-image / suction path fails at once with a ValueError naming the argument.

Units of depth, geometry that cannot be (images smaller than the windows, principal points off
the image), unbounded neighbourhoods and batches, and unreadable files. Every refusal happens
before the suction kernel is compiled: the tests check that its compile cache does not grow.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

import mjxgrasp as mg
from mjxgrasp import cli, io
from mjxgrasp.candidates import suction as cs
from mjxgrasp.kernels import suction as ks
from mjxgrasp.world import synthetic as sy

from conftest import TABLE

CAM = dict(fx=400.0, fy=400.0, cx=159.5, cy=119.5, width=320, height=240)


@pytest.fixture
def no_compile():
    """Fails the test if the suction kernel compiled anything while it ran."""
    before = ks.suction_batch._cache_size()
    yield
    assert ks.suction_batch._cache_size() == before, "the bad input reached the kernel"


def _crop(frame: mg.DepthFrame, side: int) -> mg.DepthFrame:
    """The central ``side`` x ``side`` pixels, with the camera's principal point moved with the crop."""
    c = frame.camera
    v0, u0 = (c.height - side) // 2, (c.width - side) // 2
    cam = mg.Camera(c.fx, c.fy, c.cx - u0, c.cy - v0, side, side, c.pose)
    return mg.DepthFrame(frame.depth[v0:v0 + side, u0:u0 + side], cam)


def _save_png(path, depth_m: np.ndarray, units_per_metre: float = 1000.0):
    Image.fromarray(np.round(depth_m * units_per_metre).astype(np.uint16)).save(path)
    return path


# 1. units and plausibility of depth -----------------------------------------------------------------

@pytest.mark.parametrize("factor, hint", [
    (1000.0, r"x0\.001 = 0\.\d+ m: millimetres\?\); multiply it by 0\.001"),   # millimetres given as metres
    (1e6, r"x1e-06 = 0\.\d+ m: micrometres\?\); multiply it by 1e-06"),
    (0.001, r"x1000 = 0\.\d+ m: kilometres\?\); multiply it by 1000"),     # a depth scale 1000x too small
    (60.0, "no power of 1000 brings it into range"),     # 23-27 m: too far, and no unit fits
    (0.06, "no power of 1000 brings it into range"),     # 23-27 mm: closer than any sensor
])
def test_depth_in_other_units_than_metres_is_refused(box_scene, factor, hint):
    frame, _ = box_scene
    expected = r"^depth: expected metres, a median valid depth within 0\.05\.\.20 m"
    with pytest.raises(ValueError, match=rf"{expected}.*{hint}"):
        mg.DepthFrame(frame.depth * factor, frame.camera)


def test_missing_and_stray_pixels_do_not_move_the_bounds(box_scene):
    """The median of the valid pixels decides: zeros, NaN and a few far returns are ignored."""
    frame, _ = box_scene
    d = frame.depth.copy()
    d[:, :100] = 0.0
    d[:10] = np.nan
    d[-5:] = 300.0                                       # stray far returns, 2% of the pixels
    assert mg.DepthFrame(d, frame.camera).observed.sum() > 0
    with pytest.raises(ValueError, match="^depth: expected"):
        mg.DepthFrame(np.where(d > 0, d * 1000, d), frame.camera)


@pytest.mark.parametrize("save, scale, suggested", [
    ("png", 1.0, "0.001"),       # 16-bit millimetres read as metres
    ("png", 1e-6, "0.001"),      # a scale 1000x too small
    ("png", 1e-4, None),         # 10x too small: 0.045 m, no power of 1000 fits, no suggestion
    ("npy_mm", None, "0.001"),   # a float array holding millimetres (600.0)
    ("npy_mm", 1.0, "0.001"),
    ("npy_int_um", None, "1e-06"),   # integer micrometres with the default millimetre scale
])
def test_load_depth_suggests_the_depth_scale(tmp_path, box_scene, save, scale, suggested):
    frame, _ = box_scene
    if save == "png":
        path = _save_png(tmp_path / "d.png", frame.depth)
    elif save == "npy_mm":
        path = tmp_path / "d.npy"
        np.save(path, frame.depth * 1000.0)
    else:
        path = tmp_path / "d.npy"
        np.save(path, np.round(frame.depth * 1e6).astype(np.int32))
    with pytest.raises(ValueError, match=r"^depth_scale: expected metres per unit of '.*d\.(png|npy)'") as err:
        io.load_depth(path, scale)
    if suggested is None:
        assert "pass depth_scale" not in str(err.value) and "no power of 1000" in str(err.value)
    else:
        assert f"pass depth_scale={suggested} (CLI: --depth-scale)" in str(err.value)
        assert np.isclose(np.median(io.load_depth(path, float(suggested))[frame.observed]),
                          np.median(frame.depth[frame.observed]), rtol=2e-3)   # and the suggestion works


def test_cli_reports_the_depth_scale_in_one_line(tmp_path, box_scene, capsys, no_compile):
    frame, _ = box_scene
    png = _save_png(tmp_path / "depth.png", frame.depth)
    (tmp_path / "camera.json").write_text(json.dumps(frame.camera.to_dict()))
    status = cli.main(["suction", str(png), "--camera", str(tmp_path / "camera.json"), "--depth-scale", "1"])
    err = capsys.readouterr().err
    assert status == 2 and "depth_scale: expected" in err and "pass depth_scale=0.001" in err
    assert len(err.strip().splitlines()) == 1


def test_good_depth_still_loads(tmp_path, box_scene):
    """Millimetre PNGs with the default scale, 0.1 mm PNGs with theirs, metre .npy: the same frame."""
    frame, _ = box_scene
    (tmp_path / "camera.json").write_text(json.dumps(frame.camera.to_dict()))
    np.save(tmp_path / "d.npy", frame.depth)
    for path, scale in [(_save_png(tmp_path / "mm.png", frame.depth), None),
                        (_save_png(tmp_path / "tenth.png", frame.depth, 10000.0), 1e-4),
                        (tmp_path / "d.npy", None)]:
        loaded = io.load_frame(path, tmp_path / "camera.json", scale)
        np.testing.assert_allclose(loaded.depth, frame.depth, atol=6e-4)
        assert loaded.camera == frame.camera


@pytest.mark.parametrize("height", [0.15, 0.3, 1.0, 3.0])
def test_synthetic_frames_pass(height):
    """Rendered frames of the built-in scenes, camera 0.15-3 m above a table, with 0 = missing."""
    frame, _ = sy.render(sy.overhead_camera(height, 160, 120, 200.0),
                         [TABLE, sy.Primitive("box", (0.0, 0.0, 0.03), (0.05, 0.04, 0.03))])
    noisy = sy.add_noise(frame, 0.001, 0.05)
    assert noisy.observed.any() and np.median(noisy.depth[noisy.observed]) <= height


def test_packaged_food_depth_scene_passes():
    frame, seg = sy.packaged_food_depth_scene()
    assert frame.observed.mean() > 0.9 and (seg >= 0).any()


# 2. geometry that cannot be --------------------------------------------------------------------------

@pytest.mark.parametrize("change, name", [
    (dict(cx=-320.5), "cx"), (dict(cx=640.5), "cx"), (dict(cx=1e4), "cx"), (dict(cy=480.5), "cy"),
    (dict(cy=-241.0), "cy"), (dict(cx=1280.0, cy=720.0), "cx"),     # intrinsics of a 4x larger image
])
def test_principal_point_far_off_the_image_is_refused(change, name):
    with pytest.raises(ValueError, match=rf"^{name}: expected a principal point near the image"):
        mg.Camera(**{**CAM, **change})
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        mg.Camera.from_dict({**CAM, **change})


@pytest.mark.parametrize("change, name", [(dict(cx=-0.6), "cx"), (dict(cx=320.0), "cx"), (dict(cy=-120.0), "cy"),
                                          (dict(cy=479.0), "cy")])
def test_principal_point_off_but_near_the_image_warns(change, name):
    """A crop that leaves out the optical axis: kept, with a warning naming the coordinate."""
    with pytest.warns(UserWarning, match=rf"^{name}: the principal point .* lies off the"):
        cam = mg.Camera(**{**CAM, **change})
    assert getattr(cam, name) == change[name]


@pytest.mark.parametrize("cx, cy", [(-0.5, -0.5), (319.5, 239.5), (160.0, 120.0), (0.0, 239.0)])
def test_principal_point_on_the_image_passes(cx, cy):
    cam = mg.Camera(**{**CAM, "cx": cx, "cy": cy})
    assert (cam.cx, cam.cy) == (cx, cy)


@pytest.mark.parametrize("side, settings, name", [
    (1, {}, "A"),                                         # 1x1: one "valid" grasp before
    (2, dict(A=3, normal_window=3), "A"),
    (4, dict(A=3, ray_check=False), "normal_window"),     # the default 7x7 plane fit
    (12, dict(A=13, ray_check=False), "A"),
    (12, {}, "cup"),                                      # a 20 mm cup spans 20 px at 0.39 m: never seals
    (16, dict(cup=mg.SuctionCup(diameter=0.04)), "cup"),
])
def test_image_smaller_than_the_windows_is_refused(box_scene, side, settings, name, no_compile):
    frame = _crop(box_scene[0], side)
    with pytest.raises(ValueError, match=rf"^{name}: expected a (window|cup) .*fits in the {side}x{side} image"):
        mg.suction_grasps(frame, **settings)


# 3. neighbourhood and batch bounds -------------------------------------------------------------------

@pytest.mark.parametrize("A", [33, 301, 10_001])
def test_neighbourhood_above_the_cap_is_refused(box_scene, A, no_compile):
    with pytest.raises(ValueError, match=rf"^A: expected an odd integer <= {cs.MAX_A}"):
        mg.suction_grasps(box_scene[0], A=A)


def test_neighbourhood_larger_than_the_image_is_refused(no_compile):
    """A = 301 on a 160x120 image once compiled for over 400 s; now it fails before tracing."""
    frame, _ = sy.render(sy.overhead_camera(0.45, 160, 120, 200.0), [TABLE])
    small = _crop(frame, 24)
    with pytest.raises(ValueError, match=r"^A: expected a window that fits in the 24x24 image, <= min\(H, W\) = 24"):
        mg.detect_suction(small, A=25, ray_check=False)


def test_candidates_beyond_the_memory_budget_are_refused(box_scene, no_compile):
    """10^6 candidates would need a 10^6 x 10^6 pruning matrix (terabytes)."""
    with pytest.raises(ValueError, match=r"^max_candidates: expected settings whose suction kernel fits in"):
        mg.suction_grasps(box_scene[0], max_candidates=1_000_000)


def test_batch_beyond_the_memory_budget_is_refused(box_scene, no_compile):
    frame, _ = box_scene
    with pytest.raises(ValueError, match=r"^frames: expected at most \d+ frames of 320x240 per call.*split the batch"):
        mg.detect_suction_batch([frame] * 1_000_000)


def test_batch_bound_follows_the_budget(box_scene, monkeypatch, no_compile):
    """With a budget of three frames, four are refused and the message says three."""
    frame, _ = box_scene
    per_frame = sum(cs.kernel_bytes(frame.depth.shape, 5, 256).values())
    monkeypatch.setattr(cs, "memory_budget", lambda: (3 * per_frame, "a test budget"))
    with pytest.raises(ValueError, match=r"^frames: expected at most 3 frames of 320x240 .*test budget.*got 4 frames"):
        mg.detect_suction_batch([frame] * 4)


def test_memory_estimate_scales_with_the_kernel():
    one = cs.kernel_bytes((240, 320), 5, 256)
    assert cs.kernel_bytes((480, 640), 5, 256)["frames"] == 4 * one["frames"]
    assert cs.kernel_bytes((240, 320), 15, 256)["A"] == pytest.approx(9 * one["A"], rel=0.02)
    assert cs.kernel_bytes((240, 320), 5, 512)["max_candidates"] == 4 * one["max_candidates"]
    budget, where = cs.memory_budget()
    assert budget > 2 ** 28 and "of" in where


# 4. files and camera JSON ----------------------------------------------------------------------------

def test_directories_are_not_files(tmp_path, capsys):
    with pytest.raises(ValueError, match=r"^camera: expected an existing JSON file, got '.*' \(a directory\)"):
        io.load_camera(tmp_path)
    with pytest.raises(ValueError, match=r"^depth: expected an existing .npy or .png file, got '.*' \(a directory\)"):
        io.load_depth(tmp_path)
    np.save(tmp_path / "d.npy", np.full((240, 320), 0.5, np.float32))
    assert cli.main(["suction", str(tmp_path / "d.npy"), "--camera", str(tmp_path)]) == 2
    assert "camera: expected an existing JSON file" in capsys.readouterr().err


def _png_bytes(tmp_path) -> bytes:
    return _save_png(tmp_path / "good.png", np.full((24, 32), 0.6)).read_bytes()


@pytest.mark.parametrize("corrupt", [
    lambda b: b"not a png at all",
    lambda b: b"",
    lambda b: b[:len(b) // 2],                                     # truncated
    lambda b: b[:8],                                               # signature only
    lambda b: b[:60] + bytes([b[60] ^ 0xFF]) + b[61:],             # a flipped byte in the pixel data
    lambda b: b[:20] + bytes([b[20] ^ 0xFF]) + b[21:],             # a flipped byte in the header
])
def test_corrupt_png_names_the_file(tmp_path, corrupt):
    path = tmp_path / "depth.png"
    path.write_bytes(corrupt(_png_bytes(tmp_path)))
    with pytest.raises(ValueError, match=r"^depth: expected a readable 16-bit PNG file, got '.*depth\.png'"):
        io.load_depth(path)


@pytest.mark.parametrize("corrupt", [
    lambda b: b"not an npy file",
    lambda b: b"",
    lambda b: b[:len(b) // 2],                                     # truncated data
    lambda b: b[:128],                                             # header only
    lambda b: b"\x93NUMPX" + b[6:],                                # bad magic
])
def test_corrupt_npy_names_the_file(tmp_path, corrupt):
    good = tmp_path / "good.npy"
    np.save(good, np.full((24, 32), 0.6, np.float32))
    path = tmp_path / "depth.npy"
    path.write_bytes(corrupt(good.read_bytes()))
    with pytest.raises(ValueError, match=r"^depth: expected a readable .npy file of numbers, got '.*depth\.npy'"):
        io.load_depth(path)


def test_pickled_npy_is_refused(tmp_path):
    np.save(tmp_path / "obj.npy", np.array([[0.5, "x"]], object), allow_pickle=True)
    with pytest.raises(ValueError, match="^depth: expected a readable .npy file"):
        io.load_depth(tmp_path / "obj.npy")


@pytest.mark.parametrize("pose", [
    [[1, 0, 0, 0], [0, 1, 0]],                                     # ragged
    [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, [0, 1], 1]],  # ragged deeper down
    [[1, 0, 0], [0, 1, 0], [0, 0, 1]],                             # 3x3
    "identity",
    [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, "1"]],    # a string entry
    [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, None]],
    {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]},
])
def test_bad_pose_in_camera_json_names_the_key(tmp_path, pose):
    path = tmp_path / "camera.json"
    path.write_text(json.dumps({**CAM, "pose": pose}))
    with pytest.raises(ValueError, match="^pose: expected"):
        io.load_camera(path)


@pytest.mark.parametrize("key, value", [
    ("fx", "400"), ("fy", "400.0"), ("cx", "159.5"), ("cy", "center"), ("width", "320"), ("height", "240"),
    ("fx", None), ("width", [320]), ("cy", True),
])
def test_strings_in_camera_json_name_the_key(tmp_path, key, value):
    path = tmp_path / "camera.json"
    path.write_text(json.dumps({**CAM, key: value}))
    with pytest.raises(ValueError, match=rf"^{key}: expected"):
        io.load_camera(path)


def test_unreadable_camera_json_names_the_file(tmp_path):
    path = tmp_path / "camera.json"
    path.write_bytes(b"\xff\xfe\x00{binary")
    with pytest.raises(ValueError, match=r"^camera: expected (a readable JSON file|valid JSON), got '.*camera\.json'"):
        io.load_camera(path)
    path.write_text(json.dumps([CAM]))
    with pytest.raises(ValueError, match="^camera: expected a JSON object"):
        io.load_camera(path)
