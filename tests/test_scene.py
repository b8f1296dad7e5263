"""Objects, scenes and depth rendering, pinned by geometry and physics."""

from __future__ import annotations


import mujoco
import numpy as np
import pytest
import trimesh

import mjxgrasp as mg
from mjxgrasp.trials.protocol import DEFAULT_CONFIG
from mjxgrasp.world import render
from mjxgrasp.world.scene import camera_profile
from mjxgrasp.world.synthetic import look_at


# ---- objects ---------------------------------------------------------------------------------

def test_primitive_mass_from_density():
    box = mg.Object.box((0.05, 0.04, 0.03), density=400.0)
    assert box.mass == pytest.approx(400.0 * 0.1 * 0.08 * 0.06)
    cyl = mg.Object.cylinder(0.03, 0.05, mass=0.2)
    assert cyl.mass == 0.2 and list(cyl.half_extents()) == pytest.approx([0.03, 0.03, 0.05])


@pytest.mark.parametrize("make, name", [
    (lambda: mg.Object.box((0.05, 0.0, 0.03)), "size"),
    (lambda: mg.Object.box((0.05, 0.03)), "size"),
    (lambda: mg.Object.sphere(50.0), "size"),                 # 100 m: millimetres?
    (lambda: mg.Object.cylinder(0.03, 0.05, mass=-1), "mass"),
    (lambda: mg.Object.box((0.05, 0.04, 0.03), friction=0), "friction"),
    (lambda: mg.Object.box((0.05, 0.04, 0.03), name="a b"), "name"),
    (lambda: mg.Object.box("abc"), "size"),
])
def test_bad_objects_name_the_argument(make, name):
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        make()


@pytest.fixture(scope="module")
def box_mesh_file(tmp_path_factory):
    """A 100 x 60 x 40 mm box as an STL in millimetres."""
    path = tmp_path_factory.mktemp("meshes") / "carton.stl"
    trimesh.creation.box((100.0, 60.0, 40.0)).export(path)
    return path


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".glb"])
def test_mesh_object_mass_and_inertia_from_the_mesh(box_mesh_file, suffix):
    path = box_mesh_file.with_suffix(suffix)
    trimesh.load(box_mesh_file).export(path)
    obj = mg.Object.from_mesh(path, scale=0.001, density=500.0)
    assert obj.shape == "mesh" and obj.name == "carton"
    assert obj.mass == pytest.approx(500.0 * 0.1 * 0.06 * 0.04, rel=1e-6)
    m, (a, b, c) = obj.mass, (0.1, 0.06, 0.04)
    expected = sorted([m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12])
    assert sorted(np.linalg.eigvalsh(obj.mesh.inertia)) == pytest.approx(expected, rel=1e-6)
    assert sorted(2 * obj.half_extents()) == pytest.approx(sorted([0.1, 0.06, 0.04]), rel=1e-6)


def test_mesh_in_millimetres_without_scale_is_refused(box_mesh_file):
    with pytest.raises(ValueError, match="^scale: expected.*millimetres"):
        mg.Object.from_mesh(box_mesh_file)


def test_bad_mesh_files(tmp_path):
    with pytest.raises(ValueError, match="^path: expected an existing mesh file"):
        mg.Object.from_mesh(tmp_path / "nothing.obj")
    (tmp_path / "empty.obj").write_text("# no geometry\n")
    with pytest.raises(ValueError, match="^path: expected"):
        mg.Object.from_mesh(tmp_path / "empty.obj")


def test_flat_mesh_has_no_volume(tmp_path):
    sheet = trimesh.Trimesh(vertices=[[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], faces=[[0, 1, 2], [1, 3, 2]])
    sheet.export(tmp_path / "sheet.obj")
    with pytest.raises(ValueError, match="^path: expected a mesh of non-zero volume"):
        mg.Object.from_mesh(tmp_path / "sheet.obj")


def test_convex_decomposition_of_a_concave_mesh(tmp_path):
    pytest.importorskip("coacd")
    floor = trimesh.creation.box((0.1, 0.1, 0.02), trimesh.transformations.translation_matrix((0, 0, -0.01)))
    posts = [trimesh.creation.box((0.03, 0.1, 0.04), trimesh.transformations.translation_matrix((x, 0, 0.02)))
             for x in (-0.035, 0.035)]
    trimesh.util.concatenate([floor, *posts]).export(tmp_path / "u.obj")     # a U: the notch is concave
    obj = mg.Object.from_mesh(tmp_path / "u.obj", decompose=True)
    assert len(obj.mesh.hulls) >= 2                            # the notch stays open
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="^concavity"):
            mg.Object.from_mesh(tmp_path / "u.obj", decompose=True, concavity=bad)


