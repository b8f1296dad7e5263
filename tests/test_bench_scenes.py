"""`mjxgrasp bench scenes --quick`: the world engine against one MJX call per scene, same labels."""

from __future__ import annotations

import jax
import numpy as np
import pytest

pytest.importorskip("warp")

from mjxgrasp.bench import scenes  # noqa: E402


def test_quick_scenes_benchmark_rows_and_labels():
    lines = []
    rows = scenes.run(batch_sizes=(1,), quick=True, baseline_scenes=1, out=lines.append)
    base, full, one, worlds = rows
    assert (base["engine"], base["scenes"], base["ratio"]) == ("per scene", 1, 1.0)
    assert (full["engine"], full["scenes"], full["trials"], full["share_of_full"]) == (
        "full batch", 1, scenes.QUICK_FULL_BATCH, 1.0)
    assert (one["engine"], one["scenes"], one["trials"], one["agreement"]) == (
        "worlds, full batch", 1, scenes.QUICK_FULL_BATCH, 1.0)                 # the MJX full batch's labels
    assert (worlds["engine"], worlds["scenes"], worlds["groups"]) == ("worlds", 1, 1)
    assert worlds["trials"] == base["trials"] == 2 * 2                  # 2 candidates x (1 + 1 copy)
    assert worlds["agreement"] == 1.0
    (group,) = worlds["group_runs"]                                     # the timed call's one group
    assert (group["scenes"], group["trials"]) == (1, worlds["trials"]) and 0 < group["seconds"] <= worlds["seconds"]
    assert group["waited_s"] == 0 and any(line.startswith("    group 1: 1 scenes, 4 trials in") for line in lines)
    assert base["repeat"] == worlds["repeat"] == 1.0 and full["repeat"] is None   # MuJoCo Warp on a CPU repeats
    for r in rows:
        assert r["trials_per_s"] == pytest.approx(r["trials"] / r["seconds"])
        assert r["ratio"] == pytest.approx(r["trials_per_s"] / base["trials_per_s"])
        assert r["share_of_full"] == pytest.approx(r["trials_per_s"] / full["trials_per_s"])
    assert lines[-1].splitlines()[0].startswith("engine")


def test_the_fixed_row_runs_the_trays_parts_with_the_per_scene_labels():
    """Two products a tray: each tray's trials split by target, the parts of the three trays grouped by
    structure; the labels those of the per-scene runs on the full model."""
    rows = scenes.run(batch_sizes=(3,), quick=True, baseline_scenes=3, fix_neighbours=True, out=None)
    worlds, fixed = rows[-2:]
    assert (worlds["engine"], fixed["engine"]) == ("worlds", "worlds, fixed")
    assert fixed["trials"] == worlds["trials"] == rows[0]["trials"] == 3 * 2 * 2
    assert fixed["agreement"] == worlds["agreement"] == 1.0 and fixed["repeat"] == 1.0
    assert fixed["groups"] > worlds["groups"]                       # a box free and a cylinder free are two structures
    assert sum(g["trials"] for g in fixed["group_runs"]) == fixed["trials"]
    assert "structures_s" in worlds and "structures_s" not in fixed
    with pytest.raises(ValueError, match=r"^fix_neighbours: expected True or False, got "):
        scenes.run(batch_sizes=(1,), quick=True, fix_neighbours="yes", out=None)


def test_trays_carry_their_candidates_and_copies():
    trays, grasps, scales = scenes.scene_trials(2, candidates=3, copies=2, objects=2)
    assert [len(s.objects) for s in trays] == [2, 2] and trays[0].to_mjcf() != trays[1].to_mjcf()
    for g, f in zip(grasps, scales):
        base = len(g) // 3
        assert f.shape == (len(g), 3) and np.all(f[:base] == 1) and not np.all(f[base:] == 1)


def test_the_full_batch_is_measured_at_the_world_engines_cap():
    from mjxgrasp.trials.mjx_engine import default_batch_size

    assert scenes.full_batch_size(True, 32768) == scenes.QUICK_FULL_BATCH
    assert scenes.full_batch_size(False, 32768) == 32768
    assert scenes.full_batch_size(False, None) == default_batch_size(1 << 30, "warp") == (
        32 if jax.default_backend() == "cpu" else 16384)


def test_bad_scene_counts_are_named():
    with pytest.raises(ValueError, match="batch_sizes"):
        scenes.run(batch_sizes=(0,), quick=True, out=None)
    for bad in (0, 8.0):                            # checked before anything runs
        with pytest.raises(ValueError, match=r"^max_batch: expected an integer >= 1, got "):
            scenes.run(batch_sizes=(1,), quick=True, max_batch=bad, out=None)
    for bad in (0, 1.5, None):
        with pytest.raises(ValueError, match=r"^baseline_scenes: expected an integer >= 1, got "):
            scenes.run(batch_sizes=(1,), quick=True, baseline_scenes=bad, out=None)


def test_the_command_passes_baseline_scenes_and_names_bad_ones(capsys):
    from mjxgrasp import cli

    assert cli.main(["bench", "scenes", "--quick", "--baseline-scenes", "0"]) == 2
    assert "baseline_scenes: expected an integer >= 1, got 0" in capsys.readouterr().err
    assert cli.main(["bench", "render", "--quick", "--baseline-scenes", "2"]) == 2
    assert "--baseline-scenes: only for 'bench scenes', given for 'bench render'" in capsys.readouterr().err
