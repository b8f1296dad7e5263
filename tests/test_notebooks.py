"""Every notebook runs top to bottom (in a temporary folder); a failing cell fails the test."""

from __future__ import annotations

from pathlib import Path

import nbclient
import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
#: What each notebook's last cells write (a notebook missing here fails: say what it makes).
WRITES = {"01_python_api.ipynb": ("suction.rrd",),
          "02_batch_labelling.ipynb": ("dataset/manifest.json", "dataset/recordings/u00000.rrd", "label_mix.png",
                                       "replay.rrd"),
          "03_review_recording.ipynb": ("job/plots/held_by_score.png", "review.rrd", "why.rrd"),
          "04_rankers.ipynb": ("templates.npz", "network.npz", "templates.rrd")}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path):
    nb = nbformat.read(path, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()   # raises on errors
    for name in WRITES[path.name]:
        assert (tmp_path / name).stat().st_size > 0
