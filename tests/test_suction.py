"""The suction heuristic on depth images of known geometry."""

from __future__ import annotations

import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.world import synthetic as sy
from mjxgrasp.kernels import suction as ks

from conftest import scene

TOP_Z = 0.06  # the box fixture's top face


def _angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def _edge_distance(xy, half_extents) -> np.ndarray:
    """Distance (m) of world points inside an axis-aligned rectangle centred at 0 to its border."""
    return np.min(np.asarray(half_extents)[:2] - np.abs(np.asarray(xy)[..., :2]), axis=-1)


@pytest.mark.parametrize("T", [5, 0])
def test_best_grasp_on_box_top_is_inside_the_face(box_scene, box, cup, T):
    frame, _ = box_scene
    g = mg.suction_grasps(frame, cup, T=T)
    assert g.frame == "world" and g.n_valid >= 1
    best = g.compact()
    assert abs(best.position[0, 2] - TOP_Z) < 0.002
    assert _edge_distance(best.position[0], box.size) >= cup.radius
    assert _angle_deg(best.approach[0], [0, 0, -1]) < 3.0
    # every surviving grasp on the top face keeps the whole cup on it
    on_top = np.abs(best.position[:, 2] - TOP_Z) < 0.003
    assert on_top.all()
    assert np.all(_edge_distance(best.position, box.size) >= cup.radius - 0.002)


def test_best_grasp_on_upright_cylinder_is_on_the_top_disk(cup):
    cyl = sy.Primitive("cylinder", (0.02, -0.01, 0.04), (0.035, 0.04))
    frame, _ = scene(cyl)
    best = mg.suction_grasps(frame, cup).compact()
    radial = np.linalg.norm(best.position[0, :2] - [0.02, -0.01])
    assert abs(best.position[0, 2] - 0.08) < 0.002
    assert radial <= 0.035 - cup.radius + 0.001
    assert _angle_deg(best.approach[0], [0, 0, -1]) < 3.0


def test_grasp_on_a_tilted_face_approaches_along_its_normal(cup):
    """A box rolled by 20 degrees: the grasp approaches along the tilted top normal."""
    tilted = sy.Primitive("box", (0.0, 0.0, 0.04), (0.05, 0.04, 0.015), roll_deg=20)
    frame, _ = scene(tilted)
    best = mg.suction_grasps(frame, cup).compact()
    face_normal = tilted.rotation @ [0, 0, 1.0]
    assert _angle_deg(best.approach[0], -face_normal) < 3.0


def test_ray_check_rejects_edges_and_tight_curves_the_ablation_does_not():
    """A 24 mm wide bar and a 14 mm sphere are both too small / curved for a 30 mm cup."""
    bar = sy.Primitive("box", (-0.05, 0.0, 0.02), (0.06, 0.012, 0.02))
    ball = sy.Primitive("sphere", (0.06, 0.03, 0.014), (0.014,))
    frame, seg = scene(bar, ball)
    cup = mg.SuctionCup(diameter=0.03)
    checked = mg.suction_grasps(frame, cup, top_k=64)
    unchecked = mg.suction_grasps(frame, cup, top_k=64, ray_check=False).compact()
    assert checked.n_valid == 0
    objects = {int(seg[int(v), int(u)]) for u, v in unchecked.uv}
    assert objects == {0, 1}, "without ray casting the cup is proposed across the bar and on the ball"


def _ray_check_at(frame, world_point, cup):
    """kernels.suction.ray_check for a cup on ``world_point`` of a horizontal face."""
    import jax.numpy as jnp
    from mjxgrasp.kernels import depth as kd

    pose = frame.camera.pose
    p_cam = (np.asarray(world_point) - pose[:3, 3]) @ pose[:3, :3]
    n_cam = np.array([0.0, 0.0, 1.0]) @ pose[:3, :3]
    filled = kd.inpaint(jnp.asarray(frame.depth))
    _, points = kd.normals_from_depth(filled, jnp.asarray(frame.camera.intrinsics), 7)
    params = ks.SuctionParams(*(jnp.float32(x) for x in (0.9, 0.5, cup.radius, cup.lip_tolerance, cup.column_height)))
    usable = jnp.asarray(frame.observed)
    return bool(ks.ray_check(jnp.asarray(p_cam, jnp.float32), jnp.asarray(n_cam, jnp.float32), points[..., 2],
                             usable, jnp.asarray(frame.camera.intrinsics), params))


