"""The command line, the demo, the packaged assets and the built wheel."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import mjxgrasp as mg
from mjxgrasp import cli, scenes
from mjxgrasp.world.scene import PACKAGED_FOOD


ROOT = Path(__file__).resolve().parents[1]


def test_suction_command_on_png_and_camera_json(tmp_path, box_scene, capsys):
    frame, _ = box_scene
    Image.fromarray(np.round(frame.depth * 1000).astype(np.uint16)).save(tmp_path / "depth.png")
    (tmp_path / "camera.json").write_text(json.dumps(frame.camera.to_dict()))
    out, rrd = tmp_path / "grasps.json", tmp_path / "run.rrd"
    status = cli.main(["suction", str(tmp_path / "depth.png"), "--camera", str(tmp_path / "camera.json"),
                       "--out", str(out), "--rrd", str(rrd)])
    assert status == 0
    grasps = json.loads(out.read_text())
    assert grasps and grasps[0]["rank"] == 0 and grasps[0]["frame"] == "world"
    assert abs(grasps[0]["position"][2] - 0.06) < 0.003       # the box top, table removed
    assert rrd.stat().st_size > 0
    assert "rank" in capsys.readouterr().out


def test_suction_command_reports_bad_input(tmp_path, capsys):
    np.save(tmp_path / "depth.npy", np.full((240, 320), 0.5, np.float32))
    (tmp_path / "camera.json").write_text(json.dumps({"fx": -1, "fy": 400, "cx": 160, "cy": 120,
                                                      "width": 320, "height": 240}))
    status = cli.main(["suction", str(tmp_path / "depth.npy"), "--camera", str(tmp_path / "camera.json")])
    assert status == 2
    assert "fx: expected a finite number > 0" in capsys.readouterr().err


def test_demo_prints_ranked_grasps_and_writes_a_recording(tmp_path, capsys):
    rrd = tmp_path / "demo.rrd"
    assert cli.main(["demo", "--rrd", str(rrd), "--out", str(tmp_path / "g.json")]) == 0
    text = capsys.readouterr().out
    assert "object" in text and "grasps (world frame)" in text
    grasps = json.loads((tmp_path / "g.json").read_text())
    assert len(grasps) >= 8
    seg = mg.Scene.packaged_food(n_objects=6, seed=0).render_depth().segmentation
    hit = {int(seg[int(round(g["uv"][1])), int(round(g["uv"][0]))]) for g in grasps}
    assert min(hit) >= 0 and len(hit) >= 5                # grasps on most objects, none on the tray
    assert rrd.stat().st_size > 0
    labelled = [line.split() for line in text.splitlines() if line.strip().split(" ")[0].isdigit()
                and "trials:" not in line and ("held" in line or "dropped" in line or "invalid" in line)]
    assert len(labelled) == len(grasps)                   # every candidate was simulated and labelled
    assert f"{len(grasps)} trials:" in text


def test_evaluate_command_labels_candidates_and_writes_outcomes(tmp_path, capsys):
    out, rrd = tmp_path / "outcomes.json", tmp_path / "run.rrd"
    assert cli.main(["evaluate", "--preset", "packaged_food", "--source", "suction", "--n", "6", "--backend", "mujoco",
                     "--workers", "1", "--out", str(out), "--rrd", str(rrd), "--log-trials", "1"]) == 0
    text = capsys.readouterr().out
    records = json.loads(out.read_text())
    assert len(records) == 6 and all(r["label"].split(":")[0] in ("held", "dropped", "invalid") for r in records)
    counts = {k: sum(r["label"].startswith(k) for r in records) for k in ("held", "dropped", "invalid")}
    assert f"6 trials: {counts['held']} held, {counts['dropped']} dropped, {counts['invalid']} invalid" in text
    assert rrd.stat().st_size > 0
    from mjxgrasp.labelled import load_labelled

    grasps, outcomes = load_labelled(out)                   # the grasps and their outcomes, joined row by row
    assert len(grasps) == 6 and outcomes.names == [r["label"] for r in records] and outcomes.engine == "mujoco"
    assert cli.main(["evaluate", "--n", "0", "--backend", "mujoco"]) == 2
    assert "n: expected an integer >= 1" in capsys.readouterr().err


def _not_json(constant: str):
    raise ValueError(f"not JSON: {constant}")


def test_boxes_command_prints_boxes_per_object_and_writes_a_recording(tmp_path, capsys):
    out, rrd = tmp_path / "boxes.json", tmp_path / "boxes.rrd"
    assert cli.main(["boxes", "--preset", "packaged_food", "--seed", "0", "--out", str(out), "--rrd", str(rrd)]) == 0
    text = capsys.readouterr().out
    records = json.loads(out.read_text(), parse_constant=_not_json)       # strict JSON: no NaN
    assert sorted(p.name for p in tmp_path.iterdir()) == ["boxes.json", "boxes.rrd"]   # no temporary files left
    objects = {r["object"] for r in records["boxes"]}
    assert len(objects) == 6 and all(f" {i}  " in text for i in objects)          # one table row per object
    assert "kept/hypotheses" in text and "hypotheses: kept" in text and rrd.stat().st_size > 0
    assert len(records["grasps"]) == int(text.split("hypotheses: kept ")[1].split(",")[0])


def test_evaluate_command_labels_box_candidates(capsys):
    assert cli.main(["evaluate", "--source", "boxes", "--gripper", "jaw", "--n", "4", "--backend", "mujoco",
                     "--workers", "1"]) == 0
    text = capsys.readouterr().out
    assert "4 box-face jaw candidates" in text and "4 trials:" in text
    assert cli.main(["evaluate", "--source", "suction", "--gripper", "jaw", "--backend", "mujoco"]) == 2
    assert "--gripper: expected suction with --source suction" in capsys.readouterr().err


def test_scene_command_writes_mjcf_depth_and_recording(tmp_path, capsys):
    mujoco = pytest.importorskip("mujoco")
    xml, depth, rrd = tmp_path / "scene.xml", tmp_path / "depth.npy", tmp_path / "scene.rrd"
    assert cli.main(["scene", "--preset", "packaged_food", "--seed", "2", "--n-objects", "4", "--out", str(xml),
                     "--render", str(depth), "--profile", "test", "--noise", "--rrd", str(rrd)]) == 0
    model = mujoco.MjModel.from_xml_path(str(xml))
    assert model.njnt == 4                                    # one free joint per object
    d = np.load(depth)
    assert d.shape == (120, 160) and 0.4 < np.median(d[d > 0]) < 0.65
    assert rrd.stat().st_size > 0
    printed = capsys.readouterr().out
    names = [line.split()[1] for line in printed.splitlines()[2:6]]
    assert all(n in dict.fromkeys(p[0] for p in PACKAGED_FOOD) for n in names)


@pytest.mark.parametrize("name", ["table.xml", "tray.xml", "bin.xml", "parallel_jaw.xml", "suction_gripper.xml"])
def test_scenes_are_packaged_and_load_in_mujoco(name):
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_path(str(scenes.path(name)))
    assert model.ngeom >= 1
    if name in ("table.xml", "tray.xml", "bin.xml"):
        assert model.site("placement_area").size[0] > 0
    assert json.loads(scenes.path("packaged_food_depth.json").read_text())["primitives"]


def test_built_wheel_ships_kernels_and_scenes(tmp_path):
    # built from a copy without the checkout's build/ folder, whose stale files setuptools would ship
    source = tmp_path / "source"
    shutil.copytree(ROOT, source, ignore=lambda folder, names: [
        n for n in names if n.startswith(".") or n in ("build", "__pycache__") or n.endswith(".egg-info")])
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp_path), str(source)], check=True, capture_output=True)
    wheel = next(tmp_path.glob("mjxgrasp-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for required in ("mjxgrasp/__init__.py", "mjxgrasp/kernels/__init__.py", "mjxgrasp/kernels/suction.py",
                     "mjxgrasp/kernels/depth.py", "mjxgrasp/kernels/raycast.py", "mjxgrasp/scenes/table.xml",
                     "mjxgrasp/scenes/tray.xml", "mjxgrasp/scenes/bin.xml",
                     "mjxgrasp/scenes/packaged_food_depth.json", "mjxgrasp/bench/__init__.py",
                     "mjxgrasp/trials/rules.py", "mjxgrasp/world/scene.py", "mjxgrasp/candidates/suction.py",
                     "mjxgrasp/log/trials.py"):
        assert required in names, required
    assert set(_source_packages()) <= {n[:-len("/__init__.py")].replace("/", ".") for n in names
                                       if n.endswith("/__init__.py")}
    assert not any(n.startswith(("kernels/", "scenes/", "tests/")) for n in names)
    for xml in ("parallel_jaw.xml", "suction_gripper.xml"):
        assert f"mjxgrasp/scenes/{xml}" in names
    # installed from the wheel alone (not the editable checkout), the package imports and finds its scenes
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True, capture_output=True)
    # every subpackage must come from the wheel: the editable checkout's finder would otherwise
    # supply one the wheel lacks
    probe = ("import importlib, sys, mjxgrasp.kernels.suction, mjxgrasp.scenes as s; "
             "print(s.path('tray.xml').is_file()); "
             "[print(importlib.import_module(p).__file__) for p in sys.argv[1:]]")
    out = subprocess.run([sys.executable, "-c", probe, *_source_packages()], capture_output=True, text=True,
                         cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(site)}, check=True).stdout.split()
    assert out[0] == "True"
    assert all(path.startswith(str(site)) for path in out[1:]), out[1:]


def _source_packages() -> list[str]:
    """Dotted names of the packages in the source tree, as installed (``kernels``, ``scenes``
    become ``mjxgrasp.kernels``, ``mjxgrasp.scenes``)."""
    names = []
    for top in ("mjxgrasp", "kernels", "scenes"):
        for init in sorted((ROOT / top).glob("**/__init__.py")):
            parts = init.parent.relative_to(ROOT).parts
            names.append(".".join(parts if top == "mjxgrasp" else ("mjxgrasp", *parts)))
    return names
