"""The argument checks and pre-simulation outcomes that both engines' ``run_trials`` share."""

from __future__ import annotations

import numpy as np

from .._checks import fail
from ..grasps import GraspSet
from ..grippers import check_gripper
from ..outcomes import INVALID, NO_CONTACT
from ..world.scene import Scene
from .protocol import TrialConfig

__all__ = ["check_batch_size", "check_per_scene", "check_scales", "check_trial_args", "checked_inputs", "one_model",
           "trial_config", "unsimulated"]


def check_trial_args(scene, grasps, config, object_index) -> None:
    """The argument checks every engine's trial runner shares (ValueError naming the argument)."""
    if not isinstance(scene, Scene):
        fail("scene", "an mjxgrasp.Scene", type(scene).__name__)
    if not len(scene.objects):
        fail("scene", "a scene with at least one object to grasp", "no objects")
    if not isinstance(grasps, GraspSet):
        fail("grasps", "an mjxgrasp.GraspSet", type(grasps).__name__)
    if not isinstance(config, TrialConfig):
        fail("config", "an mjxgrasp.trials.protocol.TrialConfig", type(config).__name__)
    if grasps.frame != "world":
        fail("grasps", 'grasps in the "world" frame', f'frame "{grasps.frame}"')
    if object_index is not None and (isinstance(object_index, bool) or not isinstance(object_index, (int, np.integer))
                                     or not 0 <= object_index < len(scene.objects)):
        fail("object_index", f"None or an index from 0 to {len(scene.objects) - 1}", repr(object_index))


def one_model(config: TrialConfig, splitter: str) -> TrialConfig:
    """``config`` for a runner of one trial model per scene: refused (naming it) with
    ``fix_neighbours``, which ``splitter`` (the function to call instead) applies by splitting the
    trials into their targets' parts (:mod:`mjxgrasp.trials.neighbours`)."""
    if config.fix_neighbours:
        fail("config", f"a trial with fix_neighbours=False (it needs one model per target: {splitter} splits the "
             "trials by target)", "fix_neighbours=True")
    return config


def check_scales(scales, n: int) -> np.ndarray:
    """Per-trial (friction, mass, vacuum) factors as an (n, 3) float64 array (ones for None)."""
    if scales is None:
        return np.ones((n, 3))
    arr = np.asarray(scales, np.float64)
    if arr.shape != (n, 3) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        fail("scales", f"an ({n}, 3) array of finite factors > 0 (friction, mass, vacuum)",
             f"shape {arr.shape}" if arr.shape != (n, 3) else "non-finite or non-positive entries")
    return arr


def check_batch_size(batch_size) -> None:
    """An MJX engine's ``batch_size``: None or a positive integer (ValueError naming it)."""
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer))
                                   or batch_size < 1):
        fail("batch_size", "None or a positive integer", repr(batch_size))


def check_per_scene(scenes, grasps, scales) -> None:
    """The runs of several scenes' checks: one grasp set, and None or one scales array, per scene."""
    if len(grasps) != len(scenes):
        fail("grasps", f"one GraspSet per scene ({len(scenes)})", f"{len(grasps)}")
    if scales is not None and len(scales) != len(scenes):
        fail("scales", f"None or one (N, 3) array per scene ({len(scenes)})", f"{len(scales)}")


def trial_config(gripper, config) -> TrialConfig:
    """The trial of ``config`` (default ``TrialConfig()``) for ``gripper`` (its default shake and
    press filled in), both checked (ValueError naming the argument)."""
    check_gripper(gripper)
    config = TrialConfig() if config is None else config
    if not isinstance(config, TrialConfig):
        fail("config", "an mjxgrasp.trials.protocol.TrialConfig", type(config).__name__)
    return config.for_gripper(gripper)


def checked_inputs(scene, grasps, gripper, config, object_index, scales):
    """The argument checks and defaults every engine's ``run_trials`` shares: returns
    ``(config, scales)`` with the gripper's default trial (:func:`trial_config`) and (N, 3) scales filled in."""
    config = trial_config(gripper, config)
    check_trial_args(scene, grasps, config, object_index)
    return config, check_scales(scales, len(grasps))


def unsimulated(scene, n: int, object_index) -> dict:
    """Outcome fields of ``n`` trials before simulation: ``invalid: no contact``, zeros, no
    object (-1) and the initial pose of ``object_index`` or object 0 (what padding rows keep)."""
    pose = scene.poses[object_index or 0]
    return dict(label=np.full(n, INVALID, np.int8), reason=np.full(n, NO_CONTACT, np.int8), time_held=np.zeros(n),
                slip=np.zeros(n), peak_force=np.zeros(n), final_pose=np.tile(pose, (n, 1)).astype(np.float64),
                object=np.full(n, -1, np.int16))
