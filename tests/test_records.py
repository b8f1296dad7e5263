"""Records (Camera, DepthFrame, GraspSet) and file I/O: contracts and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

import mjxgrasp as mg
from mjxgrasp import io

CAM = dict(fx=400.0, fy=400.0, cx=159.5, cy=119.5, width=320, height=240)


def _depth(value=0.5):
    return np.full((240, 320), value, np.float32)


@pytest.mark.parametrize("change, name", [
    (dict(fx=0.0), "fx"), (dict(fy=-1.0), "fy"), (dict(fx=float("nan")), "fx"), (dict(cx=float("inf")), "cx"),
    (dict(cx="160"), "cx"), (dict(width=320.5), "width"),
    (dict(width=0), "width"), (dict(height=2.5), "height"),
    (dict(pose=np.eye(3)), "pose"), (dict(pose=np.diag([1.0, 1.0, -1.0, 1.0])), "pose"),
])
def test_bad_cameras_name_the_argument(change, name):
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        mg.Camera(**{**CAM, **change})


@pytest.mark.parametrize("depth, name", [
    (np.zeros((240, 320, 1), np.float32), "depth"),          # wrong ndim
    (np.zeros((240, 320), np.uint16), "depth"),              # integer millimetres
    (np.zeros((120, 160), np.float32), "depth"),             # camera mismatch
    (np.zeros((240, 320), np.float32), "depth"),             # all missing
    (np.full((240, 320), np.nan, np.float32), "depth"),      # all NaN
    (np.full((240, 320), -0.5, np.float32), "depth"),        # negative
])
def test_bad_depth_names_the_argument(depth, name):
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        mg.DepthFrame(depth, mg.Camera(**CAM))


def test_bad_mask_names_the_argument():
    with pytest.raises(ValueError, match="^mask: expected"):
        mg.DepthFrame(_depth(), mg.Camera(**CAM), mask=np.ones((240, 320), np.uint8))


def test_depth_frame_keeps_missing_pixels_and_casts_to_float32():
    d = _depth().astype(np.float64)
    d[0, 0] = np.nan
    d[0, 1] = 0.0
    f = mg.DepthFrame(d, mg.Camera(**CAM))
    assert f.depth.dtype == np.float32 and f.observed.sum() == d.size - 2
    pts = f.points()
    assert pts.shape == (d.size - 2, 3) and np.allclose(pts[:, 2], 0.5)


def test_camera_json_round_trip_and_unknown_keys(tmp_path):
    pose = np.eye(4)
    pose[:3, 3] = [0.1, -0.2, 0.6]
    cam = mg.Camera(**CAM, pose=pose)
    assert mg.Camera.from_dict(json.loads(json.dumps(cam.to_dict()))) == cam
    assert cam != mg.Camera(**CAM, pose=np.eye(4)) and cam != mg.Camera(**CAM)
    assert mg.Camera.from_dict({**CAM, "width": 320.0}) == mg.Camera(**CAM)     # JSON floats
    with pytest.raises(ValueError, match="^camera: expected.*unknown keys \\['focal'\\]"):
        mg.Camera.from_dict({**CAM, "focal": 1})
    with pytest.raises(ValueError, match="^camera: expected.*missing \\['fy'\\]"):
        mg.Camera.from_dict({k: v for k, v in CAM.items() if k != "fy"})
    path = tmp_path / "broken.json"
    path.write_text("{fx: ")
    with pytest.raises(ValueError, match="^camera: expected valid JSON"):
        io.load_camera(path)


def test_png_millimetres_equal_npy_metres(tmp_path):
    mm = np.random.default_rng(0).integers(300, 900, (240, 320)).astype(np.uint16)
    mm[5, 5] = 0
    Image.fromarray(mm).save(tmp_path / "d.png")
    np.save(tmp_path / "d.npy", mm.astype(np.float32) / 1000)
    png = io.load_depth(tmp_path / "d.png")
    npy = io.load_depth(tmp_path / "d.npy")
    np.testing.assert_allclose(png, npy, atol=1e-7)
    np.testing.assert_allclose(io.load_depth(tmp_path / "d.png", depth_scale=0.0001), npy / 10, atol=1e-7)
    assert png[5, 5] == 0


def test_bad_depth_files_name_the_argument(tmp_path):
    with pytest.raises(ValueError, match="^depth: expected an existing"):
        io.load_depth(tmp_path / "missing.npy")
    (tmp_path / "d.txt").write_text("1")
    with pytest.raises(ValueError, match="^depth: expected a .npy"):
        io.load_depth(tmp_path / "d.txt")
    Image.fromarray(np.zeros((4, 4, 3), np.uint8)).save(tmp_path / "rgb.png")
    with pytest.raises(ValueError, match="^depth: expected a 16-bit"):
        io.load_depth(tmp_path / "rgb.png")
    np.save(tmp_path / "d.npy", np.zeros((4, 4)))
    with pytest.raises(ValueError, match="^depth_scale: expected"):
        io.load_depth(tmp_path / "d.npy", depth_scale=-1)


def test_grasp_set_contracts():
    n = 3
    approach = np.tile([0, 0, -1.0], (n, 1))
    g = mg.GraspSet(position=np.zeros((n, 3)), approach=approach, rotation=mg.frames_from_approach(approach),
                    score=np.array([0.2, 0.9, -np.inf]), uv=np.zeros((n, 2)), valid=np.array([True, True, False]))
    assert len(g) == 3 and g.n_valid == 2
    assert list(g.compact().score) == pytest.approx([0.9, 0.2])
    assert g.top(1).score[0] == pytest.approx(0.9)
    assert [r["rank"] for r in g.to_records()] == [0, 1]
    with pytest.raises(ValueError, match="^position: expected"):
        mg.GraspSet(np.zeros((n, 2)), approach, g.rotation, g.score, g.uv, g.valid)
    with pytest.raises(ValueError, match="^valid: expected"):
        mg.GraspSet(g.position, approach, g.rotation, g.score, g.uv, np.ones(n))
    with pytest.raises(ValueError, match="^frame: expected"):
        mg.GraspSet(g.position, approach, g.rotation, g.score, g.uv, g.valid, frame="robot")


def test_frames_from_approach_handles_approach_along_the_reference():
    approach = np.array([[1.0, 0, 0], [0, 0, -1.0], [0.6, 0, -0.8]])
    r = mg.frames_from_approach(approach)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-6)
    np.testing.assert_allclose(r[:, :, 2], approach, atol=1e-6)
    np.testing.assert_allclose(np.einsum("nij,nik->njk", r, r), np.tile(np.eye(3), (3, 1, 1)), atol=1e-6)
