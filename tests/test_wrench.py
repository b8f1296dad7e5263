"""The wrench check (mjxgrasp.candidates.wrench): objects estimated from depth as columns above
the support, the cup's margin against their weight, the reordering, and the simulated trials
that the margin's sign should predict."""

from __future__ import annotations

import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.candidates.wrench import (DEFAULT_FRICTION, DEFAULT_LOAD_FACTOR, GRAVITY, ObjectEstimates,
                                        estimate_objects, rank_by_wrench, wrench_margin)
from mjxgrasp.trials.mujoco_engine import run_trials
from mjxgrasp.trials.protocol import DEFAULT_SHAKE, TrialConfig

# full sizes (m) of the two blocks: a low one and a tall one beside it
LOW, TALL = np.array([0.10, 0.08, 0.04]), np.array([0.06, 0.06, 0.12])


def _blocks(masses, gap: float) -> mg.Scene:
    """The low block at x = -0.06 and the tall one ``gap`` metres to its +x side, on a table."""
    objects = (mg.Object.box(tuple(LOW / 2), mass=masses[0], name="low"),
               mg.Object.box(tuple(TALL / 2), mass=masses[1], name="tall"))
    x_tall = -0.06 + LOW[0] / 2 + gap + TALL[0] / 2
    poses = np.array([[-0.06, 0.0, LOW[2] / 2, 1, 0, 0, 0], [x_tall, 0.0, TALL[2] / 2, 1, 0, 0, 0]])
    return mg.Scene(objects, "table", poses).settled()


def _uv(camera: mg.Camera, world: np.ndarray) -> np.ndarray:
    """(N, 2) pixel (column, row) of world points."""
    inv = np.linalg.inv(camera.pose)
    p = world @ inv[:3, :3].T + inv[:3, 3]
    return np.stack([camera.fx * p[:, 0] / p[:, 2] + camera.cx, camera.fy * p[:, 1] / p[:, 2] + camera.cy], -1)


def _top_grasps(scene: mg.Scene, camera: mg.Camera, offsets=((0.0, 0.0), (0.0, 0.0))) -> mg.GraspSet:
    """Straight-down grasps on each block's top face, ``offsets[i]`` (x, y) metres from its centre."""
    tops = np.array([[p[0] + d[0], p[1] + d[1], p[2] + size[2] / 2]
                     for p, size, d in zip(scene.poses, (LOW, TALL), offsets)])
    return mg.GraspSet(position=tops, approach=np.tile([0.0, 0.0, -1.0], (len(tops), 1)), uv=_uv(camera, tops))


@pytest.fixture(scope="module")
def touching():
    """The two blocks touching (1 mm apart), noise-free frame, support removed: (scene, removal)."""
    scene = _blocks((0.3, 0.3), 0.001)
    frame = scene.render_depth(scene.default_camera())
    return scene, mg.support_removal(mg.DepthFrame(frame.depth, frame.camera)), frame


def test_two_touching_blocks_are_two_columns_of_their_volume(touching):
    """The 80 mm step between the blocks separates them although they touch; each region's
    volume is its block's to within 10% (its lowest millimetres are removed with the support, the
    tall block's visible sides add columns), its centre of mass within 5 mm of the block's."""
    scene, removal, frame = touching
    est = estimate_objects(removal.frame, removal.plane, density=1000.0)
    assert len(est.mass) == 2
    for i, size in enumerate((LOW, TALL)):
        regions = est.labels[(frame.segmentation == i) & (est.labels >= 0)]
        mine = np.bincount(regions).argmax()
        assert np.mean(regions == mine) > 0.99, scene.objects[i].name
        np.testing.assert_allclose(est.mass[mine], 1000.0 * np.prod(size), rtol=0.1)
        center = mg.camera.transform_points(frame.camera.pose, est.center[mine])
        np.testing.assert_allclose(center, scene.poses[i, :3], atol=0.005)
    heavier = estimate_objects(removal.frame, removal.plane, density=2500.0)
    np.testing.assert_allclose(heavier.mass, 2.5 * est.mass)


def test_the_default_load_is_the_default_trials_peak():
    """1.4 g: the shake's largest translation (6 mm at 4 Hz: 3.8 m/s^2) over the lift's start."""
    peak = max([s.amplitude * (2 * np.pi * s.frequency) ** 2 for s in DEFAULT_SHAKE if s.kind == "translate"]
               + [TrialConfig().lift_acceleration])
    assert 1 + peak / GRAVITY <= DEFAULT_LOAD_FACTOR < 1 + peak / GRAVITY + 0.05


def _estimate(mass: float) -> ObjectEstimates:
    """One object of ``mass`` kg whose centre of mass is 50 mm below the origin, camera looking
    straight down (up = -z in the camera frame), every pixel its."""
    return ObjectEstimates(np.zeros((4, 4), np.int32), np.array([mass]), np.array([[0.0, 0.0, 0.05]]),
                           np.array([0.0, 0.0, -1.0]))