def test_ray_check_needs_a_free_approach_column():
    """A plate 6 cm above a low box: near its edge the rim is visible and seals, the column is blocked."""
    low = sy.Primitive("box", (0.1, 0.0, 0.01), (0.06, 0.05, 0.01))
    plate = sy.Primitive("box", (0.15, 0.0, 0.0825), (0.055, 0.06, 0.0025))   # x from 0.095
    frame, _ = scene(low, plate)
    cup = mg.SuctionCup()
    short = mg.SuctionCup(column_height=0.03)                                   # ends below the plate
    assert _ray_check_at(frame, (0.07, 0.0, 0.02), cup)                         # column clear of the plate
    assert not _ray_check_at(frame, (0.09, 0.0, 0.02), cup)                     # column hits the plate
    assert _ray_check_at(frame, (0.09, 0.0, 0.02), short)                       # ... the rim itself seals
    assert not _ray_check_at(frame, (0.035, 0.0, 0.02), cup)                    # rim over the box edge


def test_noise_and_dropouts_keep_the_best_grasp_on_the_face(box_scene, box, cup):
    frame, _ = box_scene
    for seed in range(3):
        noisy = sy.add_noise(frame, sigma=0.001, missing_fraction=0.03, seed=seed)
        best = mg.suction_grasps(noisy, cup).compact()
        assert best.n_valid >= 1
        assert abs(best.position[0, 2] - TOP_Z) < 0.003
        assert _edge_distance(best.position[0], box.size) >= cup.radius
        assert _angle_deg(best.approach[0], [0, 0, -1]) < 3.0


def test_holes_never_give_grasps_on_their_borders(box_scene, cup):
    frame, _ = box_scene
    depth = frame.depth.copy()
    depth[100:118, 140:170] = 0.0        # a hole in the box top
    depth[128:140, 175:190] = np.nan     # a NaN patch
    holed = mg.DepthFrame(depth, frame.camera, frame.mask)
    g = mg.suction_grasps(holed, cup, top_k=64).compact()
    assert g.n_valid >= 1
    missing_v, missing_u = np.nonzero(~holed.observed)
    for u, v in g.uv:
        assert np.min(np.hypot(missing_u - u, missing_v - v)) >= 3.0
    # and without ray casting only the candidate rule guards the border
    g = mg.suction_grasps(holed, cup, top_k=64, ray_check=False).compact()
    for u, v in g.uv:
        assert np.min(np.hypot(missing_u - u, missing_v - v)) >= 3.0


def test_lowering_c_moves_grasps_towards_edges(box_scene, box):
    frame, seg = box_scene
    noisy = sy.add_noise(frame, sigma=0.001, seed=1)
    edge_gap = {}
    for c in (0.95, 0.9, 0.7):
        det = mg.detect_suction(noisy, c=c, ray_check=False, prune=False, top_k=64, max_candidates=256)
        top = (det.quality >= 0.5) & (seg == 0)
        v, u = np.nonzero(top)
        z = frame.camera.pose[2, 3] - TOP_Z
        xy = np.stack([(u - frame.camera.cx) * z / frame.camera.fx, -(v - frame.camera.cy) * z / frame.camera.fy], -1)
        edge_gap[c] = _edge_distance(xy, box.size).min()
        if c == 0.7:
            g = det.grasps.compact()
            closest_07 = _edge_distance(g.position, box.size).min()
        if c == 0.9:
            closest_09 = _edge_distance(det.grasps.compact().position, box.size).min()
    assert edge_gap[0.7] < edge_gap[0.9] <= edge_gap[0.95]
    assert closest_07 < closest_09


