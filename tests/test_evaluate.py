"""mg.evaluate on the MuJoCo C engine: perturbation copies, robustness, seeds, free-floating trials."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from trial_helpers import box_scene, grasps

import mjxgrasp as mg
from mjxgrasp.outcomes import HELD
from mjxgrasp.trials.protocol import TrialConfig

HALF = (0.02, 0.02, 0.02)
JAW = mg.ParallelJaw.franka(pad_friction=0.3)          # 2 mu F = 42 N
CONFIG = TrialConfig(shake=(), settle_time=0.01, clearance=0.02, close_time=0.5, lift_speed=0.5, lift_height=0.05,
                     hold_time=0.05)
TOP = [0.0, 0.0, HALF[2]]


def test_perturbation_checks_its_arguments():
    for bad in (dict(n=0), dict(n=1.5), dict(pose=(0.01,)), dict(pose=(-0.01, 0.0)), dict(friction=1.0),
                dict(mass=-0.1), dict(vacuum="a")):
        name = next(iter(bad))
        with pytest.raises(ValueError, match=name):
            mg.Perturbation(**bad)


def test_copies_are_seeded_padded_and_within_their_ranges():
    p = mg.Perturbation(n=50, pose=(0.004, 0.05), friction=0.2, mass=0.3, vacuum=0.1)
    base = grasps([TOP, [0.1, 0.0, 0.02]], valid=np.array([True, False]))
    copies, scales = p.draw(base, seed=3)
    assert len(copies) == 100 and scales.shape == (100, 3)
    assert not copies.valid[50:].any() and copies.valid[:50].all()        # copies of padding stay padding
    shift = copies.position[:50] - base.position[0]
    assert 0.003 < np.std(shift) < 0.005                                   # the 4 mm standard deviation
    r = copies.rotation[:50].astype(np.float64)
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-5)
    np.testing.assert_allclose(copies.approach, copies.rotation[:, :, 2], atol=1e-6)
    tilt = np.degrees(np.arccos(np.clip(-copies.approach[:50, 2], -1, 1)))
    assert 0.5 < np.median(tilt) < 6.0                                     # rotations of ~3 degrees
    for column, span in enumerate((0.2, 0.3, 0.1)):
        assert np.all(np.abs(scales[:, column] - 1) <= span)
    again, again_scales = p.draw(base, seed=3)
    np.testing.assert_array_equal(again.position, copies.position)
    np.testing.assert_array_equal(again_scales, scales)
    other, _ = p.draw(base, seed=4)
    assert not np.allclose(other.position[:50], copies.position[:50])


def test_robustness_and_bitwise_seeds():
    """A centred grasp on a light box stays held under small perturbations; a box beyond the
    friction limit (2 mu F = 42 N < 5 kg x g) is dropped by every copy; same seed, same bits."""
    perturb = mg.Perturbation(n=3, pose=(0.002, 0.02))
    light = mg.evaluate(box_scene(HALF, 0.3, friction=0.3), grasps([TOP]), JAW, backend="mujoco", perturb=perturb, seed=1,
                        config=CONFIG, workers=1)
    assert light.names == ["held"] and len(light.copies) == 3
    assert light.robustness[0] == pytest.approx(np.mean(light.copies.label == HELD)) and light.robustness[0] == 1.0
    heavy = mg.evaluate(box_scene(HALF, 5.0, friction=0.3), grasps([TOP]), JAW, backend="mujoco", perturb=perturb, seed=1,
                        config=CONFIG, workers=1)
    assert heavy.names == ["dropped"] and heavy.robustness[0] == 0.0
    again = mg.evaluate(box_scene(HALF, 0.3, friction=0.3), grasps([TOP]), JAW, backend="mujoco", perturb=perturb, seed=1,
                        config=CONFIG, workers=2)
    for field in ("label", "reason", "time_held", "slip", "peak_force", "final_pose"):
        np.testing.assert_array_equal(getattr(again.copies, field), getattr(light.copies, field))
    other = mg.evaluate(box_scene(HALF, 0.3, friction=0.3), grasps([TOP]), JAW, backend="mujoco", perturb=perturb, seed=2,
                        config=CONFIG, workers=1)
    assert not np.array_equal(other.copies.final_pose, light.copies.final_pose)


def test_padding_rows_and_an_empty_set_with_perturbation():
    """Padding rows have no robustness (NaN; None in the records, valid strict JSON); an empty
    set gives empty outcomes, as without perturbation."""
    import json

    perturb, scene = mg.Perturbation(n=2), box_scene(HALF, 0.3, friction=0.3)
    padded = mg.evaluate(scene, grasps([TOP], valid=np.array([False])), JAW, backend="mujoco", perturb=perturb,
                         config=CONFIG, workers=1)
    assert padded.names == ["invalid: no contact"] and np.isnan(padded.robustness[0])
    records = padded.to_records()
    assert records[0]["robustness"] is None and json.loads(json.dumps(records, allow_nan=False)) == records
    empty = mg.evaluate(scene, grasps([TOP]).take(np.arange(0)), JAW, backend="mujoco", perturb=perturb,
                        config=CONFIG, workers=1)
    assert len(empty) == 0 and empty.robustness.shape == (0,) and len(empty.copies) == 0

def test_friction_scale_moves_the_friction_limit():
    """2 kg needs 2 x 0.3 x 70 N > 2 kg (g + a): held at mu = 0.3; at half the friction it slips."""
    from mjxgrasp.trials.mujoco_engine import run_trials

    out = run_trials(box_scene(HALF, 2.0, friction=0.3), grasps([TOP, TOP]), JAW, CONFIG, scales=[[1.0, 1.0, 1.0], [0.5, 1.0, 1.0]])
    assert out.names == ["held", "dropped"]
    with pytest.raises(ValueError, match="scales"):
        run_trials(box_scene(HALF, 2.0, friction=0.3), grasps([TOP]), JAW, CONFIG, scales=[[0.0, 1.0, 1.0]])


def test_free_floating_grasp_from_below_is_held_and_lifts_against_the_approach():
    """No support: a grasp from below (inside the table on a support) holds the box, which moves
    along -approach (down) by the lift height."""
    below = np.diag([1.0, 1.0, 1.0])                       # approach +z, from under the box
    scene = box_scene(HALF, 0.3, friction=0.3)
    floating = replace(CONFIG, free_floating=True)
    out = mg.evaluate(scene, grasps([TOP[:2] + [HALF[2]]], rotation=below), JAW, backend="mujoco", config=floating,
                      workers=1)
    assert out.names == ["held"]
    assert out.final_pose[0, 2] == pytest.approx(HALF[2] - CONFIG.lift_height, abs=0.01)
    on_table = mg.evaluate(scene, grasps([TOP[:2] + [HALF[2]]], rotation=below), JAW, backend="mujoco", config=CONFIG,
                           workers=1)
    assert on_table.names == ["invalid: collision at pre-grasp"]


def test_evaluate_names_bad_arguments():
    scene, g = box_scene(HALF, 0.3, friction=0.3), grasps([TOP])
    for kwargs, name in ((dict(backend="bullet"), "backend"), (dict(perturb=3), "perturb"), (dict(seed=-1), "seed")):
        with pytest.raises(ValueError, match=name):
            mg.evaluate(scene, g, JAW, **kwargs)
    with pytest.raises(ValueError, match="grasps"):
        mg.evaluate(scene, np.zeros((1, 3)), JAW)
    with pytest.raises(ValueError, match="gripper"):
        mg.evaluate(scene, g, "franka", backend="mujoco")
    for backend, kwargs in (("mujoco", dict(impl="foo")), ("mujoco", dict(batch_size=-3)), ("mjx", dict(workers=2))):
        name = next(iter(kwargs))                       # the other engine's option would be ignored
        with pytest.raises(ValueError, match=rf"^{name}: expected None with backend='{backend}'"):
            mg.evaluate(scene, g, JAW, backend=backend, **kwargs)
    with pytest.raises(ValueError, match=r"^scene: expected a scene with at least one object"):
        mg.evaluate(mg.Scene((), "table", np.zeros((0, 7))), g, JAW, backend="mujoco")
    assert mg.Perturbation(pose=(np.float32(0.01), np.float32(0.1))).pose == pytest.approx((0.01, 0.1))


@pytest.mark.parametrize("label, reason, name", [([7], [0], "label"), ([2], [9], "reason"), ([0.5], [0], "label")])
def test_outcomes_take_only_known_codes(label, reason, name):
    fields = dict(time_held=[0.0], slip=[0.0], peak_force=[0.0], final_pose=np.zeros((1, 7)), object=np.array([0]))
    with pytest.raises(ValueError, match=rf"^{name}: expected integer codes 0 to"):
        mg.Outcomes(label=np.asarray(label), reason=np.asarray(reason), **fields)


def test_grasps_from_4x4_poses_run_like_their_grasp_set():
    """A flange pose 0.1034 m above the TCP (the Franka hand's offset) gives the same trial."""
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = np.array(TOP) + [0.0, 0.0, 0.1034]
    from_pose = mg.GraspSet.from_poses(pose[None], tcp_offset=0.1034)
    np.testing.assert_allclose(from_pose.position[0], TOP, atol=1e-6)
    out = mg.evaluate(box_scene(HALF, 0.3, friction=0.3), from_pose, JAW, backend="mujoco", config=CONFIG, workers=1)
    assert out.names == ["held"]


def test_free_floating_release_and_gravity():
    """release="close_start": the box is free while the jaws close, so an off-centre grasp (the
    left pad 14 mm from the box's left face, the right pad 26 mm from its right face; a Franka's
    fingers move together) pushes it until both pads touch; held until closed ("closed"), it
    cannot move before the lift. Without gravity a box nothing touches floats where it was."""
    scene = box_scene(HALF, 0.3, friction=0.3)
    off = grasps([[0.006, 0.0, HALF[2]], [0.2, 0.0, HALF[2]]])           # the second: far beside the box
    config = replace(CONFIG, free_floating=True, close_time=1.0)
    labels, moved = {}, {}
    for release in ("closed", "close_start"):
        out = mg.evaluate(scene, off, JAW, backend="mujoco", workers=1, record=[0],
                          config=replace(config, release=release, gravity=False))
        trace = out.traces[0]
        close = np.flatnonzero(trace.phase == 2)                         # Phase.CLOSE
        moved[release] = np.abs(trace.object_poses[close[-1], 0, 0] - trace.object_poses[close[0], 0, 0])
        labels[release] = out.names
        np.testing.assert_allclose(out.final_pose[1, :3], scene.poses[0, :3], atol=1e-6)   # floated, untouched
    assert moved["closed"] < 1e-9 and moved["close_start"] == pytest.approx(0.006, abs=0.002)
    assert labels["closed"][0] == labels["close_start"][0] == "held"
    # with gravity the untouched box falls from the close's start until the trial stops at its end
    fall = mg.evaluate(scene, off.take([1]), JAW, backend="mujoco", workers=1,
                       config=replace(config, release="close_start"))
    assert fall.names == ["invalid: no contact"]
    assert scene.poses[0, 2] - fall.final_pose[0, 2] == pytest.approx(0.5 * 9.81 * config.close_time**2, rel=0.02)
    with pytest.raises(ValueError, match="^release: expected"):
        replace(CONFIG, release="close_start")                          # on a support objects rest
    with pytest.raises(ValueError, match="^gravity: expected"):
        replace(CONFIG, gravity=False)