def test_margins_are_the_contact_models_closed_forms():
    """Top grasp over the centre of mass: 1 - P / V (P = m k g); 12 mm off it the moment adds
    P d / r; side grasps level with the centre of mass, d from it: the shear P / mu or the moment
    P d / r, whichever asks more of the pull (d = 10 mm: the shear, d = 40 mm: the moment)."""
    cup = mg.SuctionCup(diameter=0.03)
    m, v, r = 0.8, cup.max_pull, cup.radius
    load = m * DEFAULT_LOAD_FACTOR * GRAVITY
    grasps = mg.GraspSet(position=np.array([[0.0, 0.0, 0.0], [0.012, 0.0, 0.0], [-0.01, 0.0, 0.05],
                                            [-0.04, 0.0, 0.05]]),
                         approach=np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
                         uv=np.ones((4, 2)), frame="camera")
    margin = wrench_margin(grasps, _estimate(m), cup)
    np.testing.assert_allclose(margin, [1 - load / v, 1 - load * (1 + 0.012 / r) / v,
                                        1 - load / (DEFAULT_FRICTION * v), 1 - load * 0.04 / r / v], atol=1e-9)
    heavy = wrench_margin(grasps, _estimate(3.5), cup)
    assert np.all(heavy < 0)             # a 48 N load on the 42 N pull
    no_pixel = mg.GraspSet(position=np.zeros((1, 3)), approach=[[0.0, 0.0, 1.0]], frame="camera")
    assert np.isnan(wrench_margin(no_pixel, _estimate(m), cup)[0])


def test_the_margins_sign_is_what_the_simulated_cup_does():
    """20 mm cup (18.8 N) straight down on the blocks' tops: the 0.3 kg tall block over its
    centre holds (margin > 0); the 0.6 kg low block 35 mm off its centre (8 N of load, levered
    3.5 lip radii) peels; the 1.7 kg low block over its centre weighs 16.7 N, under the pull,
    but the lift and shake ask for 1.4 times that (margin < 0) and the cup drops it."""
    cup = mg.SuctionCup(diameter=0.02)
    outcomes = []
    for masses, offsets in (((0.6, 0.3), ((-0.035, 0.0), (0.0, 0.0))), ((1.7, 0.3), ((0.0, 0.0), (0.0, 0.0)))):
        scene = _blocks(masses, 0.03)
        frame = scene.render_depth(scene.default_camera())
        removal = mg.support_removal(mg.DepthFrame(frame.depth, frame.camera))
        density = np.array(masses) / np.array([np.prod(LOW), np.prod(TALL)])
        grasps = _top_grasps(scene, frame.camera, offsets)
        margin = [wrench_margin(grasps.take([i]), estimate_objects(removal.frame, removal.plane, density=d), cup,
                                frame.camera.pose)[0] for i, d in enumerate(density)]
        outcomes.append((np.sign(margin), run_trials(scene, grasps, cup).names))
    for signs, names in outcomes:
        assert list(signs) == [-1, 1] and names == ["dropped", "held"], outcomes


def test_candidates_that_carry_their_object_come_first():
    g = mg.GraspSet(position=np.zeros((6, 3)), approach=np.tile([0.0, 0.0, -1.0], (6, 1)),
                    score=np.arange(6, 0, -1.0), valid=np.array([True] * 5 + [False]))
    ranked = rank_by_wrench(g, np.array([-0.5, 0.2, np.nan, 0.1, -0.1, 0.9]))
    np.testing.assert_array_equal(ranked.score, [5, 3, 2, 6, 4, 1])
    assert list(ranked.valid) == [True] * 5 + [False]


def test_bad_inputs_are_named(touching):
    _, removal, frame = touching
    est = estimate_objects(removal.frame, removal.plane)
    grasps = _top_grasps(touching[0], frame.camera)
    cup = mg.SuctionCup()
    with pytest.raises(ValueError, match="^support: expected an mjxgrasp.SupportPlane"):
        estimate_objects(removal.frame, None)
    with pytest.raises(ValueError, match="^density: expected"):
        estimate_objects(removal.frame, removal.plane, density=0.0)
    with pytest.raises(ValueError, match="^max_step: expected"):
        estimate_objects(removal.frame, removal.plane, max_step=-1.0)
    with pytest.raises(ValueError, match="^pose: expected the camera's"):
        wrench_margin(grasps, est, cup)
    with pytest.raises(ValueError, match="^cup: expected an mjxgrasp.SuctionCup"):
        wrench_margin(grasps, est, mg.ParallelJaw(), frame.camera.pose)
    for key in ("load_factor", "friction"):
        with pytest.raises(ValueError, match=f"^{key}: expected"):
            wrench_margin(grasps, est, cup, frame.camera.pose, **{key: 0.0})
    with pytest.raises(ValueError, match=r"^margin: expected an array of shape \(2,\)"):
        rank_by_wrench(grasps, np.zeros(3))
