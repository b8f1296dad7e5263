"""Hand-made grasp sets, and labelled records that join grasps and outcomes and read back."""

from __future__ import annotations

import json

import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.labelled import labelled_records, load_labelled, read_labelled, write_labelled
from mjxgrasp.outcomes import DROPPED, HELD, INVALID, NO_CONTACT, NONE, STILL_CLOSING

TOP_DOWN = np.diag([1.0, -1.0, -1.0])


def test_grasp_set_from_positions_and_rotations_alone():
    g = mg.GraspSet(position=[[0.0, 0.0, 0.1], [0.1, 0.0, 0.1]], rotation=np.tile(TOP_DOWN, (2, 1, 1)))
    np.testing.assert_allclose(g.approach, [[0.0, 0.0, -1.0]] * 2)
    assert g.valid.all() and np.all(g.score == 0) and np.isnan(g.uv).all() and g.frame == "world"
    from_approach = mg.GraspSet(position=[[0.0, 0.0, 0.1]], approach=[[0.0, 0.0, -2.0]])   # normalised
    np.testing.assert_allclose(from_approach.approach, [[0.0, 0.0, -1.0]])
    np.testing.assert_allclose(from_approach.rotation[0][:, 2], [0.0, 0.0, -1.0], atol=1e-6)
    with pytest.raises(ValueError, match="^rotation: expected .* or an approach"):
        mg.GraspSet(position=[[0.0, 0.0, 0.1]])
    with pytest.raises(ValueError, match="^approach: expected non-zero vectors"):
        mg.GraspSet(position=[[0.0, 0.0, 0.1]], approach=[[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="^approach: expected the z column of rotation"):
        mg.GraspSet(position=[[0.0, 0.0, 0.1]], rotation=TOP_DOWN[None], approach=[[0.0, 0.0, 1.0]])


def _outcomes(n: int, robust: bool) -> mg.Outcomes:
    rng = np.random.default_rng(0)
    label = np.array([HELD, DROPPED, INVALID, INVALID][:n], np.int8)
    reason = np.array([NONE, NONE, NO_CONTACT, STILL_CLOSING][:n], np.int8)
    return mg.Outcomes(label, reason, rng.uniform(0, 1, n), rng.uniform(0, 0.01, n), rng.uniform(0, 200, n),
                       np.tile([0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0], (n, 1)), np.array([0, 1, -1, -1][:n], np.int16),
                       robustness=np.array([0.5, 0.25, np.nan, np.nan][:n]) if robust else None, engine="mujoco")


@pytest.mark.parametrize("robust", [False, True])
def test_labelled_records_round_trip_row_for_row(tmp_path, robust):
    grasps = mg.GraspSet(position=np.arange(12.0).reshape(4, 3) / 100, rotation=np.tile(TOP_DOWN, (4, 1, 1)),
                         score=[0.9, 0.5, 0.1, -np.inf], valid=np.array([True, True, True, False]))
    outcomes = _outcomes(4, robust)
    path = tmp_path / "labelled.json"
    write_labelled(path, grasps, outcomes)
    json.loads(path.read_text())                               # strict JSON (no NaN, no inf)
    assert "NaN" not in path.read_text() and "Infinity" not in path.read_text()
    g, o = load_labelled(path)
    for name in ("position", "approach", "rotation", "score", "uv", "valid"):
        np.testing.assert_array_equal(getattr(g, name), getattr(grasps, name), err_msg=name)
    for name in ("label", "reason", "time_held", "slip", "peak_force", "final_pose", "object"):
        np.testing.assert_array_equal(getattr(o, name), getattr(outcomes, name), err_msg=name)
    assert o.engine == "mujoco" and o.names == outcomes.names
    if robust:
        np.testing.assert_array_equal(o.robustness, outcomes.robustness)
    else:
        assert o.robustness is None


def test_bad_labelled_records_name_the_record():
    records = labelled_records(mg.GraspSet(position=[[0.0, 0.0, 0.1]], rotation=TOP_DOWN[None]), _outcomes(1, False))
    with pytest.raises(ValueError, match=r"^records: expected labels among .*record 0: 'grabbed'"):
        read_labelled([{**records[0], "label": "grabbed"}])
    with pytest.raises(ValueError, match=r"^records: expected labels .*record 0: 'held: no contact'"):
        read_labelled([{**records[0], "label": "held: no contact"}])
    with pytest.raises(ValueError, match=r"^records: expected labelled records .*record 0 without \['position'\]"):
        read_labelled([{k: v for k, v in records[0].items() if k != "position"}])
    with pytest.raises(ValueError, match=r"^outcomes: expected 1 rows"):
        labelled_records(mg.GraspSet(position=[[0.0, 0.0, 0.1]], rotation=TOP_DOWN[None]), _outcomes(2, False))
