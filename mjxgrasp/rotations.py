"""Rotations in NumPy, through MuJoCo's own conversions: quaternions are (w, x, y, z), poses (7,)
are position (m) then quaternion, as everywhere in mjxgrasp."""

from __future__ import annotations

import numpy as np

__all__ = ["matrix_to_quat", "pose_matrix", "quat_to_matrix"]


def quat_to_matrix(q) -> np.ndarray:
    """(..., 3, 3) float64 rotations of (..., 4) quaternions (normalised here)."""
    import mujoco

    q = np.asarray(q, np.float64)
    flat = q.reshape(-1, 4)
    out = np.zeros((len(flat), 9))
    for m, qi in zip(out, flat):
        mujoco.mju_quat2Mat(m, qi / np.linalg.norm(qi))
    return out.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(r) -> np.ndarray:
    """(..., 4) float64 unit quaternions of (..., 3, 3) rotations."""
    import mujoco

    r = np.asarray(r, np.float64)
    flat = r.reshape(-1, 9)
    out = np.zeros((len(flat), 4))
    for q, ri in zip(out, flat):
        mujoco.mju_mat2Quat(q, ri)
    return out.reshape(r.shape[:-2] + (4,))


def pose_matrix(pose) -> np.ndarray:
    """(4, 4) transform of a (7,) pose."""
    pose = np.asarray(pose, np.float64)
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = quat_to_matrix(pose[3:]), pose[:3]
    return m
