"""Objects fixed in place (Scene.fixed) and trials with the grasped object's neighbours fixed
(TrialConfig.fix_neighbours, trials.neighbours): the bodies, the targets, the parts, the merge."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest
from trial_helpers import grasps as _grasps

import mjxgrasp as mg
from mjxgrasp.bench.rollout import small_trials
from mjxgrasp.trials.model import TrialLayout, prepared_model
from mjxgrasp.trials.mujoco_engine import plan_trials, run_trials
from mjxgrasp.trials.neighbours import approach_targets, target_parts
from mjxgrasp.trials.protocol import TrialConfig

DOWN = np.diag([1.0, -1.0, -1.0])          # approach straight down


@pytest.fixture(scope="module")
def two():
    """A box (object 0) and a can (object 1) on a table, cup grasps on the box's top (rows 0, 1,
    3), on the can's (row 2), and their copies; the short trial of the quick benchmark."""
    scene, cup, grasps, scales, config = small_trials(12)
    return scene, cup, grasps, scales, config.for_gripper(cup)


@pytest.fixture(scope="module")
def full_and_fixed(two):
    """MuJoCo C's outcomes of the small set on the full model and with the neighbours fixed."""
    scene, cup, grasps, scales, config = two
    return (run_trials(scene, grasps, cup, config, scales=scales),
            run_trials(scene, grasps, cup, replace(config, fix_neighbours=True), scales=scales))


def test_a_fixed_object_has_no_joint_and_stays_where_it_is_while_the_free_ones_settle():
    """A box held 5 cm above the table: fixed it stays there (settled), free it falls and comes to
    rest on the table (its centre at its half height)."""
    box = mg.Object.box((0.02, 0.02, 0.02), mass=0.1)
    poses = np.array([[0.0, 0.0, 0.07, 1, 0, 0, 0], [0.1, 0.0, 0.07, 1, 0, 0, 0]])
    scene = mg.Scene((box, box.with_name("other")), "table", poses).with_fixed([0])
    assert scene.fixed == (True, False)
    assert scene.model().nv == 6 and scene.to_mjcf().count("<freejoint") == 1
    settled = scene.settled()
    assert settled.fixed == (True, False)
    np.testing.assert_array_equal(settled.poses[0], poses[0])
    assert settled.poses[1, 2] == pytest.approx(0.02, abs=1e-3)
    assert settled.reordered([1, 0]).fixed == (False, True)


def test_bad_fixed_flags_name_the_argument():
    box = mg.Object.box((0.02, 0.02, 0.02))
    poses = np.array([[0.0, 0.0, 0.02, 1, 0, 0, 0]])
    with pytest.raises(ValueError, match="fixed.*1 bools"):
        mg.Scene((box,), "table", poses, fixed=(True, False))
    with pytest.raises(ValueError, match="fixed"):
        mg.Scene((box,), "table", poses, fixed=(1,))
    with pytest.raises(ValueError, match="indices.*from 0 to 0"):
        mg.Scene((box,), "table", poses).with_fixed([1])


def test_the_layout_reads_fixed_objects_from_their_bodies(two):
    """A target part's layout: object 0 free (its joint), the other fixed at its scene pose, at rest."""
    scene, cup, _, _, config = two
    part = scene.reordered([1, 0]).with_fixed([1])
    model, names = prepared_model(part, cup, config)
    layout = TrialLayout(model, names, 2)
    assert layout.object_free.tolist() == [True, False] and len(layout.object_q) == 7
    data = mujoco.MjData(model)
    data.qvel[layout.object_v] = 1.0
    mujoco.mj_forward(model, data)
    pose = layout.object_pose(np, data.qpos[None], data.xpos[None], data.xquat[None])[0]
    np.testing.assert_allclose(pose, part.poses, atol=1e-12)
    velocity = layout.object_velocity(np, data.qvel[None])[0]
    assert velocity[0].tolist() == [1.0, 1.0, 1.0] and velocity[1].tolist() == [0.0, 0.0, 0.0]