def test_high_c_on_noisy_faces_scatters_maxima(box_scene):
    """The appendix: a large c turns small irregularities into many uncentred maxima."""
    frame, _ = box_scene
    noisy = sy.add_noise(frame, sigma=0.001, seed=1)
    n = {c: mg.suction_grasps(noisy, c=c, ray_check=False, top_k=64).n_valid for c in (0.9, 0.99)}
    assert n[0.99] > 2 * n[0.9]


def test_pruning_keeps_candidates_a_cup_diameter_apart(box_scene, cup):
    frame, _ = box_scene
    g = mg.suction_grasps(frame, cup, top_k=64).compact()
    d = np.linalg.norm(g.position[:, None] - g.position[None], axis=-1) + np.eye(len(g))
    assert d.min() >= cup.diameter
    unpruned = mg.suction_grasps(frame, cup, top_k=64, prune=False).compact()
    assert unpruned.n_valid > g.n_valid


def test_batch_equals_loop(box_scene, cup):
    frame, _ = box_scene
    frames = [sy.add_noise(frame, 0.001, 0.02, seed=s) for s in range(3)]
    batched = mg.detect_suction_batch(frames, cup)
    for f, b in zip(frames, batched):
        single = mg.detect_suction(f, cup)
        np.testing.assert_array_equal(single.grasps.valid, b.grasps.valid)
        np.testing.assert_allclose(single.grasps.position, b.grasps.position, atol=1e-6)
        np.testing.assert_allclose(single.quality, b.quality, atol=1e-6)


def test_same_shape_does_not_recompile(box_scene, cup):
    frame, _ = box_scene
    mg.suction_grasps(frame, cup)
    compiled = ks.suction_batch._cache_size()
    noisy = sy.add_noise(frame, 0.001, seed=5)
    mg.suction_grasps(noisy, cup)
    mg.suction_grasps(noisy, mg.SuctionCup(diameter=0.03), c=0.8)   # traced settings
    assert ks.suction_batch._cache_size() == compiled


def test_camera_frame_without_pose(box_scene, cup):
    frame, _ = box_scene
    bare = mg.DepthFrame(frame.depth, frame.camera.with_pose(None), frame.mask)
    g = mg.suction_grasps(bare, cup).compact()
    assert g.frame == "camera"
    assert abs(g.position[0, 2] - (frame.camera.pose[2, 3] - TOP_Z)) < 0.002   # depth of the top
    assert _angle_deg(g.approach[0], [0, 0, 1]) < 3.0                           # into the image


def test_gripper_frames_are_right_handed(box_scene, cup):
    frame, _ = box_scene
    g = mg.suction_grasps(frame, cup).compact()
    r = g.rotation
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-5)
    np.testing.assert_allclose(r[:, :, 2], g.approach, atol=1e-6)
    np.testing.assert_allclose(np.cross(r[:, :, 2], r[:, :, 0]), r[:, :, 1], atol=1e-5)


@pytest.mark.parametrize("kwargs, name", [
    (dict(A=4), "A"), (dict(A=1), "A"), (dict(A=5.0), "A"), (dict(c=0.0), "c"), (dict(c=1.2), "c"),
    (dict(T=-1), "T"), (dict(T=2.5), "T"), (dict(top_k=0), "top_k"), (dict(floor=1.5), "floor"),
    (dict(normal_window=6), "normal_window"), (dict(top_k=64, max_candidates=32), "max_candidates"),
])
def test_bad_settings_name_the_argument(box_scene, kwargs, name):
    frame, _ = box_scene
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        mg.suction_grasps(frame, **kwargs)


@pytest.mark.parametrize("kwargs, name", [
    (dict(diameter=0.0), "diameter"), (dict(diameter=-0.02), "diameter"), (dict(vacuum=0), "vacuum"),
    (dict(lip_tolerance=float("nan")), "lip_tolerance"),
])
def test_bad_cup_names_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        mg.SuctionCup(**kwargs)