def test_inside_out_mesh_is_turned_out(tmp_path, box_mesh_file):
    inverted = trimesh.load(box_mesh_file)
    inverted.invert()
    inverted.export(tmp_path / "inverted.stl")
    obj = mg.Object.from_mesh(tmp_path / "inverted.stl", scale=0.001, density=500.0)
    assert obj.mass == pytest.approx(500.0 * 0.1 * 0.06 * 0.04, rel=1e-6)


def test_open_mesh_warns_and_uses_its_hull(tmp_path):
    cup = trimesh.creation.box((0.08, 0.08, 0.08))
    cup.update_faces(np.arange(len(cup.faces)) > 1)      # remove two triangles: an open box
    cup.export(tmp_path / "open.obj")
    with pytest.warns(UserWarning, match="not watertight.*convex hull"):
        obj = mg.Object.from_mesh(tmp_path / "open.obj", density=1000.0)
    assert obj.mass == pytest.approx(1000.0 * 0.08 ** 3, rel=1e-3)


# ---- scenes ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def food():
    return mg.Scene.packaged_food(n_objects=6, seed=3)


def test_packaged_food_is_deterministic(food):
    again = mg.Scene.packaged_food(n_objects=6, seed=3)
    np.testing.assert_array_equal(again.poses, food.poses)
    assert [o.name for o in again.objects] == [o.name for o in food.objects]
    other = mg.Scene.packaged_food(n_objects=6, seed=4)
    assert not np.allclose(other.poses[:, :2], food.poses[:, :2])


def test_a_reordered_scene_is_the_scene_built_in_that_order(food):
    order = np.array([2, 0, 1] + list(range(3, len(food.objects))))
    reordered = food.reordered(order)
    built = mg.Scene([food.objects[i] for i in order], food.support, food.poses[order], food.seed)   # checked
    assert reordered.to_mjcf() == built.to_mjcf() and reordered.objects[0] is food.objects[2]
    assert reordered.mjcf_digest == built.mjcf_digest != food.mjcf_digest      # equal MJCF, equal key
    np.testing.assert_array_equal(reordered.poses, food.poses[order])
    for bad in ([0, 0] + list(range(2, len(food.objects))), [0, 1], [[0]], [float(i) for i in order]):
        with pytest.raises(ValueError, match=r"^order: expected a permutation of 0 \.\. 5, got "):
            food.reordered(bad)


def test_settled_scene_rests_without_interpenetration(food):
    model = food.model()
    data = mujoco.MjData(model)
    np.testing.assert_allclose(data.qpos.reshape(-1, 7), food.poses, atol=1e-6)   # initial state = settled
    mujoco.mj_forward(model, data)
    assert data.ncon >= len(food.objects)                                     # every object rests on something
    assert min(data.contact.dist[i] for i in range(data.ncon)) > -0.002
    start = data.qpos.copy()
    for _ in range(250):                                                      # 0.5 s more
        mujoco.mj_step(model, data)
    moved = np.linalg.norm((data.qpos - start).reshape(-1, 7)[:, :3], axis=1)
    assert moved.max() < 0.002
    q = food.object_poses()
    assert q.shape == (6, 7) and np.allclose(np.linalg.norm(q[:, 3:], axis=1), 1.0)
    assert np.all(np.abs(q[:, :2]) < [0.26, 0.16]) and np.all(q[:, 2] > 0)      # in the tray


def test_settled_scene_rests_in_the_trial_model():
    """Settled with the trial model's collision shapes, objects stay put there: the lying juice
    bottle (a 20-sided prism hull) rests on a face, not balanced on an edge it would roll off
    (pi r / 20 = 4.7 mm) a few tenths of a second into a trial."""
    from mjxgrasp.trials.model import TrialLayout, prepared_model

    scene = mg.Scene.packaged_food(n_objects=6, seed=0)
    assert "juice_bottle" in [o.name for o in scene.objects]
    model, names = prepared_model(scene, mg.ParallelJaw(), DEFAULT_CONFIG)   # gripper parked above
    layout = TrialLayout(model, names, len(scene.objects))
    data = mujoco.MjData(model)
    data.mocap_pos[layout.mocap] = data.qpos[layout.wrist_qadr:layout.wrist_qadr + 3]
    mujoco.mj_forward(model, data)
    def positions():
        return layout.object_pose(np, data.qpos[None], data.xpos[None], data.xquat[None])[0, :, :3]

    start = positions()
    for _ in range(750):                                                      # 1.5 s
        mujoco.mj_step(model, data)
    moved = np.linalg.norm(positions() - start, axis=1)
    assert moved.max() < 1e-4, moved


