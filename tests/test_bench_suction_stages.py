"""mjxgrasp bench suction-stages: every stage of the heuristic timed on its own, in order."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from mjxgrasp.bench import suction_stages
from mjxgrasp.cli import main


def test_every_stage_is_a_row_with_its_share():
    rows = suction_stages.run(batch_sizes=(2,), quick=True, out=None)
    assert [r["stage"] for r in rows] == list(suction_stages.STAGES)
    assert all(r["batch"] == 2 and r["ms_per_image"] > 0 and r["compile_s"] > 0 for r in rows)
    assert sum(r["share"] for r in rows[:-1]) == pytest.approx(1.0)
    table = suction_stages.format_table(rows)
    assert table.splitlines()[0].split()[:2] == ["stage", "device"] and "ray check" in table


def test_bad_batch_sizes_are_named(capsys):
    with pytest.raises(ValueError, match=r"^batch_sizes: expected positive integers, got \[0\]"):
        suction_stages.run(batch_sizes=(0,), quick=True, out=None)
    assert main(["bench", "suction-stages", "--batch-sizes", "0", "--quick"]) == 2
    assert "batch_sizes: expected positive integers" in capsys.readouterr().err


def test_the_command_says_whether_first_calls_compile():
    """A fresh process (JAX's cache setting is per process) with the cache turned off."""
    out = subprocess.run([sys.executable, "-m", "mjxgrasp", "bench", "suction-stages", "--quick", "--batch-sizes", "1"],
                         capture_output=True, text=True, timeout=300, env={**os.environ, "MJXGRASP_COMPILE_CACHE": "0"})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("compilation cache: off (first calls compile)") and "whole" in out.stdout