def test_bad_batches_name_the_argument(box_scene):
    frame, _ = box_scene
    small = sy.render(sy.overhead_camera(0.45, 160, 120, 200.0), [sy.Primitive("box", (0, 0, 0.03), (0.05, 0.04, 0.03))])[0]
    with pytest.raises(ValueError, match="^frames: expected"):
        mg.detect_suction_batch([frame, small])
    with pytest.raises(ValueError, match="^frames: expected"):
        mg.detect_suction_batch([])
    with pytest.raises(ValueError, match="^cup: expected"):
        mg.suction_grasps(frame, "cup")


def test_parallel_pruning_equals_sequential_greedy():
    rng = np.random.default_rng(0)
    for trial in range(5):
        pos = rng.uniform(0, 0.1, (64, 3)).astype(np.float32)
        valid = rng.random(64) < 0.8
        kept = np.asarray(ks.prune_by_distance(pos, valid, 0.02))
        greedy = []
        for i in range(64):
            if valid[i] and all(np.linalg.norm(pos[i] - pos[j]) >= 0.02 for j in greedy):
                greedy.append(i)
        assert list(np.flatnonzero(kept)) == greedy


@pytest.mark.parametrize("radius, seals", [(0.030, True), (0.016, False)])
def test_cup_seals_on_a_gentle_sphere_not_on_a_tight_one(cup, radius, seals):
    """Rim sag r - sqrt(r^2 - a^2) for the 10 mm cup radius a: 1.7 mm (R = 30 mm) < 3 mm lip
    tolerance < 3.5 mm (R = 16 mm)."""
    ball = sy.Primitive("sphere", (0.0, 0.0, radius), (radius,))
    frame, seg = scene(ball)
    g = mg.suction_grasps(frame, cup).compact()
    on_ball = [seg[int(v), int(u)] == 0 for u, v in g.uv]
    assert any(on_ball) == seals


def test_nan_depth_and_tiny_images_still_work(box_scene, cup):
    frame, _ = box_scene
    depth = frame.depth.copy()
    depth[0, 0] = np.nan
    depth[1, 1] = np.inf
    bare = mg.DepthFrame(depth, frame.camera)
    assert mg.remove_support(bare).mask.sum() > 1000                 # NaN does not poison the plane fit
    assert mg.suction_grasps(mg.remove_support(bare), cup).n_valid >= 1
    tiny = mg.DepthFrame(frame.depth[100:112, 150:162], mg.Camera(400.0, 400.0, 9.5, -0.5, 12, 12, frame.camera.pose))
    g = mg.suction_grasps(tiny, cup, ray_check=False, prune=False, top_k=8)
    assert len(g) == 8 and np.all(np.isnan(g.uv[~g.valid]))


@pytest.mark.parametrize("invalid_share", [0.5, 0.999, 1.0])
def test_two_stage_top_k_is_the_one_stage_top_k_with_ties(monkeypatch, invalid_share):
    """The candidates' top k in rows then over the rows' winners (the GPU path, forced here on the
    CPU) gives jax.lax.top_k's values and indices, ties (scores on a 0.01 grid) and -inf included."""
    import jax

    monkeypatch.setitem(ks.TOP_K_ROW, jax.default_backend(), 1000)
    rng = np.random.default_rng(0)
    x = np.round(rng.random(10_500), 2).astype(np.float32)     # 11 rows, the last one padded
    x[rng.random(x.size) < invalid_share] = -np.inf
    one_value, one_index = jax.lax.top_k(x, 256)
    two_value, two_index = ks.top_k_exact(x, 256)
    np.testing.assert_array_equal(np.asarray(two_value), np.asarray(one_value))
    np.testing.assert_array_equal(np.asarray(two_index), np.asarray(one_index))
    assert np.all(np.asarray(two_index) < x.size)
