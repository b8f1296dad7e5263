"""The lip's seal on known surfaces: the analytic ring-of-springs model (Dex-Net 3.0's, see
:mod:`mjxgrasp.trials.seal_model`) against its closed forms, and the simulated cup (MuJoCo C,
through the shared trial rules) against the analytic model, surface by surface."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import trimesh

import mjxgrasp as mg
from mjxgrasp.grasps import frames_from_approach
from mjxgrasp.outcomes import NONE, UNSEALED
from mjxgrasp.trials.mujoco_engine import run_trials
from mjxgrasp.trials.seal_model import analytic_seal, perimeter_stretch, ring_seals

CUP = mg.SuctionCup()                       # the 20 mm bellows cup: r 10 mm, flexion 3 mm, tilt 26.6 deg
RIGID = replace(CUP, max_tilt=0.0)
R, TOL = CUP.radius, CUP.lip_tolerance
BOX = mg.Object.box((0.05, 0.05, 0.02), mass=0.2, name="box")


def _approach(degrees: float) -> np.ndarray:
    a = np.radians(degrees)
    return np.array([np.sin(a), 0.0, -np.cos(a)])


def _roof(degrees: float, path) -> tuple[mg.Object, float]:
    """A convex roof prism whose two top faces fall ``degrees`` off the horizontal from a ridge
    along y; returns the object and the ridge's height above the table."""
    w, h, length = 0.05, 0.03, 0.05
    rise = w * np.tan(np.radians(degrees))
    pts = [[x, y, z] for y in (-length, length) for x, z in ((-w, 0), (w, 0), (-w, h), (w, h), (0, h + rise))]
    trimesh.Trimesh(np.array(pts)).convex_hull.export(path)
    return mg.Object.from_mesh(path, name="roof", mass=0.2), h + rise


def _case(kind: str, value: float, tmp_path):
    """(scene, grasp point, approach) of one known surface (object 0 on a table)."""
    down = _approach(0.0)
    if kind == "face":                                   # a box's top, approached value degrees off its normal
        return mg.Scene((BOX,), "table", np.array([[0, 0, 0.02, 1, 0, 0, 0]])), np.r_[0, 0, 0.04], _approach(value)
    if kind == "sphere":
        ball = mg.Object.sphere(value, mass=0.1, name="ball")
        return mg.Scene((ball,), "table", np.array([[0, 0, value, 1, 0, 0, 0]])), np.r_[0, 0, 2 * value], down
    if kind == "cylinder":                               # lying, its axis along y
        can = mg.Object.cylinder(value, 0.05, mass=0.15, name="can")
        s = np.sqrt(0.5)
        return mg.Scene((can,), "table", np.array([[0, 0, value, s, s, 0, 0]])), np.r_[0, 0, 2 * value], down
    if kind == "edge":                                   # the cup's centre value metres inside a 90-degree edge
        return (mg.Scene((BOX,), "table", np.array([[0, 0, 0.02, 1, 0, 0, 0]])), np.r_[0.05 - value, 0, 0.04],
                down)
    roof, top = _roof(value, tmp_path / f"roof{value:g}.obj")
    z = roof.mesh.file_pose[2, 3]                        # the body origin (centre of mass) above the file's base
    # turned half a rim spacing about z: no rim ray runs exactly along the ridge's mesh edge
    yaw = np.pi / 32
    return (mg.Scene((roof,), "table", np.array([[0, 0, z, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]])),
            np.r_[0, 0, top], down)


# (surface, parameter, the analytic model's answer for the bellows cup, for the rigid lip), from
# the closed forms of seal_model's docstring: faces seal up to 35.1 degrees (rigid: 8.5), spheres
# and cylinders from R = 18.2 mm, a ridge up to 16.7 degrees, an edge once the rim is inside it.
SURFACES = [
    ("face", 0.0, True, True), ("face", 15.0, True, False), ("face", 25.0, True, False), ("face", 45.0, False, False),
    ("sphere", 0.012, False, False), ("sphere", 0.015, False, False), ("sphere", 0.025, True, True),
    ("sphere", 0.04, True, True),
    ("cylinder", 0.012, False, False), ("cylinder", 0.015, False, False), ("cylinder", 0.025, True, True),
    ("cylinder", 0.04, True, True),
    ("edge", 0.0, False, False), ("edge", 0.005, False, False), ("edge", 0.014, True, True),
    ("ridge", 8.0, True, True), ("ridge", 25.0, False, False),
]