@pytest.mark.parametrize("support", ["table", "bin"])
def test_from_objects_on_other_supports(support):
    objs = [mg.Object.box((0.03, 0.02, 0.02), name="brick"), mg.Object.sphere(0.025, name="ball"),
            mg.Object.capsule(0.015, 0.03, name="pill"), mg.Object.ellipsoid((0.03, 0.02, 0.015), name="egg")]
    scene = mg.Scene.from_objects(objs, support=support, seed=1)
    heights = scene.poses[:, 2]
    np.testing.assert_allclose(heights[[0, 1, 3]], [0.02, 0.025, 0.015], atol=0.002)   # resting on z = 0
    assert scene.model().nbody == 1 + len(objs)


def test_bad_scene_arguments():
    box = mg.Object.box((0.03, 0.02, 0.02))
    with pytest.raises(ValueError, match="^support: expected"):
        mg.Scene.from_objects([box], support="shelf")
    with pytest.raises(ValueError, match="^objects: expected"):
        mg.Scene.from_objects([])
    with pytest.raises(ValueError, match="^objects: expected objects that fit"):
        mg.Scene.from_objects([mg.Object.box((0.4, 0.3, 0.02))], support="bin")
    with pytest.raises(ValueError, match="^n_objects: expected"):
        mg.Scene.packaged_food(n_objects=0)
    with pytest.raises(ValueError, match="^lying: expected"):
        mg.Scene.from_objects([box], lying=5)
    with pytest.raises(ValueError, match="^objects: expected objects that fit.*lying"):
        mg.Scene.from_objects([mg.Object.cylinder(0.02, 0.3)], support="bin", lying=[True])


# ---- rendering -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def primitives():
    """A box, an upright cylinder and a sphere on the table, unsettled (exact known poses)."""
    objs = [mg.Object.box((0.04, 0.03, 0.02), name="box"), mg.Object.cylinder(0.03, 0.04, name="can"),
            mg.Object.sphere(0.025, name="ball")]
    poses = np.array([[-0.08, 0.0, 0.02, 1, 0, 0, 0], [0.05, 0.05, 0.04, 1, 0, 0, 0],
                      [0.06, -0.06, 0.025, 1, 0, 0, 0]], float)
    return mg.Scene(tuple(objs), "table", poses)


def _camera_over(x, y, height=0.5, profile="test"):
    w, h, f = camera_profile(profile)
    return mg.Camera(f, f, (w - 1) / 2, (h - 1) / 2, w, h, look_at((x, y, height), (x, y, 0.0)))


@pytest.mark.parametrize("engine", ["mujoco", "jax"])
def test_depth_matches_analytic_geometry(primitives, engine):
    for (x, y), top in (((-0.08, 0.0), 0.04), ((0.05, 0.05), 0.08), ((0.06, -0.06), 0.05), ((-0.15, 0.1), 0.0)):
        frame = primitives.render_depth(_camera_over(x, y), engine=engine)
        centre = frame.depth[59:61, 79:81]                       # the four pixels around the axis
        ray = np.hypot((np.array([79, 80]) - 79.5) / 153.75, 0.5 / 153.75)
        if top == 0.05:                                          # sphere apex, slightly off-axis pixels
            np.testing.assert_allclose(centre, 0.5 - top, atol=1e-4 + 0.025 * ray.max() ** 2)
        else:
            np.testing.assert_allclose(centre, 0.5 - top, atol=1e-4)


def test_jax_and_mujoco_rays_agree_on_the_food_scene(food):
    cam = food.cameras("test")["angled"]
    c = food.render_depth(cam, engine="mujoco")
    j = food.render_depth(cam, engine="jax")
    np.testing.assert_array_equal(c.segmentation, j.segmentation)
    both = c.observed & j.observed
    assert both.mean() > 0.5                                    # the top rows look past the table
    assert np.abs(c.depth - j.depth)[both].max() < 1e-4


def test_segmentation_ids(primitives):
    frame = primitives.render_depth(_camera_over(0.0, 0.0, 0.6))
    seg = frame.segmentation
    assert set(np.unique(seg)) == {-1, 0, 1, 2}
    assert seg[59:61, 79:81].tolist() == [[-1, -1], [-1, -1]]          # the table between objects


