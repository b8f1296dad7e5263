"""The MuJoCo C engine for jaw trials: labels pinned by physics (friction limit, no contact, collision)."""

from __future__ import annotations

import numpy as np
import pytest
from trial_helpers import grasps as _grasps

import mjxgrasp as mg
from mjxgrasp.grippers import GRIPPER_OPTION
from mjxgrasp.outcomes import DROPPED, HELD, INVALID, NO_CONTACT, NONE, STILL_CLOSING
from mjxgrasp.trials.mujoco_engine import run_jaw_trials
from mjxgrasp.trials.model import trial_model
from mjxgrasp.trials.protocol import TrialConfig

G = 9.81
MU, HALF = 0.3, (0.02, 0.02, 0.02)              # a 40 mm cube of low friction
# Pads as slippery as the box: the pads' contacts take the pads' friction (priority), mu = 0.3.
JAW = mg.ParallelJaw.franka(pad_friction=MU)    # F = 70 N per pad
# Shake-free, so the lift's start is the largest acceleration the object feels. The Franka
# closes at 0.1 m/s: 80 mm -> 40 mm takes 0.4 s, so a 0.6 s close (shorter than the Franka's
# default 1.0 s, and too short to close on air: "still closing") is enough for the cube. The lift
# accelerates for 0.4 s (up to 0.8 m/s): a box only slightly too heavy slips by more than the
# pad's half length plus the box's half height (28.5 mm) during the ramp, so the label's
# transition sits at the onset of slip, m (g + a) = 2 mu F.
CONFIG = TrialConfig(shake=(), close_time=0.6, lift_acceleration=2.0, lift_speed=0.8, lift_height=0.2)


def _box_scene(mass: float, half=HALF, friction: float = MU) -> mg.Scene:
    box = mg.Object.box(half, mass=mass, friction=friction)
    return mg.Scene((box,), "table", np.array([[0.0, 0.0, half[2], 1.0, 0.0, 0.0, 0.0]]))


def test_trial_model_merges_gripper_and_options():
    scene = _box_scene(0.2)
    model, names = trial_model(scene, JAW)
    for role in ("target", "wrist", "left_pad", "right_pad", "actuator", "tcp"):
        assert names[role].startswith("gripper_")
    assert names["objects"] == ("object0_box",)
    assert model.body(names["target"]).mocapid[0] == 0
    np.testing.assert_allclose(model.actuator(names["actuator"]).ctrlrange, [0.0, JAW.stroke])
    assert model.opt.timestep == pytest.approx(float(GRIPPER_OPTION["timestep"]))
    assert model.opt.impratio == pytest.approx(float(GRIPPER_OPTION["impratio"]))
    assert model.geom("support_table").id >= 0
    np.testing.assert_allclose(model.qpos0[:7], scene.poses[0])      # the object first, at its settled pose


def test_friction_limit_transition_within_10_percent():
    """Held while m (g + a) < 2 mu F, dropped above: the label flips within 10% of m*."""
    a = CONFIG.lift_acceleration
    m_star = 2 * MU * JAW.force / (G + a)                           # 3.56 kg
    ratios = np.array([0.8, 0.9, 0.95, 1.05, 1.1, 1.2, 1.3])
    labels, slips = [], []
    for r in ratios:
        out = run_jaw_trials(_box_scene(r * m_star), _grasps([0.0, 0.0, HALF[2]]), JAW, CONFIG)
        assert out.reason[0] == NONE, out.names
        labels.append(int(out.label[0]))
        slips.append(float(out.slip[0]))
    labels = np.array(labels)
    assert set(labels) == {HELD, DROPPED}
    first_drop = int(np.argmax(labels == DROPPED))
    assert np.all(labels[:first_drop] == HELD) and np.all(labels[first_drop:] == DROPPED), labels   # one flip
    transition = 0.5 * (ratios[first_drop - 1] + ratios[first_drop])
    assert abs(transition - 1.0) <= 0.1, (ratios, labels)
    # and not the static limit 2 mu F / g (20% above m* at a = 2 m/s^2): the lift's acceleration counts
    assert ratios[first_drop] * m_star < 2 * MU * JAW.force / G
    assert slips[0] < 0.003                                         # well below the limit nothing slips


def test_held_box_metrics():
    out = run_jaw_trials(_box_scene(1.0), _grasps([0.0, 0.0, HALF[2]]), JAW, CONFIG)
    assert out.names == ["held"]
    b = CONFIG.boundaries()
    assert out.time_held[0] == pytest.approx(CONFIG.n_steps * CONFIG.timestep - b[3], abs=1e-9)
    assert 2 * JAW.force * 0.9 < out.peak_force[0] < 2 * JAW.force * 1.5     # two pads at 70 N, plus the first peak
    assert out.final_pose[0, 2] == pytest.approx(HALF[2] + CONFIG.lift_height, abs=0.005)
    assert out.slip[0] < 0.003


