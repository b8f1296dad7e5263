"""Mesh objects: body frame, collision hulls and inertia, pinned by the geometry of off-centre, rotated files."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest
import trimesh

import mjxgrasp as mg
from mjxgrasp.trials.protocol import TrialConfig
from mjxgrasp.trials.model import prepared_model

SIZE = np.array([0.04, 0.06, 0.10])                    # metres: a 40 x 60 x 100 mm carton
ROTATION = trimesh.transformations.rotation_matrix(0.7, (1.0, 2.0, 0.5))[:3, :3]
OFFSET = np.array([0.03, -0.02, 0.07])                 # the file's origin is off the carton's centre


def _carton(path, *, rotated=True, open_faces=False):
    """The carton in millimetres, centred at OFFSET and turned by ROTATION (or not) in its file."""
    mesh = trimesh.creation.box(SIZE * 1000.0)
    pose = np.eye(4)
    pose[:3, :3] = ROTATION if rotated else np.eye(3)
    pose[:3, 3] = OFFSET * 1000.0
    mesh.apply_transform(pose)
    if open_faces:
        mesh.update_faces(np.arange(len(mesh.faces)) > 1)       # two triangles gone: not watertight
    mesh.export(path)
    return path


def _body_vertices(model_arrays, geom: int) -> np.ndarray:
    """(V, 3) vertices of mesh geom ``geom`` in its body's frame, from a compiled model's arrays
    (MuJoCo stores a mesh re-centred in its own frame and moves the geom by that frame)."""
    geom_pos, geom_quat, dataid, vertadr, vertnum, vert = model_arrays
    mesh = int(dataid[geom])
    local = np.asarray(vert[vertadr[mesh]:vertadr[mesh] + vertnum[mesh]], np.float64)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(geom_quat[geom], np.float64))
    return local @ rot.reshape(3, 3).T + np.asarray(geom_pos[geom], np.float64)


def _arrays(m):
    return (m.geom_pos, m.geom_quat, m.geom_dataid, m.mesh_vertadr, m.mesh_vertnum, m.mesh_vert)


def _assert_hulls_on_the_visual_mesh(model, arrays, obj_index: int, name: str):
    visual = _body_vertices(arrays, model.geom(f"object{obj_index}_visual").id)
    hull_of_visual = trimesh.convex.convex_hull(visual).vertices
    k = 0
    while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"object{obj_index}_hull{k}") >= 0:
        hull = _body_vertices(arrays, model.geom(f"object{obj_index}_hull{k}").id)
        gap = np.min(np.linalg.norm(hull[:, None] - hull_of_visual[None], axis=-1), axis=1)
        assert gap.max() < 1e-6, f"{name}: hull {k} is {gap.max() * 1000:.3f} mm off the visual mesh"
        back = np.min(np.linalg.norm(hull_of_visual[:, None] - hull[None], axis=-1), axis=1)
        assert back.max() < 1e-6, f"{name}: hull {k} misses a corner of the visual mesh"
        k += 1
    assert k == 1


@pytest.mark.parametrize("open_faces", [False, True], ids=["watertight", "open"])
@pytest.mark.parametrize("axes", ["file", "principal"])
def test_collision_hull_lies_on_the_visual_mesh_in_both_engines(tmp_path, open_faces, axes):
    from mujoco import mjx

    path = _carton(tmp_path / "carton.stl", open_faces=open_faces)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)          # the open carton's "not watertight"
        carton = mg.Object.from_mesh(path, scale=0.001, axes=axes)
    scene = mg.Scene.from_objects([carton], support="table", settle=False)
    hull = carton.mesh.hulls[0]
    np.testing.assert_allclose(hull.min(axis=0), carton.mesh.vertices.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(hull.max(axis=0), carton.mesh.vertices.max(axis=0), atol=1e-9)
    render_model = scene.model()
    _assert_hulls_on_the_visual_mesh(render_model, _arrays(render_model), 0, "scene model")
    trial, _ = prepared_model(scene, mg.ParallelJaw(), TrialConfig(press=0.0))
    _assert_hulls_on_the_visual_mesh(trial, _arrays(trial), 0, "MuJoCo C trial model")
    _assert_hulls_on_the_visual_mesh(trial, _arrays(mjx.put_model(trial, impl="jax")), 0, "MJX trial model")


def test_body_frame_keeps_the_file_axes_at_the_centre_of_mass(tmp_path):
    path = _carton(tmp_path / "carton.obj")
    carton = mg.Object.from_mesh(path, scale=0.001, density=500.0)
    pose = carton.mesh.file_pose
    np.testing.assert_allclose(pose[:3, :3], np.eye(3))
    np.testing.assert_allclose(pose[:3, 3], OFFSET, atol=1e-9)       # the centre of mass of the carton
    file_vertices = trimesh.load(path, force="mesh").vertices * 0.001
    np.testing.assert_allclose(carton.mesh.vertices @ pose[:3, :3].T + pose[:3, 3], file_vertices, atol=1e-9)
    m = carton.mass
    assert m == pytest.approx(500.0 * np.prod(SIZE), rel=1e-6)
    a, b, c = SIZE
    principal = m / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    np.testing.assert_allclose(carton.mesh.inertia, ROTATION @ principal @ ROTATION.T, atol=1e-12)


def test_principal_axes_on_request(tmp_path):
    path = _carton(tmp_path / "carton.obj")
    carton = mg.Object.from_mesh(path, scale=0.001, axes="principal")
    r = carton.mesh.file_pose[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-9)
    assert np.linalg.det(r) == pytest.approx(1.0)
    inertia = carton.mesh.inertia
    np.testing.assert_allclose(inertia, np.diag(np.diag(inertia)), atol=1e-12)
    assert np.all(np.diff(np.diag(inertia)) > 0)                        # x smallest moment, z largest
    np.testing.assert_allclose(2 * carton.half_extents(), [SIZE[2], SIZE[1], SIZE[0]], rtol=1e-6)
    with pytest.raises(ValueError, match="^axes: expected one of"):
        mg.Object.from_mesh(path, scale=0.001, axes="pca")


def test_an_object_stands_in_the_scene_as_it_stands_in_its_file(tmp_path):
    """A 95 mm milk carton upright in its file stays upright on the table (file axes), and rests
    on the table at its half height."""
    mesh = trimesh.creation.box((64.0, 40.0, 95.0))
    mesh.apply_translation((10.0, 5.0, 47.5))                    # origin at a bottom corner region, as CAD exports do
    mesh.export(tmp_path / "milk.stl")
    milk = mg.Object.from_mesh(tmp_path / "milk.stl", scale=0.001, mass=0.215)
    scene = mg.Scene.from_objects([milk], support="table", seed=0)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, scene.poses[0, 3:])
    assert rot.reshape(3, 3)[2, 2] > 0.999                        # body z still up
    assert scene.poses[0, 2] == pytest.approx(0.0475, abs=1e-3)   # resting on its bottom face


def test_settling_error_names_the_objects_that_fell():
    objects = (mg.Object.box((0.02, 0.02, 0.02), name="kept"), mg.Object.box((0.02, 0.02, 0.02), name="lost"))
    poses = np.array([[0.0, 0.0, 0.021, 1, 0, 0, 0], [0.1, 0.0, -0.3, 1, 0, 0, 0]])    # the second under the table
    with pytest.raises(ValueError, match=r"^objects: expected objects that rest stably on the table, got .*"
                                         r"1 'lost' \(z = ") as err:
        mg.Scene(objects, "table", poses).settled()
    assert "'kept'" not in str(err.value)


def test_a_grasp_given_in_the_mesh_file_lands_on_the_object_in_the_scene(tmp_path):
    """A grasp in the file's frame (at the carton's centre, closing across its 40 mm side, approach
    along its 100 mm axis) maps through ``file_pose`` and the settled body pose onto the carton in
    the world: at its centre, with the carton 40 mm wide along the closing axis and 100 mm long
    along the approach."""
    path = _carton(tmp_path / "carton.stl")
    carton = mg.Object.from_mesh(path, scale=0.001)
    scene = mg.Scene.from_objects([carton], support="table", seed=1)
    grasp_in_file = np.eye(4)
    grasp_in_file[:3, :3] = ROTATION @ np.diag([1.0, -1.0, -1.0])     # x: the 40 mm side, z: down the 100 mm one
    grasp_in_file[:3, 3] = OFFSET
    body_in_world = np.eye(4)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, scene.poses[0, 3:])
    body_in_world[:3, :3], body_in_world[:3, 3] = rot.reshape(3, 3), scene.poses[0, :3]
    pose = body_in_world @ np.linalg.inv(carton.mesh.file_pose) @ grasp_in_file
    grasp = mg.GraspSet.from_poses(pose[None])
    world_vertices = carton.mesh.vertices @ body_in_world[:3, :3].T + body_in_world[:3, 3]
    np.testing.assert_allclose(grasp.position[0], world_vertices.mean(axis=0), atol=1e-6)
    for column, size in ((0, SIZE[0]), (1, SIZE[1]), (2, SIZE[2])):
        extent = np.ptp(world_vertices @ grasp.rotation[0, :, column].astype(np.float64))
        assert extent == pytest.approx(size, abs=1e-5)
