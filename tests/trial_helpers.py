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