def test_batched_rendering_follows_object_poses(food):
    cam = food.cameras("test")["overhead"]
    rng = np.random.default_rng(0)
    poses = np.repeat(food.poses[None], 3, axis=0)
    poses[:, :, :2] += rng.uniform(-0.01, 0.01, (3, len(food.objects), 2))
    depth, geom = render.render_depth_batch(food, [cam] * 3, poses)
    model, data = food.model(), None
    data = mujoco.MjData(model)
    for b in range(3):
        data.qpos[:] = poses[b].reshape(-1)
        mujoco.mj_forward(model, data)
        ref_depth, ref_geom = render.render_depth_mujoco(model, data, cam, render.RENDER_GROUPS)
        np.testing.assert_array_equal(geom[b], ref_geom)
        assert np.abs(depth[b] - ref_depth).max() < 1e-4


def test_mujoco_rays_on_several_threads_give_the_same_frame(food):
    camera = food.default_camera("d435")                            # 640 x 480: up to 18 blocks of rays
    model, data = food.render_model
    depth, geom = render.render_depth_mujoco(model, data, camera, render.RENDER_GROUPS, threads=1)
    assert (depth > 0).all() and len(np.unique(geom)) > len(food.objects)    # the tray, its walls, the products
    for threads in (3, 64, None):                                   # 64: one block per 16,384 rays at most
        d, g = render.render_depth_mujoco(model, data, camera, render.RENDER_GROUPS, threads=threads)
        np.testing.assert_array_equal(d, depth)
        np.testing.assert_array_equal(g, geom)
    tilted = camera.with_pose(look_at(camera.pose[:3, 3], (0.05, 0.0, 0.0), up=(0, 1, 0)))
    assert not np.array_equal(render.render_depth_mujoco(model, data, tilted, render.RENDER_GROUPS)[0], depth)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match=r"^threads: expected an integer >= 1"):
            render.render_depth_mujoco(model, data, camera, render.RENDER_GROUPS, threads=bad)


def test_ray_threads_by_default_every_core_and_one_in_a_pool_worker():
    from mjxgrasp.workers import default_workers, process_pool

    cap = 640 * 480 // render.MIN_RAYS_PER_THREAD
    assert render.ray_threads(640 * 480) == min(default_workers(), cap)
    assert render.ray_threads(640 * 480, 64) == cap and render.ray_threads(160 * 120, 4) == 1
    with process_pool(1) as pool:                     # the pool already spreads its work over the cores
        assert pool.submit(render.ray_threads, 640 * 480).result() == 1
        assert pool.submit(render.ray_threads, 640 * 480, 3).result() == 3


def test_mesh_objects_render_in_both_engines(box_mesh_file):
    carton = mg.Object.from_mesh(box_mesh_file, scale=0.001)
    scene = mg.Scene.from_objects([carton], support="table", seed=0)
    cam = _camera_over(*scene.poses[0, :2], 0.5)
    c, j = scene.render_depth(cam, engine="mujoco"), scene.render_depth(cam, engine="jax")
    top = scene.poses[0, 2] + min(carton.half_extents())      # lies on its largest face
    np.testing.assert_allclose(c.depth[60, 80], 0.5 - top, atol=2e-4)
    both = c.observed & j.observed
    assert np.abs(c.depth - j.depth)[both].max() < 1e-4
    assert (c.segmentation == 0).sum() > 100


def test_camera_seeing_nothing_is_an_error(primitives):
    away = _camera_over(0.0, 0.0).with_pose(look_at((0, 0, 0.5), (0, 0, 2.0), up=(0, 1, 0)))
    with pytest.raises(ValueError, match="^camera: expected a camera that sees the scene"):
        primitives.render_depth(away)
    with pytest.raises(ValueError, match="^engine: expected"):
        primitives.render_depth(_camera_over(0, 0), engine="opengl")


GL_CHECK = """
import sys, numpy as np, mujoco, mjxgrasp as mg
objs = [mg.Object.box((0.04, 0.03, 0.02), name="box"), mg.Object.cylinder(0.03, 0.04, name="can"),
        mg.Object.sphere(0.025, name="ball")]
scene = mg.Scene.from_objects(objs, support="tray", seed=0)
model = scene.model()
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
for name, cam in scene.cameras("test").items():
    renderer = mujoco.Renderer(model, cam.height, cam.width)
    renderer.enable_depth_rendering()
    renderer.update_scene(data, camera=name)
    gl = renderer.render()
    rays = scene.render_depth(cam).depth
    hit = rays > 0
    print(name, float(np.median(np.abs(gl[hit] - rays[hit]))), float(np.mean(np.abs(gl[hit] - rays[hit]) < 2e-3)))
"""