def test_the_target_is_the_first_object_the_approach_ray_meets_else_the_nearest(two):
    """Straight down onto the box (x = -0.06) and the can (x = 0.06); onto the table 5 cm beside
    the can: the can, nearer than the box; padding: none (with the first part, not simulated)."""
    scene = two[0]
    grasps = _grasps([[-0.06, 0.0, 0.04], [0.06, 0.0, 0.05], [0.06, 0.09, 0.01], [0.06, 0.0, 0.05]], DOWN,
                     valid=[True, True, True, False])
    assert approach_targets(scene, grasps, 0.05).tolist() == [0, 1, 1, -1]
    parts = target_parts(scene, grasps, TrialConfig(fix_neighbours=True))
    assert [p.rows.tolist() for p in parts] == [[0, 3], [1, 2]]
    assert [p.objects.tolist() for p in parts] == [[0, 1], [1, 0]]
    assert parts[1].scene.fixed == (False, True)
    (own,) = target_parts(scene, grasps.masked(np.zeros(4, bool)), TrialConfig(fix_neighbours=True))
    assert own.scene is scene and own.rows.tolist() == [0, 1, 2, 3]


def test_fixed_neighbours_keep_the_labels_and_the_scene_s_object_indices(two, full_and_fixed):
    """The box and the can are each held on their own part; the labels, the objects (the can is
    object 1 of the scene, object 0 of its part) and the lifted poses are the full model's."""
    full, fixed = full_and_fixed
    assert fixed.names == full.names and fixed.counts()["held"] >= 8
    np.testing.assert_array_equal(fixed.object, full.object)
    assert fixed.object[2] == 1
    np.testing.assert_allclose(fixed.final_pose[:, :3], full.final_pose[:, :3], atol=1e-3)


def test_evaluate_with_copies_splits_them_by_their_own_targets(two, full_and_fixed):
    """mg.evaluate with perturbed copies: the copies run on their own targets' parts and the
    robustness is the full model's."""
    scene, cup, grasps, _, config = two
    base = grasps.take(np.arange(4))
    kw = dict(backend="mujoco", perturb=mg.Perturbation(n=2), seed=3)
    full = mg.evaluate(scene, base, cup, config=config, **kw)
    fixed = mg.evaluate(scene, base, cup, config=replace(config, fix_neighbours=True), **kw)
    assert fixed.names == full.names and fixed.copies.names == full.copies.names
    np.testing.assert_array_equal(fixed.robustness, full.robustness)


def test_recorded_trials_run_on_the_full_model(two):
    scene, cup, grasps, _, config = two
    out = run_trials(scene, grasps.take(np.arange(3)), cup, replace(config, fix_neighbours=True), record=[2])
    (trace,) = out.traces
    assert trace.index == 2 and trace.qpos.shape[1] == prepared_model(scene, cup, config)[0].nq
    assert out.object[2] == 1


def test_object_index_is_every_trial_s_target(two):
    """With object_index the rays are not cast: every trial runs on that object's part."""
    scene, cup, grasps, _, config = two
    parts = target_parts(scene, grasps, replace(config, fix_neighbours=True), object_index=1)
    assert len(parts) == 1 and parts[0].objects.tolist() == [1, 0] and parts[0].object_index == 0
    out = run_trials(scene, grasps.take(np.arange(3)), cup, replace(config, fix_neighbours=True), object_index=1)
    assert out.object.tolist() == [1, 1, 1]


def test_bad_neighbour_settings_name_the_argument(two):
    scene, cup, grasps, _, config = two
    with pytest.raises(ValueError, match="fix_neighbours"):
        TrialConfig(fix_neighbours="yes")
    with pytest.raises(ValueError, match="fix_neighbours.*free_floating"):
        TrialConfig(fix_neighbours=True, free_floating=True)
    with pytest.raises(ValueError, match="config.*fix_neighbours=False"):
        plan_trials(scene, grasps, cup, replace(config, fix_neighbours=True))
    with pytest.raises(ValueError, match="grasps"):
        run_trials(scene, "grasps", cup, replace(config, fix_neighbours=True))
    from mjxgrasp.trials.worlds_engine import prepare_world_set, run_trials_worlds

    with pytest.raises(ValueError, match="^config: expected a trial with fix_neighbours=False.*run_trials_across"):
        run_trials_worlds([scene], [grasps], cup, replace(config, fix_neighbours=True))
    with pytest.raises(ValueError, match="^config: expected a trial with fix_neighbours=False"):
        prepare_world_set([scene], cup, replace(config, fix_neighbours=True))