def test_no_contact_and_collision_are_invalid_not_dropped():
    scene = _box_scene(0.2)
    # closing on air 10 cm beside the box: the full close ends with the jaws shut on nothing
    beside = run_jaw_trials(scene, _grasps([0.1, 0.0, HALF[2]]), JAW, TrialConfig(shake=()))
    assert beside.names == ["invalid: no contact"] and beside.object.tolist() == [-1]     # touched nothing
    # in 0.6 s the Franka closes 60 of its 80 mm: its jaws are still moving when the close ends
    short = run_jaw_trials(scene, _grasps([0.1, 0.0, HALF[2]]), JAW, CONFIG)
    assert short.names == ["invalid: still closing"] and short.object.tolist() == [-1]
    # pre-grasp (5 cm back along the approach) puts the gripper inside a large box
    big = (0.06, 0.06, 0.04)
    inside = run_jaw_trials(_box_scene(0.5, big), _grasps([0.0, 0.0, big[2] - CONFIG.clearance]), JAW, CONFIG)
    assert inside.names == ["invalid: collision at pre-grasp"] and inside.object.tolist() == [-1]
    assert inside.slip[0] == 0 and inside.peak_force[0] == 0 and inside.time_held[0] == 0


def test_batch_rows_padding_and_bitwise_determinism():
    scene = _box_scene(1.0)
    grasps = _grasps([[0.0, 0.0, HALF[2]], [0.1, 0.0, HALF[2]], [0.0, 0.0, 0.0], [0.0, 0.003, HALF[2]]],
                     valid=np.array([True, True, False, True]))
    config = TrialConfig(shake=(), close_time=0.6)                 # a short trial, default lift
    first = run_jaw_trials(scene, grasps, JAW, config, workers=2)
    assert list(first.label) == [HELD, INVALID, INVALID, HELD]
    assert list(first.reason) == [NONE, STILL_CLOSING, NO_CONTACT, NONE]     # padding: no contact
    assert first.object.tolist() == [0, -1, -1, 0]                  # padding row 2: none
    again = run_jaw_trials(scene, grasps, JAW, config, workers=2)
    serial = run_jaw_trials(scene, grasps, JAW, config, workers=1)
    for name in ("label", "reason", "time_held", "slip", "peak_force", "final_pose", "object"):
        for other in (again, serial):
            assert np.array_equal(getattr(first, name), getattr(other, name)), name     # bitwise


def test_object_index_and_bad_arguments():
    scene = _box_scene(0.2)
    out = run_jaw_trials(scene, _grasps([0.0, 0.0, HALF[2]]), JAW, TrialConfig(shake=(), close_time=0.6),
                         object_index=0)
    assert out.names == ["held"]
    with pytest.raises(ValueError, match="object_index"):
        run_jaw_trials(scene, _grasps([0.0, 0.0, HALF[2]]), JAW, CONFIG, object_index=3)
    with pytest.raises(ValueError, match="workers"):
        run_jaw_trials(scene, _grasps([0.0, 0.0, HALF[2]]), JAW, CONFIG, workers=0)
    with pytest.raises(ValueError, match="gripper"):
        run_jaw_trials(scene, _grasps([0.0, 0.0, HALF[2]]), mg.SuctionCup(), CONFIG)
    with pytest.raises(ValueError, match="grasps"):
        run_jaw_trials(scene, np.zeros((1, 3)), JAW, CONFIG)


def test_explosion_is_invalid_unstable(monkeypatch):
    """An object faster than the speed limit marks the trial unstable (here: a limit below the lift speed)."""
    import mjxgrasp.trials.rules as rules

    monkeypatch.setattr(rules, "MAX_OBJECT_SPEED", 0.1)
    out = run_jaw_trials(_box_scene(1.0), _grasps([0.0, 0.0, HALF[2]]), JAW, CONFIG)
    assert out.names == ["invalid: unstable simulation"]


def test_outcomes_name_the_object_the_jaw_held():
    """Two boxes: a grasp on the second reports object 1 and its pose; one between them none."""
    boxes = tuple(mg.Object.box(HALF, mass=0.2, friction=MU, name=f"box{i}") for i in range(2))
    poses = np.array([[0.0, 0.0, HALF[2], 1.0, 0.0, 0.0, 0.0], [0.15, 0.0, HALF[2], 1.0, 0.0, 0.0, 0.0]])
    out = run_jaw_trials(mg.Scene(boxes, "table", poses), _grasps([[0.15, 0.0, HALF[2]], [0.075, 0.0, HALF[2]]]),
                         JAW, CONFIG)
    assert out.names == ["held", "invalid: still closing"] and out.object.tolist() == [1, -1]   # 0.6 s close
    assert out.final_pose[0, 0] == pytest.approx(0.15, abs=0.01)    # the held box, lifted
    assert out.final_pose[0, 2] > HALF[2] + 0.5 * CONFIG.lift_height
    assert out.to_records()[0]["object"] == 1


@pytest.mark.parametrize("jaw", [mg.ParallelJaw.franka(), mg.ParallelJaw()], ids=["franka", "default"])
def test_thin_plates_are_reached_from_the_full_opening(jaw):
    """10 and 18 mm plates standing on the table, grasped top-down across their thickness: the
    gripper's default close (stroke / speed + the settle time) reaches them from the full opening
    and holds them through the default lift and shake; a 0.6 s close ends with the jaws still
    moving (the Franka closes 60 of its 80 mm in 0.6 s)."""
    scene_of = {t: _box_scene(0.05, (t / 2, 0.04, 0.03), friction=0.5) for t in (0.010, 0.018)}
    tcp_depth = 0.06 - 0.5 * jaw.pad[0]                               # the pads cover the plate's top
    for thickness, scene in scene_of.items():
        grasp = _grasps([0.0, 0.0, tcp_depth])
        full = run_jaw_trials(scene, grasp, jaw)
        assert full.names == ["held"], (thickness, full.names)
        short = run_jaw_trials(scene, grasp, jaw, TrialConfig(close_time=0.6))
        assert short.names == ["invalid: still closing"], (thickness, short.names)
