"""Sleeping in the trial model (TrialConfig.sleep): resting objects sleep until the gripper touches them."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from mjxgrasp.trials.mujoco_engine import _trajectories, run_trials
from mjxgrasp.trials.model import TrialLayout, prepared_model


def _sleeping(model, data, body) -> bool:
    return bool(data.tree_asleep[model.body_treeid[body]] >= 0)


@pytest.mark.parametrize("changes, on", [({}, True), ({"sleep": False}, False), ({"free_floating": True}, False),
                                         ({"fix_neighbours": True}, False)])
def test_sleep_is_on_for_trials_on_a_support_with_free_neighbours_only(small_set, changes, on):
    scene, cup, _, _, config = small_set
    model, names = prepared_model(scene, cup, replace(config, **changes))
    assert bool(model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP) is on
    if on:
        wrist_tree = model.body_treeid[model.body(names["wrist"]).id]
        assert model.tree_sleep_policy[wrist_tree] == mujoco.mjtSleepPolicy.mjSLEEP_AUTO_NEVER


def test_resting_objects_sleep_until_the_cup_touches_them(small_set):
    """The cup's own trajectory onto the box (grasp 0, the wrist waiting 0.2 s at the pre-grasp
    pose): both objects fall asleep while it waits; pressing the box wakes it, the can it never
    touches sleeps on, the wrist never sleeps."""
    scene, cup, grasps, _, config = small_set
    config = replace(config, settle_time=0.2)
    model, names = prepared_model(scene, cup, config)
    layout = TrialLayout(model, names, len(scene.objects))
    box, can = layout.object_body
    pos, quat = _trajectories(config, grasps.position[:1], grasps.rotation[:1])
    data = mujoco.MjData(model)
    data.qpos[layout.wrist_qadr:layout.wrist_qadr + 3], data.qpos[layout.wrist_qadr + 3:layout.wrist_qadr + 7] = \
        pos[0, 0], quat[0, 0]
    mujoco.mj_forward(model, data)
    end_settle, end_approach, end_close = (int(np.rint(t / config.timestep)) for t in config.boundaries()[1:4])
    box_awake = []
    for k in range(end_close):
        data.mocap_pos[layout.mocap], data.mocap_quat[layout.mocap] = pos[0, k], quat[0, k]
        mujoco.mj_step(model, data)
        if k == end_settle:
            assert _sleeping(model, data, box) and _sleeping(model, data, can)
        if k >= end_approach:
            box_awake.append(not _sleeping(model, data, box))
            assert _sleeping(model, data, can)
        assert not _sleeping(model, data, model.body(names["wrist"]).id)
    assert np.mean(box_awake) > 0.5


def test_labels_and_held_times_are_those_without_sleep(small_set):
    scene, cup, grasps, scales, config = small_set
    slept = run_trials(scene, grasps, cup, config, scales=scales, workers=1)
    awake = run_trials(scene, grasps, cup, replace(config, sleep=False), scales=scales, workers=1)
    assert slept.names == awake.names
    assert "held" in slept.names
    np.testing.assert_allclose(slept.time_held, awake.time_held, atol=2 * config.timestep)
