"""The grasp-trial schedule: phases, set-points and the wrist trajectory."""

from __future__ import annotations

import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.trials.protocol import DEFAULT_CONFIG, Phase, TrialConfig, gripper_command, phase_at, wrist_target

TOP_DOWN = np.diag([1.0, -1.0, -1.0])           # x closing along world x, approach straight down
GRASP = np.array([0.1, -0.05, 0.06])


def _at(config, t):
    pos, rot = wrist_target(config, GRASP, TOP_DOWN, np.asarray(t, np.float32))
    return np.asarray(pos), np.asarray(rot)


def test_phases_in_order_and_durations():
    c = DEFAULT_CONFIG                                              # the default jaw's trial
    b = c.boundaries()
    assert np.all(np.diff(b) > 0) and c.duration == pytest.approx(b[-1])
    assert b[2] - b[1] == pytest.approx(c.clearance / c.approach_speed)
    assert c.n_steps == int(np.ceil(c.duration / c.timestep))
    mids = (b[:-1] + b[1:]) / 2
    assert list(np.asarray(phase_at(c, mids))) == [Phase.PREGRASP, Phase.APPROACH, Phase.CLOSE, Phase.LIFT,
                                                     Phase.SHAKE, Phase.HOLD]
    assert int(phase_at(c, b[-1] + 1)) == Phase.DONE
    assert 2.0 < c.duration < 3.0                                   # 2-3 s trials by default


def test_wrist_path_pregrasp_contact_lift_and_rest():
    c = TrialConfig(press=0.0, close_time=0.6)
    b = c.boundaries()
    pos, rot = _at(c, [0.0, b[2], (b[2] + b[3]) / 2, b[4], b[-1]])
    np.testing.assert_allclose(pos[0], GRASP + [0, 0, c.clearance], atol=1e-6)     # backed off, above
    np.testing.assert_allclose(pos[1], GRASP, atol=1e-6)                           # at the grasp
    np.testing.assert_allclose(pos[2], GRASP, atol=1e-6)                           # still while closing
    np.testing.assert_allclose(pos[3], GRASP + [0, 0, c.lift_height], atol=1e-6)   # lifted
    np.testing.assert_allclose(pos[4], GRASP + [0, 0, c.lift_height], atol=1e-5)   # shake ends at rest
    np.testing.assert_allclose(rot[4], TOP_DOWN, atol=1e-5)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-5)


def test_lift_starts_with_the_configured_acceleration():
    c = TrialConfig(lift_acceleration=3.0, lift_speed=0.3, press=0.0, close_time=0.6)
    b = c.boundaries()
    dt = 1e-3
    z = _at(c, b[3] + np.array([0.0, dt, 2 * dt]))[0][:, 2]
    assert (z[2] - 2 * z[1] + z[0]) / dt ** 2 == pytest.approx(3.0, rel=0.05)
    v_end = np.diff(_at(c, b[4] - np.array([2 * dt, dt]))[0][:, 2])[0] / dt
    assert v_end == pytest.approx(0.3, rel=0.02)


def test_shake_peak_acceleration_matches_its_sinusoid():
    c = TrialConfig(press=0.0, close_time=0.6)
    step = c.shake[0]
    t = np.linspace(c.boundaries()[4], c.boundaries()[4] + 1 / step.frequency, 201)   # float32 poses: coarse steps
    z = _at(c, t)[0][:, 2]
    acc = np.gradient(np.gradient(z, t), t)
    assert np.abs(acc).max() == pytest.approx(step.amplitude * (2 * np.pi * step.frequency) ** 2, rel=0.05)


def test_free_floating_lifts_against_the_approach():
    c = TrialConfig(free_floating=True, press=0.0, close_time=0.6)
    side = np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])          # columns: approach (z) along +x
    pos, _ = wrist_target(c, GRASP, side, np.float32(c.boundaries()[4]))
    np.testing.assert_allclose(np.asarray(pos), GRASP - [c.lift_height, 0, 0], atol=1e-6)


def test_gripper_closes_at_the_close_phase():
    c = TrialConfig(press=0.0, close_time=0.6)
    b = c.boundaries()
    assert list(np.asarray(gripper_command(c, [b[2] - 1e-3, b[2] + 1e-3, b[-1]]))) == [0.0, 1.0, 1.0]


