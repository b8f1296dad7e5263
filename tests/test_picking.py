"""The picking evaluation (mjxgrasp.picking): the protocol's guarantees on a small config, its
determinism, resuming, the clearing protocol, the tables' numbers and the config's errors."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.cli import main
from mjxgrasp.picking import evaluate_picking
from mjxgrasp.picking.config import PRESETS, config_from_dict, load_picking_config
from mjxgrasp.picking.protocol import Attempt, Cycle
from mjxgrasp.picking.tables import markdown, paper_numbers, rows

SMALL = {"cycles": 3, "candidates": 8,
         "scenes": {"preset": "packaged_food", "objects": 2, "support": "tray", "first_seed": 7},
         "gripper": {"kind": "suction"},
         "methods": [{"kind": "suction", "name": "paper"}, {"kind": "suction", "c": 0.7}, {"kind": "random"},
                     {"kind": "oracle"}]}


def small(**changes) -> dict:
    return json.loads(json.dumps({**SMALL, **changes}))


def outcome_of(cycles):
    """What a run decided, without its timings."""
    return [(c.method, c.tray, c.step, c.removed, c.objects, c.candidates, c.attempts) for c in cycles]


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """The small config's run, trials in this process, one tray at a time."""
    return evaluate_picking(small(), tmp_path_factory.mktemp("fresh"), workers=1, parallel=1, progress=False)


def _by(result, method):
    return {c.tray: c for c in result.cycles if c.method == method}


def test_oracle_is_a_ceiling_and_random_a_floor(fresh):
    heuristics = [m.name for m in load_picking_config(small()).methods if m.kind == "suction"]
    oracle = _by(fresh, "oracle")
    assert sorted(oracle) == [7, 8, 9]
    for name in heuristics + ["uniform random"]:
        for tray, cycle in _by(fresh, name).items():
            if cycle.success_at:
                assert oracle[tray].success_at == 1, (name, tray)
    table = {r.method: r for r in fresh.table}
    for name in heuristics:
        assert table["oracle"].top1 >= table[name].top3 >= table[name].top1
        assert table["uniform random"].top1 <= table[name].top1
    assert table["oracle"].top1 == table["oracle"].top3
    # random surface points (bottoms, sides against neighbours) are a floor the heuristic clears
    assert table["uniform random"].top1 < table["paper"].top1


def test_a_cycle_is_best_first_and_stops_at_the_first_hold(fresh):
    for c in fresh.cycles:
        if c.method == "oracle":
            continue
        ranks = [a.rank for a in c.attempts]
        assert ranks == list(range(len(ranks))) and len(ranks) <= 3
        assert all(a.label != "held" for a in c.attempts[:-1])
        assert len(ranks) == 3 or c.success_at or len(ranks) == c.candidates
        for a in c.attempts:
            assert (a.object >= 0) == bool(a.name)


def test_the_run_does_not_depend_on_workers_or_trays_in_flight(fresh, tmp_path):
    other = evaluate_picking(small(), tmp_path, workers=2, parallel=3, progress=False)
    assert outcome_of(other.cycles) == outcome_of(fresh.cycles)


