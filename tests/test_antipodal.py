"""The Coulomb check of a jaw grasp's contacts (mjxgrasp.datasets.antipodal) on shapes whose
answer is known from geometry."""

import numpy as np
import pytest
import trimesh

import mjxgrasp as mg
from mjxgrasp.datasets.antipodal import contact_check

OPENING, PAD = 0.08, (0.017, 0.017)       # the Franka Hand's stroke and fingertip pads (length, width)
ROD = 0.005                               # radius of a rod along the approach axis
AT_ORIGIN = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def _grasps_beside(offsets) -> mg.GraspSet:
    """Grasps closing along world x, approaching along world -z, TCPs at world y = offset."""
    frame = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]).T   # columns x, y, z of the grasp
    poses = np.tile(np.eye(4), (len(offsets), 1, 1))
    poses[:, :3, :3] = frame
    poses[:, 1, 3] = offsets
    return mg.GraspSet.from_poses(poses)


@pytest.fixture(scope="module")
def rod():
    mesh = trimesh.creation.cylinder(radius=ROD, height=0.1, sections=128)      # axis along z: the approach
    return mesh.vertices, mesh.faces


def test_a_rod_beside_the_pad_needs_the_tangent_of_its_walls_angle(rod):
    # The pad's border (at y = w / 2) meets the rod's wall where its normal is theta from x,
    # sin(theta) = (offset - w / 2) / R; a centred rod meets the pad's face square on.
    offsets = np.array([0.0, 0.0095, 0.0105, 0.0115, 0.0125])
    theta = np.arcsin(np.clip((offsets - PAD[1] / 2) / ROD, 0.0, 1.0))
    check = contact_check(*rod, AT_ORIGIN, _grasps_beside(offsets), OPENING, PAD, friction=10.0)
    np.testing.assert_allclose(check.needed, np.tan(theta), atol=0.03, rtol=0.05)
    assert np.all(check.shift == 0)                 # nothing needs more than 10: nothing slides


def test_a_contact_that_needs_more_than_the_friction_slides_the_rod_out(rod):
    offsets = np.array([0.0105, 0.0125])            # tan(theta) = 0.33 and 1.33
    check = contact_check(*rod, AT_ORIGIN, _grasps_beside(offsets), OPENING, PAD, friction=0.25)
    assert np.all(np.isinf(check.needed)) and not check.holds(0.25).any()
    # it slid until the rod cleared the pad: by what was inside the footprint, R - (offset - w / 2)
    np.testing.assert_allclose(check.shift, ROD - (offsets - PAD[1] / 2), atol=0.0006)
    held = contact_check(*rod, AT_ORIGIN, _grasps_beside(offsets), OPENING, PAD, friction=1.5)
    assert held.holds(1.5).all()


def test_square_faces_and_edges_need_no_friction_and_air_is_no_contact():
    box = trimesh.creation.box((0.03, 0.03, 0.03))
    grasps = _grasps_beside([0.0])
    square = contact_check(box.vertices, box.faces, AT_ORIGIN, grasps, OPENING, PAD, friction=0.5)
    # turned 30 degrees about the approach axis, the pads meet two of its vertical edges
    # (5.5 mm from the closing line, inside the 17 mm pads), whose normal cones hold x
    turned = np.array([0.0, 0.0, 0.0, np.cos(np.pi / 12), 0.0, 0.0, np.sin(np.pi / 12)])
    edges = contact_check(box.vertices, box.faces, turned, grasps, OPENING, PAD, friction=0.5)
    away = contact_check(box.vertices, box.faces, AT_ORIGIN, _grasps_beside([0.1]), OPENING, PAD, friction=0.5)
    assert square.needed[0] == 0 and edges.needed[0] == 0
    assert np.isnan(away.needed[0]) and not away.holds(0.5)[0]


@pytest.mark.parametrize("name, kwargs", [("friction", dict(friction=0.0)), ("friction", dict(friction=np.nan)),
                                          ("depth", dict(friction=1.0, depth=-0.001)),
                                          ("pad", dict(friction=1.0, pad=(0.017,)))])
def test_bad_settings_are_named(rod, name, kwargs):
    args = dict(opening=OPENING, pad=PAD) | kwargs
    with pytest.raises(ValueError, match=name):
        contact_check(*rod, AT_ORIGIN, _grasps_beside([0.0]), **args)
