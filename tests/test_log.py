"""mjxgrasp.log: what lands in a .rrd recording, and mjxgrasp without rerun."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.world import synthetic as sy

from mjxgrasp import log as mlog

from rrd_reading import as_array, read_recording

try:
    import rerun as rr
    from rerun.chunk import RrdReader  # noqa: F401  rerun-sdk >= 0.41
except ImportError:  # the tests of mjxgrasp without rerun still run
    rr = None

needs_rerun = pytest.mark.skipif(rr is None, reason="needs rerun-sdk >= 0.41 (rerun.chunk.RrdReader)")


@pytest.fixture(scope="module")
def scene():
    """(masked packaged-food frame, its suction detection with maps)."""
    frame, _ = sy.packaged_food_depth_scene()
    frame = mg.remove_support(frame)
    return frame, mg.detect_suction(frame)


@pytest.fixture(scope="module")
def logged(scene, tmp_path_factory):
    frame, det = scene
    path = tmp_path_factory.mktemp("rrd") / "suction.rrd"
    rec = mlog.recording("mjxgrasp_test", path)
    mlog.log_suction(rec, frame, det)
    rec.disconnect()  # finishes the file (footer / manifest)
    return read_recording(path)


@needs_rerun
def test_entities_and_component_types(logged):
    data, _ = logged
    want = {
        "/world": {"ViewCoordinates:xyz": "rerun.components.ViewCoordinates"},
        "/world/camera": {"Transform3D:translation": "rerun.components.Translation3D",
                          "Transform3D:mat3x3": "rerun.components.TransformMat3x3"},
        "/world/camera/image": {"Pinhole:image_from_camera": "rerun.components.PinholeProjection",
                                "Pinhole:resolution": "rerun.components.Resolution",
                                "Pinhole:camera_xyz": "rerun.components.ViewCoordinates"},
        "/world/camera/image/depth": {"DepthImage:buffer": "rerun.components.ImageBuffer",
                                      "DepthImage:format": "rerun.components.ImageFormat",
                                      "DepthImage:meter": "rerun.components.DepthMeter"},
        "/world/camera/image/quality": {"Image:buffer": "rerun.components.ImageBuffer",
                                        "Image:format": "rerun.components.ImageFormat"},
        "/world/camera/image/grasps": {"Points2D:positions": "rerun.components.Position2D"},
        "/world/camera/points": {"Points3D:positions": "rerun.components.Position3D"},
        "/world/grasps": {"Arrows3D:origins": "rerun.components.Position3D",
                          "Arrows3D:vectors": "rerun.components.Vector3D",
                          "Arrows3D:colors": "rerun.components.Color",
                          "Arrows3D:labels": "rerun.components.Text"},
    }
    for entity, comps in want.items():
        assert entity in data, f"{entity} missing; logged: {sorted(data)}"
        for comp, ctype in comps.items():
            assert comp in data[entity], f"{entity}:{comp} missing; has {sorted(data[entity])}"
            assert data[entity][comp][0] == ctype


@needs_rerun
def test_camera_pose_and_pinhole(scene, logged):
    frame, _ = scene
    data, _ = logged
    cam = frame.camera
    np.testing.assert_allclose(as_array(data["/world/camera"]["Transform3D:translation"][1], 3)[0],
                               cam.pose[:3, 3], atol=1e-6)
    # rerun stores 3x3 matrices column-major.
    mat = as_array(data["/world/camera"]["Transform3D:mat3x3"][1], 9)[0].reshape(3, 3).T
    np.testing.assert_allclose(mat, cam.pose[:3, :3], atol=1e-6)
    k = as_array(data["/world/camera/image"]["Pinhole:image_from_camera"][1], 9)[0].reshape(3, 3).T
    np.testing.assert_allclose(k, cam.K, atol=1e-4)
    np.testing.assert_array_equal(as_array(data["/world/camera/image"]["Pinhole:resolution"][1], 2)[0],
                                  [cam.width, cam.height])
    # RDF = (Right, Down, Forward) = rerun ViewDir codes (3, 2, 5).
    assert data["/world/camera/image"]["Pinhole:camera_xyz"][1].as_py() == [[3, 2, 5]]


def _image(data, entity, archetype, dtype, camera):
    """The pixel buffer of an image archetype at ``entity``, after checking its size."""
    fmt = data[entity][f"{archetype}:format"][1].as_py()[0]
    assert (fmt["width"], fmt["height"]) == (camera.width, camera.height)
    raw = data[entity][f"{archetype}:buffer"][1].values[0].values.to_numpy(zero_copy_only=False)
    return np.frombuffer(bytes(raw), dtype)


@needs_rerun
def test_depth_and_points(scene, logged):
    frame, _ = scene
    data, _ = logged
    assert data["/world/camera/image/depth"]["DepthImage:meter"][1].as_py() == [1.0]
    buf = _image(data, "/world/camera/image/depth", "DepthImage", np.float32, frame.camera).reshape(frame.depth.shape)
    np.testing.assert_array_equal(buf, np.where(frame.observed, frame.depth, 0))
    pts = as_array(data["/world/camera/points"]["Points3D:positions"][1], 3)
    assert pts.shape == (int(frame.observed.sum()), 3)
    np.testing.assert_allclose(pts, frame.points(), atol=1e-6)


@needs_rerun
def test_quality_image(scene, logged):
    frame, det = scene
    data, _ = logged
    buf = _image(data, "/world/camera/image/quality", "Image", np.uint8, frame.camera)
    np.testing.assert_array_equal(buf.reshape(*frame.depth.shape, 3), mlog.viridis(det.quality))


@needs_rerun
def test_grasp_arrows(scene, logged):
    _, det = scene
    data, _ = logged
    g = det.grasps.compact()
    assert g.frame == "world" and g.n_valid > 0
    arrows = data["/world/grasps"]
    origins = as_array(arrows["Arrows3D:origins"][1], 3)
    vectors = as_array(arrows["Arrows3D:vectors"][1], 3)
    assert origins.shape == vectors.shape == (det.grasps.n_valid, 3)
    # Tip at the contact point, pointing along the approach, 5 cm long.
    np.testing.assert_allclose(origins + vectors, g.position, atol=1e-5)
    np.testing.assert_allclose(vectors, 0.05 * g.approach, atol=1e-5)
    labels = arrows["Arrows3D:labels"][1].as_py()
    assert labels == [f"rank {i}: {s:.3f}" for i, s in enumerate(g.score)]
    assert len(arrows["Arrows3D:colors"][1].values) == g.n_valid
    px = as_array(data["/world/camera/image/grasps"]["Points2D:positions"][1], 2)
    np.testing.assert_allclose(px, g.uv, atol=1e-4)


@needs_rerun
def test_blueprint_views(logged):
    _, views = logged
    by_name = {v["display_name"]: v for v in views.values() if "display_name" in v}
    assert by_name["3D"]["class_identifier"] == "3D" and by_name["3D"]["space_origin"] == "/world"
    for name in ("depth", "quality"):
        assert by_name[name]["class_identifier"] == "2D"
        assert by_name[name]["space_origin"] == "/world/camera/image"


@needs_rerun
def test_camera_frame_grasps_go_under_the_camera(scene, tmp_path):
    frame, det = scene
    g = det.grasps
    cam_frame = mg.GraspSet(g.position, g.approach, g.rotation, g.score, g.uv, g.valid, frame="camera")
    bare = mg.DepthFrame(frame.depth, frame.camera.with_pose(None), frame.mask)
    path = tmp_path / "camera.rrd"
    rec = mlog.recording(path=path)
    mlog.log_depth_frame(rec, bare, points=False)
    mlog.log_grasps(rec, cam_frame, length=0.02, score_range=None)
    mlog.log_grasps(rec, cam_frame.top(0), entity="world/empty")
    rec.disconnect()
    data, _ = read_recording(path)
    assert "/world/grasps" not in data and "/world/camera/points" not in data
    vectors = as_array(data["/world/camera/grasps"]["Arrows3D:vectors"][1], 3)
    assert vectors.shape == (g.n_valid, 3)
    np.testing.assert_allclose(np.linalg.norm(vectors, axis=1), 0.02, rtol=1e-4)
    # Without a pose the camera entity is pinned to the world by an identity transform.
    np.testing.assert_allclose(as_array(data["/world/camera"]["Transform3D:mat3x3"][1], 9)[0],
                               np.eye(3).ravel())
    assert len(data["/world/empty"]["Arrows3D:vectors"][1].values) == 0


@needs_rerun
def test_bad_input(scene):
    frame, det = scene
    rec = rr.RecordingStream("mjxgrasp_test_bad")  # buffers in memory, never written
    with pytest.raises(ValueError, match="rec"):
        mlog.log_grasps(None, det.grasps)
    with pytest.raises(ValueError, match="length"):
        mlog.log_grasps(rec, det.grasps, length=0.0)
    with pytest.raises(ValueError, match="grasps"):
        mlog.log_grasps(rec, det.grasps.position)
    with pytest.raises(ValueError, match="detection_or_map"):
        mlog.log_quality(rec, np.zeros((0, 0), np.float32))
    no_maps = mg.SuctionDetection(det.grasps, np.zeros((0, 0), np.float32), np.zeros((0, 0), np.float32))
    with pytest.raises(ValueError, match="with_maps=True"):
        mlog.log_suction(rec, frame, no_maps)
    with pytest.raises(ValueError, match="score_range"):
        mlog.log_grasps(rec, det.grasps, score_range=(1.0, 1.0))


def test_viridis_ends():
    rgb = mlog.viridis(np.array([0.0, 1.0, np.nan, -3.0, 7.0]))
    assert rgb.dtype == np.uint8 and rgb.shape == (5, 3)
    # matplotlib's viridis: (68, 1, 84) at 0 and (253, 231, 37) at 1.
    np.testing.assert_allclose(rgb[0], [68, 1, 84], atol=5)
    np.testing.assert_allclose(rgb[1], [253, 231, 37], atol=5)
    np.testing.assert_array_equal(rgb[2], [0, 0, 0])
    np.testing.assert_array_equal(rgb[3], rgb[0])
    np.testing.assert_array_equal(rgb[4], rgb[1])


_NO_RERUN = textwrap.dedent("""
    import sys
    sys.modules["rerun"] = None  # any `import rerun` now raises ImportError
    import numpy as np
    import mjxgrasp as mg
    from mjxgrasp.world import synthetic as sy
    table = sy.Primitive("box", (0.0, 0.0, -0.01), (0.4, 0.3, 0.01), support=True)
    box = sy.Primitive("box", (0.0, 0.0, 0.03), (0.04, 0.03, 0.03))
    frame, seg = sy.render(sy.overhead_camera(0.45, 96, 72, 120.0), [table, box])
    grasps = mg.suction_grasps(frame.with_mask(seg >= 0), top_k=4)
    assert grasps.n_valid >= 1, grasps.n_valid
    from mjxgrasp import log
    assert log.viridis([0.5]).shape == (1, 3)  # pure numpy, no rerun needed
    for call in (lambda: log.recording(), lambda: log.log_grasps(None, grasps), lambda: log.blueprint()):
        try:
            call()
        except ImportError as e:
            assert "pip install rerun-sdk" in str(e), str(e)
        else:
            raise AssertionError("no ImportError without rerun")
    print("OK", grasps.n_valid)
""")


def _run(code: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, JAX_PLATFORMS=os.environ.get("JAX_PLATFORMS", "cpu"))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)


def test_works_without_rerun():
    res = _run(_NO_RERUN)
    assert res.returncode == 0 and "OK" in res.stdout, res.stdout + res.stderr


def test_import_does_not_load_rerun():
    res = _run("import sys, mjxgrasp, mjxgrasp.log; print('rerun' in sys.modules)")
    assert res.returncode == 0 and res.stdout.strip() == "False", res.stdout + res.stderr
