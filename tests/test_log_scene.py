"""mjxgrasp.log: scene geometry, segmentation and camera frustum in a .rrd recording."""

from __future__ import annotations

import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp import log as mlog
from mjxgrasp.world.objects import Object
from mjxgrasp.world.scene import Scene

from rrd_reading import as_array, read_recording

try:
    import rerun as rr
    from rerun.chunk import RrdReader  # noqa: F401  rerun-sdk >= 0.41
except ImportError:
    rr = None

pytestmark = pytest.mark.skipif(rr is None, reason="needs rerun-sdk >= 0.41 (rerun.chunk.RrdReader)")


def _read(path):
    """({entity: {component: last value}}, {view display name: view fields})."""
    data, views = read_recording(path, with_types=False)
    return data, {v["display_name"]: v for v in views.values() if "display_name" in v}


def _floats(scalar):
    return np.asarray(scalar.values, np.float64)


def _same_rotation(q_xyzw, q_wxyz, atol=1e-5):
    """Quaternions (N, 4) equal up to sign (q and -q are the same rotation)."""
    q = np.asarray(q_xyzw)[:, [3, 0, 1, 2]]
    dots = np.abs(np.sum(q * np.asarray(q_wxyz), axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=atol)


@pytest.fixture(scope="module")
def scene():
    return Scene.packaged_food(4, seed=1)


@pytest.fixture(scope="module")
def frame(scene):
    return scene.render_depth(scene.default_camera("test"))


@pytest.fixture(scope="module")
def logged(scene, frame, tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "scene.rrd"
    rec = mlog.recording("mjxgrasp_test_scene", path)
    returned = mlog.log_scene(rec, scene)
    mlog.log_depth_frame(rec, frame)
    mlog.log_segmentation(rec, frame, names=[o.name for o in scene.objects])
    rec.disconnect()
    data, views = _read(path)
    return data, views, returned


def test_one_entity_per_object_with_its_archetype(scene, logged):
    data, _, returned = logged
    shapes = {o.shape for o in scene.objects}
    assert {"box", "cylinder"} <= shapes, shapes  # seed 1 draws both kinds
    objects = sorted(e for e in data if e.startswith("/world/scene/objects/"))
    assert objects == sorted(f"/{mlog.object_entity(scene, i)}" for i in range(len(scene.objects)))
    for i, obj in enumerate(scene.objects):
        entity = f"/world/scene/objects/{i}_{obj.name}"
        comps = data[entity]
        if obj.shape == "box":
            assert returned[entity[1:]] == ["Boxes3D"]
            np.testing.assert_allclose(as_array(comps["Boxes3D:half_sizes"], 3), [obj.size], atol=1e-7)
            np.testing.assert_allclose(as_array(comps["Boxes3D:centers"], 3), [[0, 0, 0]], atol=1e-7)
            assert _floats(comps["Boxes3D:fill_mode"]).tolist() == [3]  # solid
        else:
            assert obj.shape == "cylinder" and returned[entity[1:]] == ["Cylinders3D"]
            np.testing.assert_allclose(_floats(comps["Cylinders3D:radii"]), [obj.size[0]], atol=1e-7)
            np.testing.assert_allclose(_floats(comps["Cylinders3D:lengths"]), [2 * obj.size[1]], atol=1e-7)
        arch = returned[entity[1:]][0]
        _same_rotation(as_array(comps[f"{arch}:quaternions"], 4), [[1, 0, 0, 0]])
        # The object's colour (rerun packs RGBA into one u32, 0xRRGGBBAA).
        rgba = np.round(np.asarray(obj.rgba) * 255).astype(np.uint32)
        assert comps[f"{arch}:colors"].as_py() == [int((rgba[0] << 24) | (rgba[1] << 16) | (rgba[2] << 8) | rgba[3])]


def test_object_transforms_are_the_scene_poses(scene, logged):
    data, _, _ = logged
    for i, obj in enumerate(scene.objects):
        comps = data[f"/world/scene/objects/{i}_{obj.name}"]
        np.testing.assert_allclose(as_array(comps["Transform3D:translation"], 3)[0], scene.poses[i, :3], atol=1e-6)
        _same_rotation(as_array(comps["Transform3D:quaternion"], 4), scene.poses[i:i + 1, 3:])


def test_support_geoms(scene, logged):
    data, _, returned = logged
    model = scene.model()
    world = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0]
    assert scene.support == "tray" and len(world) == 6  # table, tray floor and four walls
    assert returned["world/scene/support"] == ["Boxes3D"]
    comps = data["/world/scene/support"]
    np.testing.assert_allclose(as_array(comps["Boxes3D:half_sizes"], 3), model.geom_size[world], atol=1e-7)
    np.testing.assert_allclose(as_array(comps["Boxes3D:centers"], 3), model.geom_pos[world], atol=1e-7)
    assert "Transform3D:translation" not in comps


def test_segmentation_image_and_labels(scene, frame, logged):
    data, _, _ = logged
    comps = data["/world/camera/image/segmentation"]
    fmt = comps["SegmentationImage:format"].as_py()[0]
    assert (fmt["width"], fmt["height"]) == (frame.camera.width, frame.camera.height)
    raw = comps["SegmentationImage:buffer"].values[0].values.to_numpy(zero_copy_only=False)
    buf = np.frombuffer(bytes(raw), np.uint16).reshape(frame.depth.shape)
    seg = frame.segmentation
    assert {-1, 0} <= set(np.unique(seg).tolist())
    np.testing.assert_array_equal(buf, seg + mlog.SEGMENTATION_OFFSET)
    (context,) = comps["AnnotationContext:context"].as_py()
    labels = {c["class_id"]: c["class_description"]["info"]["label"] for c in context}
    assert labels == {0: "nothing", 1: "support", **{i + 2: o.name for i, o in enumerate(scene.objects)}}


def test_frustum_and_segmentation_view(logged):
    data, views, _ = logged
    np.testing.assert_allclose(_floats(data["/world/camera/image"]["Pinhole:image_plane_distance"]), [0.1])
    for name in ("depth", "quality", "segmentation"):
        assert views[name]["space_origin"] == "/world/camera/image"
    assert views["3D"]["space_origin"] == "/world"


def test_other_primitives_meshes_and_hidden_geoms(tmp_path):
    import trimesh

    mesh_path = tmp_path / "wedge.obj"
    trimesh.creation.box((0.06, 0.04, 0.02)).export(mesh_path)
    objects = [Object.sphere(0.02, name="ball"), Object.capsule(0.015, 0.03, name="pill"),
               Object.ellipsoid((0.03, 0.02, 0.01), name="egg"), Object.from_mesh(mesh_path, name="wedge"),
               Object.box((0.02, 0.02, 0.02), name="ghost", rgba=(1.0, 1.0, 1.0, 0.0))]
    scene = Scene.from_objects(objects, "table", seed=3, settle=False)
    path = tmp_path / "prims.rrd"
    rec = mlog.recording(path=path)
    returned = mlog.log_scene(rec, scene, "world/other")
    rec.disconnect()
    data, _ = _read(path)
    ent = {o.name: f"/world/other/objects/{i}_{o.name}" for i, o in enumerate(objects)}
    np.testing.assert_allclose(as_array(data[ent["ball"]]["Ellipsoids3D:half_sizes"], 3), [[0.02] * 3], atol=1e-7)
    np.testing.assert_allclose(as_array(data[ent["egg"]]["Ellipsoids3D:half_sizes"], 3), [[0.03, 0.02, 0.01]],
                               atol=1e-7)
    pill = data[ent["pill"]]
    np.testing.assert_allclose(_floats(pill["Capsules3D:radii"]), [0.015], atol=1e-7)
    np.testing.assert_allclose(_floats(pill["Capsules3D:lengths"]), [0.06], atol=1e-7)
    # rerun's capsule starts at its translation and runs along +z: centred on the body = -half length.
    np.testing.assert_allclose(as_array(pill["Capsules3D:translations"], 3), [[0, 0, -0.03]], atol=1e-7)
    # The visual mesh only (the group-3 collision hull is not drawn), in the body frame.
    assert returned[ent["wedge"][1:]] == ["Mesh3D"]
    verts = as_array(data[ent["wedge"]]["Mesh3D:vertex_positions"], 3)
    model = scene.model()
    visual = model.mesh("object3_visual").id
    assert len(verts) == model.mesh_vertnum[visual]
    want = objects[3].mesh.vertices
    assert np.max(np.min(np.linalg.norm(verts[:, None] - want[None], axis=2), axis=1)) < 1e-6
    assert len(as_array(data[ent["wedge"]]["Mesh3D:triangle_indices"], 3)) == model.mesh_facenum[visual]
    # A transparent geom is not drawn, but its object still gets a transform.
    assert returned[ent["ghost"][1:]] == []
    assert set(data[ent["ghost"]]) == {"Transform3D:translation", "Transform3D:quaternion"}
    np.testing.assert_allclose(as_array(data[ent["ghost"]]["Transform3D:translation"], 3)[0], scene.poses[4, :3],
                               atol=1e-6)


def test_bad_input(scene, frame):
    rec = rr.RecordingStream("mjxgrasp_test_scene_bad")  # buffers in memory, never written
    with pytest.raises(ValueError, match="scene"):
        mlog.log_scene(rec, scene.objects)
    with pytest.raises(ValueError, match="rec"):
        mlog.log_scene(None, scene)
    with pytest.raises(ValueError, match="segmentation"):
        mlog.log_segmentation(rec, mg.DepthFrame(frame.depth, frame.camera))
    with pytest.raises(ValueError, match="names"):
        mlog.log_segmentation(rec, frame, names=["only_one"])
    with pytest.raises(ValueError, match="colors"):
        mlog.log_segmentation(rec, frame, colors=np.zeros((len(scene.objects), 5)))
    with pytest.raises(ValueError, match="image_plane_distance"):
        mlog.log_depth_frame(rec, frame, image_plane_distance=0.0)