@pytest.mark.parametrize("kwargs, name", [
    (dict(clearance=0.0), "clearance"), (dict(lift_speed=-1), "lift_speed"), (dict(timestep=float("nan")), "timestep"),
    (dict(shake=(("w", "translate", 0.01, 2.0, 1),)), "shake"), (dict(shake=(("z", "translate", 0.01, 2.0, 0),)), "shake"),
    (dict(grip_window=0.0), "grip_window"), (dict(grip_window=-0.01), "grip_window"),
    (dict(leak_window=0.0), "leak_window"), (dict(sleep="yes"), "sleep"), (dict(free_floating=1), "free_floating"),
    (dict(timestep=0.06), "timestep"),                                  # longer than the 50 ms settle phase
    (dict(shake=[("x", "translate", 0.01)]), "shake"),
    (dict(close_time=0.0), "close_time"), (dict(close_time="1 s"), "close_time"),
    (dict(ccd_iterations=0), "ccd_iterations"), (dict(ccd_iterations=12.5), "ccd_iterations"),
    (dict(ccd_iterations=True), "ccd_iterations"), (dict(solver_tolerance=0.0), "solver_tolerance"),
    (dict(solver_tolerance=float("inf")), "solver_tolerance"), (dict(solver_tolerance="1e-6"), "solver_tolerance"),
])
def test_bad_configs_name_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        TrialConfig(**kwargs)


def test_grip_and_leak_windows_are_whole_numbers_of_steps_at_least_one():
    assert TrialConfig().grip_window_steps == 10                        # 20 ms of 2 ms steps
    assert TrialConfig(grip_window=0.005).grip_window_steps == 3         # rounded up
    assert TrialConfig(grip_window=1e-4).grip_window_steps == 1
    assert TrialConfig(timestep=0.001, grip_window=0.02).grip_window_steps == 20
    assert TrialConfig(leak_window=0.011).leak_window_steps == 6


def test_config_from_dict_rejects_unknown_keys():
    assert TrialConfig.from_dict({"lift_height": 0.2}).lift_height == 0.2
    with pytest.raises(ValueError, match=r"^trial: expected .*unknown keys \['lift'\]"):
        TrialConfig.from_dict({"lift": 0.2})


def test_press_moves_the_target_past_the_grasp_during_close():
    c = TrialConfig(press=0.002, close_time=0.6)
    b = c.boundaries()
    pos, _ = _at(c, [b[2], b[2] + 0.5 * c.press / c.approach_speed, b[3] - 1e-3])
    np.testing.assert_allclose(pos[:, 2], GRASP[2] - np.array([0.0, 0.001, 0.002]), atol=1e-6)
    with pytest.raises(ValueError, match="^press: expected"):
        TrialConfig(press=-0.001)


def test_an_unset_press_is_the_grippers():
    """``press=None``: 2 mm for a cup (a config written for a longer hold still seals), 0 for a
    jaw; a set press is kept; the wrist path needs it set."""
    from mjxgrasp.trials.protocol import SUCTION_PRESS

    c = TrialConfig(hold_time=0.5)
    assert c.press is None
    assert c.for_gripper(mg.SuctionCup()).press == SUCTION_PRESS == 0.002
    assert c.for_gripper(mg.ParallelJaw()).press == 0.0
    assert c.for_gripper(mg.SuctionCup()).hold_time == 0.5
    assert TrialConfig(press=0.0, close_time=0.6).for_gripper(mg.SuctionCup()).press == 0.0
    with pytest.raises(ValueError, match=r"^config.press: expected a number of metres"):
        wrist_target(c, GRASP, TOP_DOWN, np.float32(0.0))


def test_an_unset_close_is_the_grippers():
    """``close_time=None``: a jaw's travel from fully open at its speed plus the settle time, a
    cup's fixed close; a set value is kept; the schedule needs it set."""
    from mjxgrasp.trials.protocol import GRIP_SETTLE_TIME, SUCTION_CLOSE_TIME

    c = TrialConfig(hold_time=0.5)
    assert c.close_time is None and not c.resolved
    franka = c.for_gripper(mg.ParallelJaw.franka())
    assert franka.close_time == pytest.approx(0.08 / 0.1 + GRIP_SETTLE_TIME) and franka.resolved
    assert c.for_gripper(mg.ParallelJaw.robotiq_2f85()).close_time == pytest.approx(0.085 / 0.15 + GRIP_SETTLE_TIME)
    assert c.for_gripper(mg.SuctionCup()).close_time == SUCTION_CLOSE_TIME
    assert TrialConfig(close_time=0.3).for_gripper(mg.ParallelJaw()).close_time == 0.3
    with pytest.raises(ValueError, match=r"^config.close_time: expected seconds"):
        c.boundaries()
    with pytest.raises(ValueError, match=r"^timestep: expected"):          # checked once the close is known
        TrialConfig(timestep=0.04, settle_time=0.1, clearance=0.1, hold_time=0.5, shake=(),
                    close_time=0.01)