def _settled_case(kind, value, tmp_path):
    scene, point, approach = _case(kind, value, tmp_path)
    settled = scene.settled()
    return settled, point + settled.object_poses()[0, :3] - scene.object_poses()[0, :3], approach


def _simulated_seal(scene, point, approach, cup) -> bool:
    grasps = mg.GraspSet(point[None], approach[None], frames_from_approach(approach[None]), np.zeros(1),
                         np.full((1, 2), np.nan), np.ones(1, bool))
    out = run_trials(scene, grasps, cup, object_index=0)
    assert out.reason[0] in (NONE, UNSEALED), out.names           # the lip touched and tried to seal
    return bool(out.reason[0] == NONE)


@pytest.mark.parametrize("kind, value, bellows, rigid", SURFACES, ids=[f"{k}-{v:g}" for k, v, *_ in SURFACES])
def test_the_simulated_seal_is_the_analytic_models(kind, value, bellows, rigid, tmp_path):
    """Every surface: the analytic model gives the closed form's answer, and the simulated cup
    (pressed, the lip free to tilt on its bellows) seals exactly where the model says; the rigid
    lip too, on the faces where the two cups differ."""
    scene, point, approach = _settled_case(kind, value, tmp_path)
    assert analytic_seal(scene, point, approach, CUP, 0).seals is bellows
    assert analytic_seal(scene, point, approach, RIGID, 0).seals is rigid
    assert _simulated_seal(scene, point, approach, CUP) is bellows
    if kind == "face" and bellows != rigid:
        assert _simulated_seal(scene, point, approach, RIGID) is rigid


def test_analytic_gaps_follow_the_closed_forms(tmp_path):
    """The model's rim gaps are the geometry's: the rim hangs R - sqrt(R^2 - r^2) below a sphere's
    crown, r tan(alpha) below a ridge, and the lip lies flat on a face it can tilt onto."""
    for radius in (0.025, 0.04):
        model = analytic_seal(*_settled_case("sphere", radius, tmp_path), CUP, 0)
        assert np.allclose(model.gaps, radius - np.sqrt(radius ** 2 - R ** 2), atol=2e-4)
    ridge = analytic_seal(*_settled_case("ridge", 8.0, tmp_path), CUP, 0)
    assert np.isclose(np.max(ridge.gaps), R * np.tan(np.radians(8.0)), atol=2e-4)
    face = analytic_seal(*_settled_case("face", 15.0, tmp_path), CUP, 0)
    assert face.seals and 0 < face.tilt <= CUP.tilt_limit


def test_perimeter_springs_span_a_small_step_but_not_a_large_one():
    """A step of s under the ring stretches one perimeter spring to sqrt(c^2 + s^2) / c: within
    the lip's flexion, 1 mm seals and 2.5 mm does not (c = 3.9 mm on 16 points, 10% stretch)."""
    n = 16
    chord = 2 * R * np.sin(np.pi / n)
    for step, seals in ((0.001, True), (0.0025, False)):
        gaps = np.where(np.arange(n) < n // 2, 0.0, step)[None]
        assert np.isclose(perimeter_stretch(gaps, R)[0], np.hypot(chord, step) / chord - 1)
        assert ring_seals(gaps, CUP)[0] == seals
    assert not ring_seals(np.r_[np.zeros(n - 1), np.inf][None], CUP)[0]      # a rim ray that misses


def test_bad_tilt_settings_are_refused():
    for bad in (-0.1, np.pi / 2, True, "20"):
        with pytest.raises(ValueError, match="max_tilt"):
            mg.SuctionCup(max_tilt=bad)
    with pytest.raises(ValueError, match="max_stretch"):
        mg.SuctionCup(max_stretch=0.0)
    assert np.isclose(CUP.tilt_limit, np.arctan(0.5)) and RIGID.tilt_limit == 0.0
