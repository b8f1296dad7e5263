"""``mjxgrasp bench label``: a smoke run whose stage times add up to the job's wall time."""

from __future__ import annotations

import json

import pytest

from mjxgrasp import cli

pytest.importorskip("pyarrow")


def test_bench_label_quick_accounts_for_the_wall_time(tmp_path, capsys):
    out = tmp_path / "rows.json"
    assert cli.main(["bench", "label", "--quick", "--json", str(out)]) == 0
    (row,) = json.loads(out.read_text())
    stages = sum(row[f"{s}_s"] for s in ("scene", "candidates", "rollouts", "recording", "writing"))
    # one device: the stages run one after another, inside the job's wall time, and make up most of it
    assert 0.5 * row["wall_s"] < stages <= row["wall_s"]
    assert row["trials"] > 0 and row["units"] == 5
    assert row["ratio_to_rollouts"] == pytest.approx(row["rollouts_s"] / row["wall_s"], rel=1e-6)
    assert "end-to-end / bare" in capsys.readouterr().out
    assert cli.main(["bench", "label", "--batch-sizes", "4"]) == 2
    assert "error: --batch-sizes: expected no batch sizes" in capsys.readouterr().err
