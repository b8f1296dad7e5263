"""Small scenes and grasp sets shared by the trial-engine tests."""

from __future__ import annotations

import numpy as np

import mjxgrasp as mg

TOP_DOWN = np.diag([1.0, -1.0, -1.0])           # x closing along world x, approach straight down


def box_scene(half, mass: float, friction: float = 0.5) -> mg.Scene:
    """One box of half extents ``half`` (m) resting on the table at the origin."""
    box = mg.Object.box(half, mass=mass, friction=friction)
    return mg.Scene((box,), "table", np.array([[0.0, 0.0, half[2], 1.0, 0.0, 0.0, 0.0]]))


def grasps(positions, rotation=TOP_DOWN, valid=None) -> mg.GraspSet:
    """Grasps at ``positions`` (N, 3), all with the frame ``rotation`` (3, 3) (default: top-down)."""
    p = np.asarray(positions, float).reshape(-1, 3)
    n = len(p)
    rot = np.tile(np.asarray(rotation, float), (n, 1, 1))
    return mg.GraspSet(position=p, approach=rot[:, :, 2], rotation=rot, score=np.zeros(n), uv=np.zeros((n, 2)),
                       valid=np.ones(n, bool) if valid is None else valid)


def newton_residual(trace, mass: float, timestep: float, clear_of: float) -> np.ndarray:
    """(k, 3) newtons by which a trace breaks Newton's second law for object 0 while it is lifted:
    the recorded gripper forces plus gravity minus mass times the acceleration of the recorded
    positions (second differences, which MuJoCo's Euler-type integrators reproduce exactly), at
    the steps after the lift's start where the object's centre is above ``clear_of`` (m; the
    object touches nothing but the gripper there)."""
    from mjxgrasp.trials.protocol import Phase

    p = trace.object_poses[:, 0, :3]
    acceleration = (p[2:] - 2 * p[1:-1] + p[:-2]) / timestep**2                # at steps 1 .. T-2
    force = np.array([trace.contacts(k)[1].sum(axis=0) for k in range(1, len(trace) - 1)]).reshape(-1, 3)
    residual = force + mass * np.array([0.0, 0.0, -9.81]) - mass * acceleration
    lifted = (trace.phase[1:-1] >= Phase.LIFT) & (p[1:-1, 2] > clear_of)
    return residual[lifted]
