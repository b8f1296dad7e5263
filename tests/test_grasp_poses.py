"""GraspSet <-> 4x4 gripper base poses: convention, TCP offset, round trip and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import mjxgrasp as mg

# Pointing straight down: approach (z) = -world z, closing (x) = world x.
DOWN = np.array([[1.0, 0.0, 0.0, 0.2],
                 [0.0, -1.0, 0.0, 0.1],
                 [0.0, 0.0, -1.0, 0.5],
                 [0.0, 0.0, 0.0, 1.0]])


def _random_poses(n: int, seed: int = 0) -> np.ndarray:
    """n random rigid transforms (rotations from QR, det fixed to +1)."""
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=-2, axis2=-1))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = q
    poses[:, :3, 3] = rng.uniform(-1.0, 1.0, (n, 3))
    return poses


@pytest.mark.parametrize("tcp_offset", [0.0, 0.1034, [0.01, -0.02, 0.1]])
def test_round_trip(tcp_offset):
    poses = _random_poses(50)
    g = mg.GraspSet.from_poses(poses, tcp_offset=tcp_offset)
    back = g.to_poses(tcp_offset=tcp_offset)
    assert back.dtype == np.float64 and back.shape == (50, 4, 4)
    np.testing.assert_allclose(back, poses, atol=1e-6)
    assert g.valid.all() and np.isnan(g.uv).all() and (g.score == 0).all() and g.frame == "world"


def test_approach_is_the_z_column():
    poses = _random_poses(20, seed=1)
    g = mg.GraspSet.from_poses(poses)
    np.testing.assert_allclose(g.approach, poses[:, :3, 2], atol=1e-6)
    np.testing.assert_allclose(g.rotation, poses[:, :3, :3], atol=1e-6)


def test_float_offset_moves_tcp_along_approach():
    g = mg.GraspSet.from_poses(DOWN[None], tcp_offset=0.1)
    np.testing.assert_allclose(g.position[0], [0.2, 0.1, 0.4], atol=1e-7)   # 0.1 m below the flange
    np.testing.assert_allclose(g.approach[0], [0.0, 0.0, -1.0])
    poses = _random_poses(10, seed=2)
    d = 0.25
    moved = mg.GraspSet.from_poses(poses, tcp_offset=d).position
    np.testing.assert_allclose(moved - poses[:, :3, 3], d * poses[:, :3, 2], atol=1e-6)


def test_vector_offset_is_in_the_pose_frame():
    g = mg.GraspSet.from_poses(DOWN[None], tcp_offset=[0.01, 0.02, 0.03])
    # pose x = world x, pose y = -world y, pose z = -world z
    np.testing.assert_allclose(g.position[0], [0.21, 0.08, 0.47], atol=1e-7)


def test_score_and_frame_pass_through():
    g = mg.GraspSet.from_poses(_random_poses(3), score=[0.5, 2.0, -1.0], frame="camera")
    np.testing.assert_array_equal(g.score, np.float32([0.5, 2.0, -1.0]))
    assert g.frame == "camera"
    assert g.compact().score[0] == 2.0


def test_noisy_rotations_are_reorthonormalised():
    poses = _random_poses(5, seed=3)
    poses[:, :3, :3] += 1e-5 * np.random.default_rng(4).normal(size=(5, 3, 3))
    rot = mg.GraspSet.from_poses(poses).rotation.astype(np.float64)
    np.testing.assert_allclose(rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3), (5, 3, 3)), atol=1e-6)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-6)


def test_padding_rows_are_nan():
    g = mg.GraspSet.from_poses(_random_poses(4))
    valid = np.array([True, True, False, True])
    padded = mg.GraspSet(g.position, g.approach, g.rotation, np.where(valid, g.score, -np.inf), g.uv, valid)
    poses = padded.to_poses()
    assert np.isnan(poses[2]).all()
    assert np.isfinite(poses[[0, 1, 3]]).all()


def _bad(change):
    poses = _random_poses(4)
    change(poses)
    return poses


def _set(index, value):
    def change(poses):
        poses[index] = value
    return change


@pytest.mark.parametrize("poses, pattern", [
    (DOWN, r"single pose"),                                                 # one (4, 4) pose
    (np.zeros((4, 3, 4)), r"\(N, 4, 4\)"),                                  # wrong shape
    (_bad(_set((1, 0, 3), np.nan)), r"finite"),                             # NaN
    (_bad(_set((2, slice(0, 3), slice(0, 3)), 2 * np.eye(3))), r"pose 2"),  # scaled rotation
    (_bad(_set((3, slice(0, 3), slice(0, 3)), np.diag([1.0, 1.0, -1.0]))), r"det \+1.*pose 3"),  # mirror
    (_bad(_set((0, 3, 2), 0.5)), r"last row.*pose 0"),                      # bad last row
])
def test_bad_poses_name_the_argument(poses, pattern):
    with pytest.raises(ValueError, match=r"^poses: expected") as err:
        mg.GraspSet.from_poses(poses)
    assert err.match(pattern)


@pytest.mark.parametrize("tcp_offset", [[0.0, 0.1], np.zeros((3, 1)), float("nan"), "0.1"])
def test_bad_tcp_offset_names_the_argument(tcp_offset):
    with pytest.raises(ValueError, match=r"^tcp_offset: expected"):
        mg.GraspSet.from_poses(_random_poses(2), tcp_offset=tcp_offset)
    with pytest.raises(ValueError, match=r"^tcp_offset: expected"):
        mg.GraspSet.from_poses(_random_poses(2)).to_poses(tcp_offset=tcp_offset)


@pytest.mark.parametrize("rotation, approach, name", [
    (np.diag([2.0, -1.0, -1.0]), [0.0, 0.0, -1.0], "rotation"),      # not orthonormal
    (np.diag([1.0, 1.0, -1.0]), [0.0, 0.0, -1.0], "rotation"),       # a reflection
    (np.zeros((3, 3)), [0.0, 0.0, -1.0], "rotation"),
    (np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 1.0], "approach"),       # not the frame's z column
])
def test_grasp_frames_must_be_rotations_whose_z_is_the_approach(rotation, approach, name):
    """A bad frame would run as a wrong trial (a reflected gripper 'collides'); padding rows may hold anything."""
    rows = np.stack([np.diag([1.0, -1.0, -1.0]), rotation])
    args = dict(position=np.zeros((2, 3)), approach=np.array([[0.0, 0.0, -1.0], approach]), rotation=rows,
                score=np.zeros(2), uv=np.zeros((2, 2)))
    with pytest.raises(ValueError, match=rf"^{name}: expected .* on valid rows \(within 0.001\), got row 1 off by"):
        mg.GraspSet(**args, valid=np.ones(2, bool))
    assert len(mg.GraspSet(**args, valid=np.array([True, False]))) == 2
