"""README's Python snippets run as written (in a folder with the files they name), on this CPU.

Each ``python`` block of README.md is executed verbatim, in order, each in its own namespace;
the first one reads ``depth.png`` and ``camera.json``, which are written here from the default
scene's overhead view (the small test camera, so the suction kernels compile quickly).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import mjxgrasp as mg

README = Path(__file__).resolve().parents[1] / "README.md"


def _snippets() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def _write_frame_files(folder: Path) -> None:
    scene = mg.Scene.packaged_food()
    camera = scene.default_camera("test")
    frame = scene.render_depth(camera)
    millimetres = np.rint(frame.depth * 1000.0).astype(np.uint16)
    Image.fromarray(millimetres).save(folder / "depth.png")
    (folder / "camera.json").write_text(json.dumps(camera.to_dict()))


def test_readme_has_the_snippets_this_test_runs():
    snippets = _snippets()
    assert len(snippets) == 3, "README's Python blocks changed: check that this test still runs them all"
    assert "load_frame" in snippets[0] and "mg.evaluate" in snippets[1] and "mg.decompose_boxes" in snippets[2]


def test_ci_runs_the_readme_test_command():
    """.ci/run ends with the test command README gives (CI must run what users are told to)."""
    commands = [c.strip() for c in re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S)
                if "pytest" in c]
    assert len(commands) == 1, commands
    ci = (README.parent / ".ci" / "run").read_text().strip().splitlines()
    assert ci[-1] == commands[0]


@pytest.mark.parametrize("index", range(3))
def test_readme_snippet_runs_as_written(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if index == 0:
        _write_frame_files(tmp_path)
    namespace: dict = {}
    exec(compile(_snippets()[index], f"README.md python block {index + 1}", "exec"), namespace)
    if index == 0:
        assert len(namespace["best"]) > 0                                  # grasps on the tray's objects
    elif index == 1:
        out = namespace["out"]
        assert out.engine == "mujoco"                                      # the CPU default (no accelerator here)
        assert len(out) == len(namespace["grasps"]) and out.robustness is not None
        assert out.counts()["held"] > 0
    else:
        assert namespace["boxes"].valid.any() and len(namespace["grasps"]) > 0