def test_a_killed_run_resumes_to_the_same_results(fresh, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text((fresh.files[0].parent / "config.json").read_text())
    lines = (fresh.files[0].parent / "cycles.jsonl").read_text().splitlines()
    methods = len(SMALL["methods"])
    (run / "cycles.jsonl").write_text("\n".join(lines[:methods]) + "\n" + lines[methods][:40])   # killed mid-line
    with pytest.raises(ValueError, match=r"^out: .*--resume"):
        evaluate_picking(small(), run, workers=1, progress=False)
    resumed = evaluate_picking(small(), run, workers=1, parallel=1, progress=False, resume=True)
    assert resumed.summary["resumed_cycles"] == methods
    assert outcome_of(resumed.cycles) == outcome_of(fresh.cycles)
    with pytest.raises(ValueError, match=r"^config: .*another config"):
        evaluate_picking(small(candidates=4), run, workers=1, progress=False, resume=True)
    with pytest.raises(ValueError, match=r"^config: .*only more cycles"):
        evaluate_picking(small(cycles=2), run, workers=1, progress=False, resume=True)
    saved = json.loads((run / "config.json").read_text())      # as runs before 2026-12-18 wrote a preset's scenes
    (run / "config.json").write_text(json.dumps({**saved, "scenes": {**saved["scenes"], "scale": 1.0,
                                                                      "decompose": False}}))
    longer = evaluate_picking(small(cycles=4), run, workers=1, progress=False, resume=True)
    assert outcome_of([c for c in longer.cycles if c.tray < 10]) == outcome_of(fresh.cycles)
    assert sorted(c.tray for c in longer.cycles if c.method == "paper") == [7, 8, 9, 10]


def test_the_folder_holds_tables_and_cycles(fresh):
    folder = fresh.files[0].parent
    table = (folder / "table.md").read_text()
    assert table.startswith("| method | cycles | top-1 [95% CI]")
    assert "| paper | 3 | 100.0% [43.8, 100.0]" in table
    lines = (folder / "cycles.csv").read_text().splitlines()
    assert len(lines) == 1 + 3 * len(SMALL["methods"])
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["cycles"] == 12 and summary["device"] and summary["config"]["protocol"] == "fresh"
    attempts = sum(len(c.attempts) for c in fresh.cycles if c.method != "oracle")
    assert 0 < summary["trials"] <= attempts + sum(c.candidates for c in fresh.cycles if c.method == "oracle")


def test_clearing_a_tray_takes_the_held_object_out(tmp_path):
    config = small(protocol="clear", cycles=3, methods=[{"kind": "suction", "name": "paper"}])
    result = evaluate_picking(config, tmp_path, workers=1, progress=False)
    cycles = result.cycles
    assert [(c.tray, c.step, c.objects) for c in cycles] == [(7, 0, 2), (7, 1, 1), (8, 0, 2)]
    first = cycles[0]
    assert first.success_at and cycles[1].removed == (first.attempts[first.success_at - 1].object,)
    assert cycles[2].removed == ()


def test_a_scene_without_an_object():
    scene = mg.Scene.packaged_food(3, seed=2)
    rest = scene.without([1])
    assert [o.name for o in rest.objects] == [scene.objects[0].name, scene.objects[2].name]
    assert np.allclose(rest.poses[:, :3], scene.poses[[0, 2], :3], atol=2e-3)   # nothing rested on it
    with pytest.raises(ValueError, match=r"^indices: expected object indices from 0 to 2, got \[3\]"):
        scene.without([3])
    with pytest.raises(ValueError, match=r"^indices: expected fewer than all 3 objects"):
        scene.without([0, 1, 2])


def _cycle(method, success_at, attempts=3, seconds=0.1):
    tried = [Attempt(k, "dropped", "", 0, "a") for k in range(attempts)]
    if success_at:
        tried = tried[:success_at - 1] + [Attempt(success_at - 1, "held", "", 0, "a")]
    return Cycle(method, 0, 0, (), 2, 8, seconds, tuple(tried))


def test_rows_count_top1_and_top3_with_wilson_intervals():
    config = load_picking_config(small())
    cycles = ([_cycle("paper", 1)] * 6 + [_cycle("paper", 2)] * 2 + [_cycle("paper", 3)] + [_cycle("paper", 0)]
              + [_cycle("uniform random", 0, seconds=float("nan"))] * 10)
    table = {r.method: r for r in rows(cycles, config.methods, 3)}
    paper = table["paper"]
    assert (paper.cycles, paper.top1, paper.top3) == (10, 6, 9)
    assert paper.top1_interval == pytest.approx((0.3127, 0.8318), abs=1e-4)      # Wilson, z = 1.96
    assert paper.ms_median == pytest.approx(100.0)
    assert np.isnan(table["uniform random"].ms_median)
    assert table["oracle"].cycles == 0
    text = markdown(list(table.values()))
    assert "| paper | 10 | 60.0% [31.3, 83.2] | 90.0% [59.6, 98.2] | 100.0 (100.0-100.0) | top-1 94%" in text


def test_paper_numbers_sit_beside_the_papers_settings():
    specs = {m.name: m for m in load_picking_config("suction").methods}
    assert paper_numbers(specs["paper (A5 c0.9 T5)"]).startswith("top-1 94%")
    assert paper_numbers(specs["no ray casting"]) == "top-1 77%, ~170 ms"
    assert paper_numbers(specs["no pruning"]) == "top-3 97%"
    assert paper_numbers(specs["heuristic A5 c0.7 T5"]) == "top-1 83%"
    assert paper_numbers(specs["heuristic A3 c0.9 T5"]) == ""
    # the paper's Table 3: one setting varied at a time; the grid's paper row is the explicit one
    assert sum(m.kind == "suction" for m in specs.values()) == 3 + 2 + 2 + 3
    assert len(load_picking_config("suction").methods) == len(specs)


def test_the_wrench_check_is_a_row_of_its_own():
    config = config_from_dict(small(methods=[{"kind": "suction"}, {"kind": "suction", "wrench": True}]))
    assert [(m.name, m.wrench) for m in config.methods] == [("heuristic A5 c0.9 T5", False),
                                                            ("heuristic A5 c0.9 T5, wrench check", True)]
    assert ["wrench" in row and row["wrench"] for row in config.to_dict()["methods"]] == [False, True]


def test_a_full_grid_is_every_combination():
    config = config_from_dict(small(methods=[{"kind": "suction-grid", "A": [3, 5], "c": [0.8, 0.9], "T": [2],
                                              "design": "full"}]))
    assert sorted((m.heuristic.A, m.heuristic.c, m.heuristic.T) for m in config.methods) == [
        (3, 0.8, 2), (3, 0.9, 2), (5, 0.8, 2), (5, 0.9, 2)]


@pytest.mark.parametrize("changes, message", [
    ({"methods": [{"kind": "grasp-net"}]}, r"^methods\[0\]\.kind: expected one of \('suction', 'suction-grid'"),
    ({"methods": [{"kind": "suction-grid", "c": []}]}, r"^methods\[0\]\.c: expected a non-empty list"),
    ({"methods": [{"kind": "suction-grid", "A": [4]}]}, r"^methods\[0\]\[1\]\.A: expected an odd"),
    ({"methods": [{"kind": "random"}, {"kind": "random"}]}, r"^methods: expected every row named once.*'uniform random' twice"),
    ({"methods": []}, r"^methods: expected a non-empty array"),
    ({"methods": [{"kind": "random", "A": 5}]}, r"^methods\[0\]\.A: expected no setting for kind = 'random'"),
    ({"methods": [{"kind": "ranker", "model": "nowhere.npz"}]}, r"^methods\[0\]\.model: expected the path of a ranker"),
    ({"gripper": {"kind": "jaw"}}, r"^methods: expected methods that fit the jaw gripper"),
    ({"mask": "support", "methods": [{"kind": "boxes"}]}, r"^mask: expected objects for box-face methods"),
    ({"protocol": "forever"}, r"^protocol: expected one of \('fresh', 'clear'\), got 'forever'"),
    ({"cycles": 0}, r"^cycles: expected an integer from 1"),
    ({"scenes": {"seeds": [0, 4]}}, r"^scenes\.seeds: expected no seeds"),
    ({"attempt": 3}, r"^config\.attempt: "),
    ({"methods": [{"kind": "suction", "wrench": 1}]}, r"^methods\[0\]\.wrench: expected true or false, got 1"),
    ({"methods": [{"kind": "random", "wrench": True}]}, r"^methods\[0\]\.wrench: expected no setting for kind = 'random'"),
    ({"trial": {"fix_neighbours": True}}, r"^trial\.fix_neighbours: expected false in a picking evaluation"),
])
def test_bad_configs_are_refused_by_name(changes, message):
    with pytest.raises(ValueError, match=message):
        config_from_dict(small(**changes))


def test_a_scene_source_without_candidates_is_an_error(tmp_path):
    # a 150 mm cup fits on nothing of a tray of two small packs: the heuristic proposes no grasp
    config = small(gripper={"kind": "suction", "diameter": 0.15}, methods=[{"kind": "suction"}],
                   scenes={"preset": "packaged_food", "objects": 1, "support": "tray", "first_seed": 2})
    with pytest.raises(ValueError, match=r"^scenes: expected scenes on which the methods propose candidates"):
        evaluate_picking(config, tmp_path, workers=1, progress=False)


def test_the_command_line_names_bad_input(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('protocol = "fresh"\n[scenes]\n[gripper]\nkind = "suction"\n[[methods]]\nkind = "magic"\n')
    assert main(["picking", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert re.search(r"error: methods\[0\]\.kind: expected one of", capsys.readouterr().err)
    assert main(["picking", "no-such-preset", "--out", str(tmp_path / "out")]) == 2
    assert "a TOML file or one of the presets ['jaw', 'suction', 'suction-quick', 'suction-ycb']" in capsys.readouterr().err
    assert sorted(PRESETS) == ["jaw", "suction", "suction-quick", "suction-ycb"]


def test_sampled_cycles_are_recorded_with_their_attempts(tmp_path):
    from rrd_reading import read_recording

    config = small(cycles=1, recordings=1, methods=[{"kind": "suction", "name": "paper"}, {"kind": "oracle"}])
    result = evaluate_picking(config, tmp_path, workers=1, progress=False)
    paths = sorted((tmp_path / "recordings").glob("*.rrd"))
    assert [p.name for p in paths] == ["oracle_tray7_step0.rrd", "paper_tray7_step0.rrd"]
    data, views = read_recording(paths[1])
    attempts = result.cycles[0].attempts
    labels = data["/world/attempts"]["Arrows3D:labels"][1]
    assert len(labels) == len(attempts) and str(labels[-1]).endswith("held")
    assert "/world/camera/image/depth" in data and "/world/trials/0/plots/seal_gap" in data


def test_the_jaw_protocol_clears_a_table_with_box_faces(tmp_path):
    config = small(protocol="clear", cycles=2, gripper={"kind": "jaw", "preset": "franka"},
                   scenes={"preset": "packaged_food", "objects": 2, "support": "table", "first_seed": 3},
                   methods=[{"kind": "boxes"}, {"kind": "random"}, {"kind": "oracle"}])
    result = evaluate_picking(config, tmp_path, workers=1, progress=False)
    boxes = [c for c in result.cycles if c.method == "box faces"]
    assert len(boxes) == 2 and boxes[0].candidates > 0 and np.isfinite(boxes[0].seconds)
    for c in result.cycles:
        assert c.objects == (1 if c.removed else 2) and all(a.object < 2 for a in c.attempts)
        if c.step == 1:      # the tray's second cycle comes after a success that took one item out
            assert len(c.removed) == 1
    table = {r.method: r for r in result.table}
    assert table["oracle"].top1 >= max(table["box faces"].top3, table["uniform random"].top3)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_a_preset_written_out_reads_back_as_itself(name):
    config = load_picking_config(name)
    written = config.to_dict()
    assert config_from_dict(json.loads(json.dumps(written))) == config
    assert not {"scale", "mass", "density", "decompose", "meshes"} & set(written["scenes"])


def test_a_mesh_folder_config_written_out_reads_back_as_itself(tmp_path):
    import trimesh

    trimesh.creation.box((0.05, 0.04, 0.03)).export(tmp_path / "box.stl")
    config = config_from_dict(small(scenes={"meshes": str(tmp_path), "objects": 1, "scale": 1.0, "density": 500.0},
                                    methods=[{"kind": "suction-grid", "c": [0.8, 0.9]}]))
    written = config.to_dict()
    assert "preset" not in written["scenes"] and written["scenes"]["density"] == 500.0
    assert config_from_dict(written) == config
