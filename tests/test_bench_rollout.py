"""`mjxgrasp bench rollout --quick`: both engines on the small set, with the label agreement."""

from __future__ import annotations

import pytest

from mjxgrasp.bench import rollout


def test_quick_rollout_benchmark_rows_and_agreement():
    lines = []
    rows = rollout.run(quick=True, out=lines.append)
    assert [r["backend"] for r in rows] == ["mujoco", "mjx"]
    c, x = rows
    assert c["trials"] == 4 and x["trials"] == 4
    assert c["agreement_trials"] == 4 and c["agreement"] == 1.0 and c["disagreements"] == []
    for r in rows:
        assert r["seconds"] > 0 and r["trials_per_s"] == pytest.approx(r["trials"] / r["seconds"])
    assert x["speedup_vs_mujoco"] == pytest.approx(x["trials_per_s"] / c["trials_per_s"])
    assert x["first_call_s"] >= x["seconds"]                     # the first call compiles
    assert "labels agree with MJX on 100.0% of 4 trials" in lines[-1]


def test_small_set_is_copy_major_and_sized():
    scene, cup, grasps, scales, config = rollout.small_trials(10)
    assert len(grasps) == 10 and scales.shape == (10, 3)
    assert (scales[:4] == 1).all() and not (scales[4:] == 1).all()   # the 4 base grasps first, then copies
    with pytest.raises(ValueError, match="batch_sizes"):
        rollout.run(batch_sizes=[0], quick=True, out=None)