def test_the_world_engine_runs_the_parts_of_every_scene_together(two, full_and_fixed):
    """The tray, and the same box and can swapped over (mirrored in x, in the other order), with
    the grasps mirrored: the parts with a box target share one structure group, those with a can
    target another, each world with its own fixed neighbour where its scene has it (MuJoCo Warp
    computes static geoms once, from world 0: WorldSet.static_poses); each tray gets the C
    engine's labels in its own object indices; each group run names the trays it holds."""
    pytest.importorskip("warp")
    from mjxgrasp.trials.worlds import WorldSet
    from mjxgrasp.trials.worlds_runner import run_trials_across

    scene, cup, grasps, scales, config = two
    mirror = np.diag([-1.0, 1.0, 1.0])
    poses = scene.poses[::-1] * [-1, 1, 1, 1, 1, 1, 1]
    swapped = mg.Scene(scene.objects[::-1], scene.support, poses)
    rotation = mirror @ grasps.rotation @ mirror
    mirrored = mg.GraspSet(grasps.position * [-1, 1, 1], rotation[:, :, 2], rotation, grasps.score, grasps.uv,
                           grasps.valid)
    fixed = replace(config, fix_neighbours=True)
    parts = [scene.with_fixed([1]), swapped.reordered([1, 0]).with_fixed([1])]      # the box free, the can fixed
    static = WorldSet.of(parts, cup, config).static_poses
    assert static is not None and np.ptp(static[1][:, :, 0], axis=0).max() == pytest.approx(0.12, abs=1e-6)
    runs = []
    outs = run_trials_across([scene, swapped], [grasps, mirrored], cup, fixed, scales=[scales, scales],
                             on_group=runs.append)
    full = full_and_fixed[0]
    assert outs[0].names == outs[1].names == full.names
    np.testing.assert_array_equal(outs[0].object, full.object)
    np.testing.assert_array_equal(outs[1].object, np.where(full.object >= 0, 1 - full.object, -1))
    assert len(runs) == 2 and all(r.scenes == (0, 1) for r in runs)
    assert sum(r.trials for r in runs) == 2 * len(grasps)


def test_three_objects_map_back_through_their_parts():
    """Box, can and a second box in a row; cup grasps straight down on each (targets 2, 0, 1, and
    a padding row): the outcomes' objects, labels and lifted positions are the full model's, so
    each part's object order (e.g. [2, 0, 1]) maps back, not its inverse."""
    scene = mg.Scene((mg.Object.box((0.03, 0.025, 0.02), mass=0.2, name="box"),
                      mg.Object.cylinder(0.03, 0.025, mass=0.15, name="can"),
                      mg.Object.box((0.025, 0.025, 0.015), mass=0.1, name="brick")), "table",
                     np.array([[-0.1, 0, 0.02, 1, 0, 0, 0], [0.0, 0, 0.025, 1, 0, 0, 0], [0.1, 0, 0.015, 1, 0, 0, 0]]))
    _, cup, _, _, config = small_trials(1)
    config = config.for_gripper(cup)
    grasps = _grasps([[0.1, 0.0, 0.03], [-0.1, 0.0, 0.04], [0.0, 0.0, 0.05], [0.0, 0.0, 0.05]], DOWN,
                     valid=[True, True, True, False])
    parts = target_parts(scene, grasps, replace(config, fix_neighbours=True))
    assert [p.objects.tolist() for p in parts] == [[0, 1, 2], [1, 0, 2], [2, 0, 1]]
    full = run_trials(scene, grasps, cup, config)
    fixed = run_trials(scene, grasps, cup, replace(config, fix_neighbours=True))
    assert full.object.tolist() == [2, 0, 1, -1] and fixed.object.tolist() == full.object.tolist()
    assert fixed.names == full.names and full.counts()["held"] == 3
    np.testing.assert_allclose(fixed.final_pose[:, :3], full.final_pose[:, :3], atol=1e-3)
    one = run_trials(scene, grasps, cup, replace(config, fix_neighbours=True), object_index=1)
    np.testing.assert_array_equal(one.final_pose[3], scene.poses[1])          # padding: object_index's pose


def test_fixed_objects_that_overlap_are_refused_and_fixed_scenes_are_not_split(two):
    box = mg.Object.box((0.02, 0.02, 0.02))
    with pytest.raises(ValueError, match="^poses: expected objects that do not interpenetrate"):
        mg.Scene((box, box.with_name("other")), "table",
                 np.array([[0, 0, 0.02, 1, 0, 0, 0], [0.03, 0, 0.02, 1, 0, 0, 0]]), fixed=(True, True))
    scene, cup, grasps, _, config = two
    with pytest.raises(ValueError, match=r"^scene: expected a scene without fixed objects.*\[1\] fixed"):
        run_trials(scene.with_fixed([1]), grasps, cup, replace(config, fix_neighbours=True))