def test_opengl_depth_buffer_agrees_where_a_context_exists():
    """MuJoCo's OpenGL depth (OSMesa, software) against the ray-cast depth, both rig cameras."""
    import ctypes.util
    import os
    import subprocess
    import sys

    if ctypes.util.find_library("OSMesa") is None:
        pytest.skip("no OSMesa library for an off-screen OpenGL context (apt-get install libosmesa6)")
    out = subprocess.run([sys.executable, "-c", GL_CHECK], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"})
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [line.split() for line in out.stdout.splitlines() if line.startswith(("overhead", "angled"))]
    assert len(rows) == 2
    for name, median, close in rows:
        assert float(median) < 5e-4, name          # the GL depth buffer quantises depth
        assert float(close) > 0.97, name           # silhouettes differ by a pixel at most


# ---- sensor noise ----------------------------------------------------------------------------

def test_noise_model_statistics_on_a_plane():
    table = mg.Scene((mg.Object.box((0.01, 0.01, 0.01), name="dot"),), "table",
                     np.array([[0.3, 0.3, 0.01, 1, 0, 0, 0.0]]))
    cam = _camera_over(0.0, 0.0, 0.6, "d435")
    exact = table.render_depth(cam)
    noise = mg.DepthNoise(depth_unit=0.0, dropout=0.0)
    noisy = noise.apply(exact, seed=0)
    err = (noisy.depth - exact.depth)[noisy.observed]
    assert np.std(err) == pytest.approx(noise.sigma(0.6), rel=0.1)
    assert noise.sigma(0.6) == pytest.approx(0.0015, rel=0.05)
    quantised = mg.DepthNoise().apply(exact, seed=0).depth
    obs = quantised > 0
    np.testing.assert_allclose(quantised[obs] * 1000, np.round(quantised[obs] * 1000), atol=1e-3)
    np.testing.assert_array_equal(mg.DepthNoise().apply(exact, seed=1).depth,
                                  mg.DepthNoise().apply(exact, seed=1).depth)


def test_noise_drops_edges_and_steep_surfaces(primitives):
    cam = _camera_over(0.05, 0.05, 0.5, "d435")
    exact = primitives.render_depth(cam)
    noisy = mg.DepthNoise(dropout=0.0).apply(exact, seed=0)
    lost = exact.observed & ~noisy.observed
    seg = exact.segmentation
    # the can's rim (depth edge) loses pixels; the middle of its top keeps them
    v, u = np.nonzero(seg == 1)
    r = np.hypot(u - u.mean(), v - v.mean())
    assert lost[v[r > r.max() - 2], u[r > r.max() - 2]].mean() > 0.3
    assert lost[v[r < 0.5 * r.max()], u[r < 0.5 * r.max()]].mean() == 0.0
    for bad, name in ((dict(dropout=1.5), "dropout"), (dict(dropout="a"), "dropout"),
                      (dict(edge_width=None), "edge_width"), (dict(depth_unit=-1e-3), "depth_unit")):
        with pytest.raises(ValueError, match=rf"^{name}: expected"):
            mg.DepthNoise(**bad)


def test_mesh_ray_casting_over_several_triangle_chunks(tmp_path):
    """320 triangles: three chunks of 128, the last one padded."""
    trimesh.creation.icosphere(subdivisions=2, radius=0.04).export(tmp_path / "ball.obj")
    ball = mg.Object.from_mesh(tmp_path / "ball.obj")
    scene = mg.Scene((ball,), "table", np.array([[0.0, 0.0, 0.04, 1, 0, 0, 0]]))
    cam = _camera_over(0.0, 0.0, 0.4)
    c, j = scene.render_depth(cam, engine="mujoco"), scene.render_depth(cam, engine="jax")
    np.testing.assert_array_equal(c.segmentation, j.segmentation)
    assert np.abs(c.depth - j.depth)[c.observed].max() < 1e-4
    assert abs(c.depth[60, 80] - (0.4 - 0.08)) < 2e-3            # the faceted sphere's top


def test_scenes_of_one_structure_share_the_compiled_renderer():
    cam = mg.Scene.packaged_food(4, seed=0).cameras("test")["overhead"]
    render.render_depth_batch(mg.Scene.packaged_food(4, seed=0), [cam])
    compiled = render.render_arrays._cache_size()
    other = mg.Scene.packaged_food(4, seed=0)                  # a new Scene object, same structure
    render.render_depth_batch(other, [cam])
    assert render.render_arrays._cache_size() == compiled
