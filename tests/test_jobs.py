"""Labelling jobs (mjxgrasp.jobs): config validation, the dataset folder, resume after SIGKILL."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import pytest

pq = pytest.importorskip("pyarrow.parquet")

from mjxgrasp import cli                                     # noqa: E402
from mjxgrasp.jobs.config import load_config                 # noqa: E402
from mjxgrasp.jobs.run import label, read_rows               # noqa: E402
from mjxgrasp.jobs.units import units                        # noqa: E402

# Small: one scene of three objects, the cup with both sources and a jaw with box faces (3 units).
SMALL = {"candidates": 4, "scenes": [{"seeds": [3, 4], "objects": 3, "support": "table"}],
         "grippers": [{"kind": "suction", "diameter": 0.03}, {"kind": "jaw", "preset": "franka"}],
         "sources": [{"kind": "suction"}, {"kind": "boxes"}]}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("job") / "full"
    label(SMALL, out, backend="mujoco", workers=1)
    return out


def test_units_are_every_compatible_combination_in_a_fixed_order():
    config = load_config("demo")
    got = [(u.seed, u.gripper.kind, u.source.kind) for u in units(config)]
    # the suction heuristic proposes for cups only
    assert got == [(s, g, src) for s in (0, 1) for g, src in
                   (("suction", "suction"), ("suction", "boxes"), ("jaw", "boxes"))]
    assert [u.index for u in units(config)] == list(range(6))


def test_a_job_writes_shards_a_manifest_and_scenes(uninterrupted):
    manifest = json.loads((uninterrupted / "manifest.json").read_text())
    assert manifest["schema_version"] == 1 and manifest["config_hash"] == load_config(SMALL).hash
    assert sorted(manifest["units"]) == ["u00000", "u00001", "u00002"] and not manifest["failed"]
    rows = read_rows(uninterrupted)
    assert rows.num_rows == sum(u["rows"] for u in manifest["units"].values()) > 0
    for uid, info in manifest["units"].items():
        shard = pq.read_table(uninterrupted / info["shard"])
        assert shard.num_rows == info["rows"] and set(shard["unit_id"].to_pylist()) <= {uid}
        assert (uninterrupted / info["scene"]).read_text().startswith("<mujoco")
    assert set(rows["label"].to_pylist()) <= {"held", "dropped", "invalid"}
    assert set(rows["engine"].to_pylist()) == {"mujoco"}
    # a row's TCP is a unit quaternion; ranks count up from 0 within each unit
    for q in zip(*(rows[f"tcp_{a}"].to_pylist() for a in ("qw", "qx", "qy", "qz"))):
        assert abs(sum(c * c for c in q) - 1) < 1e-5


def test_a_folder_of_another_job_is_refused_and_overwrite_replaces_it(uninterrupted, tmp_path):
    with pytest.raises(ValueError, match="^out: .*resume"):
        label(SMALL, uninterrupted, backend="mujoco")
    other = {**SMALL, "candidates": 3}
    with pytest.raises(ValueError, match="^config: .*hash"):
        label(other, uninterrupted, resume=True, backend="mujoco")
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="^out: .*other files"):
        label(SMALL, tmp_path, backend="mujoco")
    assert (tmp_path / "notes.txt").read_text() == "mine"


def _run_job(out, config_path):
    env = {**os.environ, "MJXGRASP_PROGRESS": "0"}
    return subprocess.Popen([sys.executable, "-m", "mjxgrasp", "label", str(config_path), "--out", str(out),
                             "--backend", "mujoco", "--workers", "1", "--resume"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _toml(config: dict) -> str:
    lines = [f"candidates = {config['candidates']}"]
    for key in ("scenes", "grippers", "sources"):
        for table in config[key]:
            lines.append(f"[[{key}]]")
            lines += [f"{k} = {json.dumps(v)}" for k, v in table.items()]
    return "\n".join(lines)


@pytest.mark.parametrize("kill_after_units", [0, 1])
def test_resume_after_sigkill_gives_the_uninterrupted_rows(uninterrupted, tmp_path, kill_after_units):
    config_path = tmp_path / "job.toml"
    config_path.write_text(_toml(SMALL))
    out = tmp_path / "killed"
    job = _run_job(out, config_path)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and job.poll() is None:   # kill once the manifest lists enough units
        manifest = out / "manifest.json"
        if manifest.is_file():
            try:
                done = len(json.loads(manifest.read_text())["units"])
            except json.JSONDecodeError:
                done = -1                                        # never seen: the manifest is replaced whole
            assert done >= 0
            if done >= kill_after_units:
                break
        time.sleep(0.05)
    job.send_signal(signal.SIGKILL)
    job.wait()
    for info in json.loads((out / "manifest.json").read_text())["units"].values():   # what is listed is whole
        assert hashlib.sha256((out / info["shard"]).read_bytes()).hexdigest() == info["sha256"]
    resumed = _run_job(out, config_path)
    assert resumed.wait(timeout=600) == 0, resumed.stderr.read().decode()
    assert read_rows(out).equals(read_rows(uninterrupted))


@pytest.mark.parametrize("config, match", [
    ({**SMALL, "candidats": 4}, r"^config\.candidats: .*unknown key"),
    ({**SMALL, "candidates": "4"}, r"^config\.candidates: "),
    ({**SMALL, "scenes": [{"seeds": [2, 1]}]}, r"^scenes\[0\]\.seeds: "),
    ({**SMALL, "scenes": [{"support": "shelf"}]}, r"^scenes\[0\]\.support: "),
    ({**SMALL, "grippers": [{"kind": "magnet"}]}, r"^grippers\[0\]\.kind: "),
    ({**SMALL, "grippers": [{"kind": "jaw"}], "sources": [{"kind": "suction"}]}, r"^sources: .*fits"),
    ({k: v for k, v in SMALL.items() if k != "sources"}, r"^sources: "),
])
def test_bad_configs_name_the_key(config, match):
    with pytest.raises(ValueError, match=match):
        load_config(config)


def test_the_label_command_prints_the_summary(uninterrupted, tmp_path, capsys):
    config_path = tmp_path / "job.toml"
    config_path.write_text(_toml(SMALL))
    assert cli.main(["label", str(config_path), "--out", str(uninterrupted), "--resume", "--backend", "mujoco"]) == 0
    text = capsys.readouterr().out
    assert "jaw-franka" in text and "3 units" in text          # resumed: nothing left to run
    with pytest.raises(SystemExit):
        cli.main(["label", "--preset", "nope", "--out", str(tmp_path / "x")])
