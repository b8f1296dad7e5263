"""``mjxgrasp bench templates``: the NumPy baseline is the kernel's distance, and a smoke run."""

from __future__ import annotations

import numpy as np
import pytest

from mjxgrasp import cli
from mjxgrasp.bench import numpy_templates
from mjxgrasp.bench import templates as bench
from mjxgrasp.kernels import templates as kt


def test_numpy_baseline_is_the_kernels_distance_on_a_hand_made_pair():
    """Two 2 x 2 templates: one surface cell 10 mm apart (weight 1), one background pair 20 mm apart
    (weight 0.25), one surface against empty 30 mm apart (weight 1); 2 surface cells:
    (10 + 0.25 * 20 + 30) / 2 = 22.5 mm."""
    ha = np.array([[[0.0, -0.02], [0.01, 0.0]]], np.float32)
    ta = np.array([[[kt.SURFACE, kt.BACKGROUND], [kt.EMPTY, kt.OCCLUDED]]], np.int8)
    hb = np.array([[[0.01, 0.0], [-0.02, 0.0]]], np.float32)
    tb = np.array([[[kt.SURFACE, kt.BACKGROUND], [kt.SURFACE, kt.OCCLUDED]]], np.int8)
    expected = (0.01 + 0.25 * 0.02 + 0.03) / 2
    assert numpy_templates.pairwise_distances(ha, ta, hb, tb, 1.0, 0.25)[0, 0] == pytest.approx(expected, rel=1e-6)
    assert float(kt.distance(ha[0], ta[0], hb[0], tb[0], 1.0, 0.25)) == pytest.approx(expected, rel=1e-6)


def test_bench_templates_quick_run(capsys):
    assert cli.main(["bench", "templates", "--quick", "--batch-sizes", "40"]) == 0
    text = capsys.readouterr().out
    assert "40 x 40" in text and "max difference" in text
    rows = bench.run(quick=True, batch_sizes=(40,), out=None)
    assert [r["backend"] for r in rows] == ["numpy", "jax"] and all(r["agree"] for r in rows)
    assert rows[1]["speedup_vs_numpy"] > 0 and rows[0]["candidates"] == rows[0]["library"] == 40
    with pytest.raises(ValueError, match="^batch_sizes: expected positive integers"):
        bench.run(batch_sizes=(0,), out=None)
