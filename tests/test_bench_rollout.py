"""`mjxgrasp bench rollout --quick`: both engines on the small set, with the label agreement."""

from __future__ import annotations

import numpy as np
import pytest

from mjxgrasp.bench import rollout
from mjxgrasp.trials.mjx_engine import available_impls


def test_quick_rollout_benchmark_rows_and_agreement():
    # the default implementation only: the JAX one's agreement with C is tests/test_rollout_mjx.py's,
    # and on a CPU its compile alone took 90 s of this test
    impls = available_impls()[-1:]
    lines = []
    rows = rollout.run(quick=True, impls=impls, out=lines.append)
    assert [r["backend"] for r in rows] == ["mujoco"] + ["mjx"] * len(impls)
    assert [r["impl"] for r in rows[1:]] == list(impls)
    c = rows[0]
    assert c["trials"] == 4
    for r in rows:
        assert r["seconds"] > 0 and r["trials_per_s"] == pytest.approx(r["trials"] / r["seconds"])
        assert r["trials_per_s_2s"] == pytest.approx(r["trials_per_s"] * r["sim_seconds"] / 2)   # 0.5 s trials: 4x fewer
        assert r["sim_seconds"] < 1.0 and r["trials_per_s_2s"] < r["trials_per_s"]
    for x in rows[1:]:
        assert x["trials"] == 4 and x["agreement_trials"] == 4
        assert x["agreement"] == 1.0 and x["disagreements"] == []
        assert x["speedup_vs_mujoco"] == pytest.approx(x["trials_per_s"] / c["trials_per_s"])
        assert x["first_call_s"] >= x["seconds"]                     # the first call compiles
        assert f"labels agree with MJX {x['impl']} on 100.0% of 4 trials" in lines[-1]


def test_bad_impl_is_named():
    with pytest.raises(ValueError, match="impl"):
        rollout.run(quick=True, impls=["torch"], out=None)
    with pytest.raises(ValueError, match="^agreement_trials: expected"):
        rollout.run(quick=True, agreement_trials=0, out=None)
    with pytest.raises(ValueError, match="^max_batch: expected None without fix_neighbours"):
        rollout.run(quick=True, max_batch=1024, out=None)
    with pytest.raises(ValueError, match="^max_batch: expected an integer >= 1, got 0"):
        rollout.run(quick=True, fix_neighbours=True, max_batch=0, out=None)
    with pytest.raises(ValueError, match="^ccd_iterations, solver_tolerance: expected None without fix_neighbours"):
        rollout.run(quick=True, ccd_iterations=12, solver_tolerance=1e-5, out=None)


def test_small_set_is_copy_major_and_sized():
    """The set drawn for n (``_tiled``): the 4 candidates with unit scales, then copy 0 of each, then
    copy 1, ...; the copies are drawn for n (ceil(n / 4) - 1 each), so two draws share the candidates."""
    _, _, base, base_scales, _ = rollout.small_trials(4)
    scene, cup, grasps, scales, config = rollout.small_trials(10)
    _, _, larger, _, _ = rollout.small_trials(16)
    assert len(grasps) == 10 and scales.shape == (10, 3)
    assert (scales[:4] == 1).all() and not (scales[4:] == 1).all()   # the 4 base grasps first, then copies
    np.testing.assert_array_equal(grasps.position[:4], base.position)
    np.testing.assert_array_equal(larger.position[:4], base.position)
    np.testing.assert_array_equal(base_scales, np.ones((4, 3)))
    copy_of = np.arange(10)[4:] % 4                               # rows 4-7: copy 0 of 0-3; rows 8-9: copy 1 of 0-1
    offset = np.linalg.norm(grasps.position[4:] - base.position[copy_of], axis=1)
    assert np.all(offset > 0) and np.all(offset < 0.005 * 6)      # a 5 mm Gaussian per axis: within 6 sigma
    assert np.all(np.abs(scales[4:] - 1.0) <= 0.2 + 1e-12)
    assert not np.array_equal(larger.position[4:10], grasps.position[4:])   # copies drawn for 16 differ from those for 10
    with pytest.raises(ValueError, match="batch_sizes"):
        rollout.run(batch_sizes=[0], quick=True, out=None)


def test_fixed_rows_take_the_world_engine_s_batch_cap_and_options(monkeypatch):
    """``max_batch``, ``ccd_iterations`` and ``solver_tolerance`` reach the world engine of the rows
    with the neighbours fixed, whose labels stay MuJoCo C's on the full model."""
    pytest.importorskip("warp")
    from mjxgrasp.trials import worlds_runner

    caps = []

    def spy(*args, **kwargs):
        caps.append((kwargs.get("max_batch_size"), args[3].ccd_iterations, args[3].solver_tolerance))
        return run_across(*args, **kwargs)

    run_across = worlds_runner.run_trials_across
    monkeypatch.setattr(worlds_runner, "run_trials_across", spy)
    rows = rollout.run(quick=True, impls=["warp"], fix_neighbours=True, max_batch=2, ccd_iterations=12,
                       solver_tolerance=1e-5, out=None)
    fixed = rows[-1]
    assert fixed["impl"] == rollout.FIXED_IMPL and fixed["trials"] == 4
    assert fixed["agreement"] == 1.0
    assert "batches of at most 2, ccd_iterations 12, solver_tolerance 1e-05" in fixed["note"]
    assert caps and set(caps) == {(2, 12, 1e-5)}      # every call of the two (and their parts' inner calls)
