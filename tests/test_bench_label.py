"""``mjxgrasp bench label``: a smoke run whose stage times account for the job's wall time."""

from __future__ import annotations

import json

import pytest

from mjxgrasp import cli

pytest.importorskip("pyarrow")


def test_bench_label_quick_accounts_for_the_wall_time(tmp_path, capsys):
    out = tmp_path / "rows.json"
    assert cli.main(["bench", "label", "--quick", "--json", str(out)]) == 0
    (row,) = json.loads(out.read_text())
    # one device, two lanes: one thread prepares units (scene, candidates) while another runs the
    # rollouts (and recordings); each lane's busy time fits in the wall time, the busier most of it
    preparing = row["scene_s"] + row["candidates_s"]
    labelling = row["rollouts_s"] + row["recording_s"]
    assert max(preparing, labelling) <= row["wall_s"] < preparing + labelling + row["writing_s"] + 5.0
    assert max(preparing, labelling) > 0.5 * row["wall_s"]
    assert row["trials"] > 0 and row["units"] == 5
    assert row["ratio_to_rollouts"] == pytest.approx(row["rollouts_s"] / row["wall_s"], rel=1e-6)
    assert "end-to-end / bare" in capsys.readouterr().out
    assert cli.main(["bench", "label", "--batch-sizes", "4"]) == 2
    assert "error: --batch-sizes: expected no batch sizes" in capsys.readouterr().err
