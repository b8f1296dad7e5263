"""Grippers (mg.ParallelJaw, mg.SuctionCup) and their MJCF, pinned by physics in MuJoCo C."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import mjxgrasp.grippers as gr
from mjxgrasp import frames_from_approach
from mjxgrasp.grippers import ParallelJaw, SuctionCup, mjcf_document
from mjxgrasp.scenes import path as scene_path

JAWS = {"default": ParallelJaw(), "franka": ParallelJaw.franka(), "robotiq_2f85": ParallelJaw.robotiq_2f85()}


# ----------------------------------------------------------------------------- helpers
def _model(xml: str):
    m = mujoco.MjModel.from_xml_string(xml)
    return m, mujoco.MjData(m)


def _run(m, d, seconds: float, each=None):
    for _ in range(int(round(seconds / m.opt.timestep))):
        if each is not None:
            each(d)
        mujoco.mj_step(m, d)


def _gap(d, name="gripper") -> float:
    return float(d.sensor(f"{name}_opening").data[0])


def _normal_force(m, d, geom_a: str, geom_b: str) -> float:
    """Sum of the normal forces (N) of all contacts between two geoms."""
    a, b = m.geom(geom_a).id, m.geom(geom_b).id
    f6, total = np.zeros(6), 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        if {int(c.geom1), int(c.geom2)} == {a, b}:
            mujoco.mj_contactForce(m, d, i, f6)
            total += f6[0]
    return total


def _contact_parameters(m, d, geom_a: str, geom_b: str) -> list[tuple[float, tuple, tuple]]:
    """(sliding friction, solref, solimp[:3]) of every contact between two geoms."""
    a, b = m.geom(geom_a).id, m.geom(geom_b).id
    return [(float(c.friction[0]), tuple(np.round(c.solref, 6)), tuple(np.round(c.solimp[:3], 6)))
            for c in d.contact[:d.ncon] if {int(c.geom1), int(c.geom2)} == {a, b}]


GRIPPER_SURFACE = ((0.004, 1.0), (0.95, 0.99, 0.001))      # the pads' and the lip's solref, solimp[:3]


def _wrist_error(d, name="gripper") -> tuple[float, float]:
    """(position error in m, rotation error in degrees) of the wrist against its target."""
    pos = np.linalg.norm(d.body(f"{name}_wrist").xpos - d.mocap_pos[0])
    q = np.empty(4)
    mujoco.mju_negQuat(q, d.mocap_quat[0])
    dq = np.empty(4)
    mujoco.mju_mulQuat(dq, q, d.body(f"{name}_wrist").xquat)
    return float(pos), math.degrees(2 * math.acos(min(1.0, abs(dq[0]))))


def _jaw_with(jaw: ParallelJaw, worldbody: str, **pose):
    m, d = _model(mjcf_document(jaw.mjcf("gripper", **pose), worldbody=worldbody))
    d.ctrl[0] = jaw.stroke
    return m, d


# ----------------------------------------------------------------------------- files
@pytest.mark.parametrize("fname, record", [("parallel_jaw.xml", ParallelJaw()), ("suction_gripper.xml", SuctionCup())])
def test_packaged_models_are_the_generated_ones(fname, record):
    on_disk = scene_path(fname).read_text()
    assert on_disk == record.standalone_mjcf(), (
        f"scenes/{fname} differs from {type(record).__name__}().standalone_mjcf(); regenerate with "
        'python -c "import mjxgrasp.grippers as g; g.write_standalone_scenes()"')


@pytest.mark.parametrize("fname", ["parallel_jaw.xml", "suction_gripper.xml"])
def test_standalone_models_load_and_step_stably_for_2s(fname):
    m = mujoco.MjModel.from_xml_path(str(scene_path(fname)))
    for key in [None] + list(range(m.nkey)):                      # as loaded (a jaw closes) and each keyframe
        d = mujoco.MjData(m)
        if key is not None:
            mujoco.mj_resetDataKeyframe(m, d, key)
        _run(m, d, 2.0)
        assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
        assert np.abs(d.qvel).max() < 1e-3                         # at rest
        pos_err, rot_err = _wrist_error(d)
        assert pos_err < 1e-4 and rot_err < 0.01                   # weight compensated: no sag


def test_standalone_models_load_in_mjx():
    mjx = pytest.importorskip("mujoco.mjx")
    for record in (*JAWS.values(), SuctionCup(), SuctionCup(diameter=0.05)):
        mjx.put_model(mujoco.MjModel.from_xml_string(record.standalone_mjcf()))


# ----------------------------------------------------------------------------- jaw
@pytest.mark.parametrize("key", JAWS)
def test_jaw_opens_to_its_stroke_and_closes_at_its_speed(key):
    jaw = JAWS[key]
    m, d = _model(jaw.standalone_mjcf())
    mujoco.mj_resetDataKeyframe(m, d, m.key("open").id)
    _run(m, d, 0.2)
    assert _gap(d) == pytest.approx(jaw.stroke, abs=2e-4)
    d.ctrl[0] = 0.0                                                # a step: the drive's damping limits the speed
    gaps = []
    _run(m, d, jaw.stroke / jaw.speed + 0.2, lambda d: gaps.append(_gap(d)))
    assert _gap(d) < 2e-4
    gaps = np.array(gaps)
    mid = (gaps < 0.8 * jaw.stroke) & (gaps > 0.2 * jaw.stroke)
    rate = 0.6 * jaw.stroke / (mid.sum() * m.opt.timestep)
    assert rate == pytest.approx(jaw.speed, rel=0.05)
    d.ctrl[0] = jaw.stroke
    _run(m, d, jaw.stroke / jaw.speed + 0.2)
    assert _gap(d) == pytest.approx(jaw.stroke, abs=2e-4)
    d.ctrl[0] = 0.5 * jaw.stroke                                   # any opening in between
    _run(m, d, 0.5 * jaw.stroke / jaw.speed + 0.2)
    assert _gap(d) == pytest.approx(0.5 * jaw.stroke, abs=2e-4)


@pytest.mark.parametrize("key", JAWS)
@pytest.mark.parametrize("width", [0.02, 0.06])
def test_jaw_closing_on_a_fixed_box_stops_at_its_width_and_presses_with_its_force(key, width):
    jaw = JAWS[key]
    box = f'<geom name="box" type="box" size="{width / 2} 0.04 0.02" pos="0 0 0.3" friction="0.5 0.005 0.0001"/>'
    m, d = _jaw_with(jaw, box)
    _run(m, d, 0.1)
    d.ctrl[0] = 0.0
    _run(m, d, (jaw.stroke - width) / jaw.speed + 0.3)
    assert _gap(d) == pytest.approx(width, abs=1e-3)
    for side in ("left", "right"):
        assert _normal_force(m, d, f"gripper_{side}_pad", "box") == pytest.approx(jaw.force, rel=0.15)
    assert d.sensor("gripper_grip_force").data[0] == pytest.approx(-jaw.force, rel=1e-6)


@pytest.mark.parametrize("box_friction", [0.05, 0.9])
def test_pad_contacts_take_the_pads_friction_and_softness(box_friction):
    """Priority 1 on the pads: slippery or grippy box, softer default solref/solimp, the
    contact has the pads' parameters (MuJoCo would otherwise take the larger friction and
    average the softness)."""
    jaw = ParallelJaw.franka(pad_friction=0.3)
    box = f'<geom name="box" type="box" size="0.02 0.04 0.02" pos="0 0 0.3" friction="{box_friction} 0.005 0.0001"/>'
    m, d = _jaw_with(jaw, box)
    _run(m, d, 0.1)
    d.ctrl[0] = 0.0
    _run(m, d, 0.5)
    for side in ("left", "right"):
        found = _contact_parameters(m, d, f"gripper_{side}_pad", "box")
        assert found and set(found) == {(0.3, *GRIPPER_SURFACE)}


@pytest.mark.parametrize("mass, held", [(1.4, True), (4.0, False)])
def test_friction_grip_holds_while_two_mu_f_exceeds_the_weight(mass, held):
    """Franka at 70 N with mu = 0.2 everywhere: 2 mu F = 28 N against m g = 13.7 N / 39.2 N."""
    jaw = ParallelJaw.franka(pad_friction=0.2)
    h = 0.04
    obj = (f'<body name="obj" pos="0 0 {h / 2}"><freejoint/><geom name="obj" type="box" size="0.025 0.03 {h / 2}" '
           f'mass="{mass}" friction="0.2 0.005 0.0001"/></body>')
    m, d = _jaw_with(jaw, obj, pos=(0.0, 0.0, h / 2))
    _run(m, d, 0.1)
    d.ctrl[0] = 0.0
    _run(m, d, 0.6)
    t0 = d.time

    def lift(d):
        d.mocap_pos[0, 2] = h / 2 + min(0.1, 0.2 * (d.time - t0))

    _run(m, d, 1.0, lift)
    lifted = d.body("obj").xpos[2] - h / 2
    if held:
        assert lifted == pytest.approx(0.1, abs=2e-3)
        assert _gap(d) == pytest.approx(0.05, abs=1e-3)
    else:
        assert lifted < 1e-3


# ----------------------------------------------------------------------------- wrist
@pytest.mark.parametrize("record", [ParallelJaw(), SuctionCup()], ids=["jaw", "suction"])
def test_wrist_follows_its_mocap_target(record):
    m, d = _model(record.standalone_mjcf())
    if m.nkey:
        mujoco.mj_resetDataKeyframe(m, d, 0)
    _run(m, d, 0.1)
    d.mocap_pos[0] += (0.05, 0.0, 0.0)                            # a 5 cm step
    _run(m, d, 0.3)
    assert _wrist_error(d)[0] < 1e-3
    start = d.mocap_pos[0].copy()
    t0 = d.time
    lags = []

    def move(d):                                                   # 0.1 m/s down, and a 30 degree turn about z
        s = min(1.0, (d.time - t0) / 0.5)
        d.mocap_pos[0] = start + (0.0, 0.0, -0.05 * s)
        turn = np.array([math.cos(math.radians(15 * s)), 0, 0, math.sin(math.radians(15 * s))])
        mujoco.mju_mulQuat(d.mocap_quat[0], turn, np.array([0.0, 1.0, 0.0, 0.0]))
        lags.append(_wrist_error(d))

    _run(m, d, 0.5, move)
    lags = np.array(lags)
    assert lags[:, 0].max() < 3e-3 and lags[:, 1].max() < 2.0      # within a few mm while moving
    _run(m, d, 0.3)
    pos_err, rot_err = _wrist_error(d)
    assert pos_err < 1e-3 and rot_err < 0.1


@pytest.mark.parametrize("record", [ParallelJaw(), SuctionCup()], ids=["jaw", "suction"])
def test_tcp_site_is_the_grasp_frame(record):
    """Placing the target at a GraspSet pose puts the TCP site there, z = approach, x = closing."""
    approach = np.array([[0.3, -0.2, -0.93]])
    rot = frames_from_approach(approach / np.linalg.norm(approach))[0].astype(np.float64)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, rot.ravel())
    pos = (0.1, -0.05, 0.2)
    m, d = _model(mjcf_document(record.mjcf("tool", pos=pos, quat=quat)))
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.site("tool_tcp").xpos, pos, atol=1e-9)
    np.testing.assert_allclose(d.site("tool_tcp").xmat.reshape(3, 3), rot, atol=1e-6)
    if isinstance(record, ParallelJaw):                            # midway between the pad centres, pads on +-x
        left, right = d.site("tool_left_pad").xpos, d.site("tool_right_pad").xpos
        np.testing.assert_allclose((left + right) / 2, pos, atol=1e-7)
        np.testing.assert_allclose(right - left, record.stroke * rot[:, 0], atol=1e-7)
    else:                                                          # the relaxed lip's centre
        np.testing.assert_allclose(d.site("tool_lip").xpos, pos, atol=1e-9)


# ----------------------------------------------------------------------------- suction
def test_suction_lip_is_a_spring_along_the_approach():
    cup = SuctionCup()
    m, d = _model(cup.standalone_mjcf())
    t0 = d.time

    def press(d):                                                  # down at 0.1 m/s to 3 mm below the floor
        d.mocap_pos[0, 2] = max(-0.003, 0.3 - 0.1 * (d.time - t0))

    _run(m, d, 3.5, press)
    q = d.sensor("gripper_lip_compression").data[0]
    assert -cup.lip_travel < q < -0.0025                           # pushed back by nearly the 3 mm
    assert _normal_force(m, d, "gripper_lip", "floor") == pytest.approx(-cup.lip_stiffness * q, rel=0.02)
    assert abs(d.site("gripper_lip").xpos[2]) < 1e-4               # stiff contact: the lip does not sink
    found = _contact_parameters(m, d, "gripper_lip", "floor")       # the lip's parameters, not the floor's
    assert found and set(found) == {(1.0, *GRIPPER_SURFACE)}
    assert np.abs(d.qvel[:3]).max() < 1e-3 and _wrist_error(d)[1] < 0.1   # at rest, upright


def test_cup_size_follows_the_record():
    cup = SuctionCup(diameter=0.04, cup_length=0.03, column_height=0.15)
    m, d = _model(cup.standalone_mjcf())
    mujoco.mj_forward(m, d)
    lip = m.geom("gripper_lip").id
    local = m.mesh_vert[m.mesh_vertadr[0]:m.mesh_vertadr[0] + m.mesh_vertnum[0]]
    world = d.geom_xpos[lip] + local @ d.geom_xmat[lip].reshape(3, 3).T
    np.testing.assert_allclose(np.linalg.norm(world[:, :2], axis=1).max(), 0.02, rtol=1e-5)
    np.testing.assert_allclose((world[:, 2].min(), world[:, 2].max()), (0.3, 0.33), atol=1e-7)  # lip at the TCP
    radius, half_length = m.geom_size[m.geom("gripper_shaft").id, :2]  # capsule along world z
    top = d.geom("gripper_shaft").xpos[2] + half_length + radius
    assert top == pytest.approx(0.3 + 0.15, abs=1e-9)              # the tool ends at column_height


# ----------------------------------------------------------------------------- records
def test_presets_have_their_datasheet_strokes_and_forces():
    f = ParallelJaw.franka()
    assert (f.stroke, f.force, f.speed, f.mass) == (0.08, 70.0, 0.1, 0.73)
    assert ParallelJaw.franka(force=140.0).force == 140.0
    r = ParallelJaw.robotiq_2f85()
    assert (r.stroke, r.force, r.speed, r.mass) == (0.085, 235.0, 0.15, 0.925)
    assert ParallelJaw.robotiq_2f85(force=20.0, speed=0.02).force == 20.0
    assert ParallelJaw.robotiq_2f85(pad_friction=0.5).pad_friction == 0.5
    assert ParallelJaw().stroke == 0.085
    for jaw in (f, r):                                             # the model's limits are the record's
        m, _ = _model(jaw.standalone_mjcf())
        np.testing.assert_allclose(m.actuator_forcerange[0], (-jaw.force, jaw.force))
        np.testing.assert_allclose(m.actuator_ctrlrange[0], (0.0, jaw.stroke))
        np.testing.assert_allclose(m.jnt_range[1:3], [(0.0, jaw.stroke / 2)] * 2)


@pytest.mark.parametrize("kwargs, name", [
    (dict(stroke=0.0), "stroke"), (dict(stroke=-0.08), "stroke"), (dict(stroke=float("nan")), "stroke"),
    (dict(force=0.0), "force"), (dict(force=-5.0), "force"), (dict(force=True), "force"),
    (dict(pad=(0.02, -0.02, 0.005)), "pad"), (dict(pad=(0.02, 0.02)), "pad"), (dict(pad=0.02), "pad"),
    (dict(finger_length=0.01), "finger_length"), (dict(speed=0.0), "speed"), (dict(pad_friction=-1.0), "pad_friction"),
    (dict(palm=(0.1, 0.05, 0.0)), "palm"), (dict(mass=0.05), "mass"),
])
def test_bad_jaw_parameters_name_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        ParallelJaw(**kwargs)


@pytest.mark.parametrize("preset, kwargs, name", [
    ("franka", dict(strok=0.08), "strok"), ("robotiq_2f85", dict(grip=100.0), "grip"),
    ("franka", dict(force=150.0), "force"), ("franka", dict(force=0.0), "force"), ("franka", dict(speed=0.2), "speed"),
    ("robotiq_2f85", dict(force=10.0), "force"), ("robotiq_2f85", dict(force=300.0), "force"),
    ("robotiq_2f85", dict(speed=0.01), "speed"), ("franka", dict(stroke=-1.0), "stroke"),
])
def test_bad_preset_arguments_name_the_argument(preset, kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        getattr(ParallelJaw, preset)(**kwargs)


@pytest.mark.parametrize("kwargs, name", [
    (dict(cup_length=0.0), "cup_length"), (dict(cup_length=0.2), "cup_length"), (dict(lip_travel=0.03), "lip_travel"),
    (dict(lip_stiffness=-1.0), "lip_stiffness"), (dict(mass=0.0), "mass"),
])
def test_bad_cup_parameters_name_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        SuctionCup(**kwargs)


@pytest.mark.parametrize("call, name", [
    (lambda: ParallelJaw().mjcf("bad name"), "name"), (lambda: SuctionCup().mjcf(""), "name"),
    (lambda: ParallelJaw().mjcf(pos=(0, 0)), "pos"), (lambda: SuctionCup().mjcf(quat=(0, 0, 0, 0)), "quat"),
    (lambda: ParallelJaw().mjcf(opening=0.1), "opening"),
])
def test_bad_mjcf_arguments_name_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        call()


def test_suction_cup_record_is_unchanged():
    cup = SuctionCup()
    assert (cup.diameter, cup.vacuum, cup.lip_tolerance, cup.column_height) == (0.02, 60_000.0, 0.003, 0.10)
    assert cup.max_pull == pytest.approx(60_000.0 * math.pi * 0.01 ** 2)


def test_fragments_merge_into_one_model():
    jaw, cup = ParallelJaw.franka().mjcf("jaw", pos=(0.2, 0, 0.3)), SuctionCup().mjcf("cup", pos=(-0.2, 0, 0.3))
    assert set(jaw.sections()) == set(gr.SECTIONS)
    m, d = _model(mjcf_document(jaw, cup, worldbody='<geom name="post" type="box" size="0.01 0.01 0.05"/>'))
    for role in ("target", "wrist", "tcp", "weld", "free_joint"):
        assert jaw.names[role].startswith("jaw_") and cup.names[role].startswith("cup_")
    assert m.body(jaw.names["wrist"]).id != m.body(cup.names["wrist"]).id
    assert (m.nmocap, m.nu, m.neq) == (2, 1, 3)
    d.ctrl[m.actuator(jaw.names["actuator"]).id] = 0.08
    _run(m, d, 0.5)
    assert np.all(np.isfinite(d.qpos))
    np.testing.assert_allclose(d.site("cup_tcp").xpos, (-0.2, 0, 0.3), atol=1e-4)
    np.testing.assert_allclose(d.site("jaw_tcp").xpos, (0.2, 0, 0.3), atol=1e-4)
