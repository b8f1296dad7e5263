"""Labelling jobs (mjxgrasp.jobs): config validation, the dataset folder, resume after SIGKILL."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pq = pytest.importorskip("pyarrow.parquet")

import mjxgrasp as mg                                        # noqa: E402
from mjxgrasp import cli                                     # noqa: E402
from mjxgrasp.jobs.config import load_config                 # noqa: E402
from mjxgrasp.jobs.run import label                          # noqa: E402
from mjxgrasp.jobs.dataset import Dataset                    # noqa: E402
from mjxgrasp.jobs.units import run_unit, units              # noqa: E402
from mjxgrasp.rotations import pose_matrix, quat_to_matrix   # noqa: E402

# Small: one scene of three objects; the cup with the suction heuristic and box faces, the jaw
# with box faces and the uniform baseline (4 units).
SMALL = {"candidates": 4, "scenes": [{"seeds": [3, 4], "objects": 3, "support": "table"}],
         "grippers": [{"kind": "suction", "diameter": 0.03}, {"kind": "jaw", "preset": "franka"}],
         "sources": [{"kind": "suction"}, {"kind": "boxes"}, {"kind": "uniform"}]}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("job") / "full"
    label(SMALL, out, backend="mujoco", workers=1)
    return out


def test_units_are_every_compatible_combination_in_a_fixed_order():
    config = load_config("demo")
    got = [(u.seed, u.gripper.kind, u.source.kind) for u in units(config)]
    # the suction heuristic proposes for cups only
    assert got == [(s, g, src) for s in (0, 1) for g, src in (("suction", "suction"), ("suction", "boxes"),
                   ("suction", "uniform"), ("jaw", "boxes"), ("jaw", "uniform"))]
    assert [u.index for u in units(config)] == list(range(10))


def test_a_job_writes_shards_a_manifest_and_scenes(uninterrupted):
    manifest = json.loads((uninterrupted / "manifest.json").read_text())
    assert manifest["schema_version"] == 1 and manifest["config_hash"] == load_config(SMALL).hash
    assert manifest["devices"] and manifest["versions"]["mujoco"]
    assert sorted(manifest["units"]) == [f"u0000{i}" for i in range(5)] and not manifest["failed"]
    rows = Dataset.open(uninterrupted).table()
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
    with pytest.raises(ValueError, match="^out: "):
        label(SMALL, "/proc/mjxgrasp-dataset", backend="mujoco")          # a folder that cannot be made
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
    assert Dataset.open(out).table().equals(Dataset.open(uninterrupted).table())


@pytest.mark.parametrize("config, match", [
    ({**SMALL, "candidats": 4}, r"^config\.candidats: .*unknown key"),
    ({**SMALL, "candidates": "4"}, r"^config\.candidates: "),
    ({**SMALL, "scenes": [{"seeds": [2, 1]}]}, r"^scenes\[0\]\.seeds: "),
    ({**SMALL, "scenes": [{"support": "shelf"}]}, r"^scenes\[0\]\.support: "),
    ({**SMALL, "grippers": [{"kind": "magnet"}]}, r"^grippers\[0\]\.kind: "),
    ({**SMALL, "sources": [{"kind": "suction", "A": 4}]}, r"^sources\[0\]\.A: .*odd"),
    ({**SMALL, "sources": [{"kind": "suction", "c": 1.5}]}, r"^sources\[0\]\.c: "),
    ({**SMALL, "sources": [{"kind": "boxes", "A": 5}]}, r"^sources\[0\]\.A: .*suction"),
    ({**SMALL, "trial": {"hold_tme": 0.2}}, r"^trial\.hold_tme: .*unknown key"),
    ({**SMALL, "perturb": -1}, r"^perturb: "),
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
    assert "jaw-franka" in text and "5 units" in text          # resumed: nothing left to run
    with pytest.raises(SystemExit):
        cli.main(["label", "--preset", "nope", "--out", str(tmp_path / "x")])


def test_rows_read_back_as_the_units_grasps_and_outcomes(uninterrupted):
    """The dataset's rows of a unit are what running that unit again gives (units are deterministic)."""
    dataset = Dataset.open(uninterrupted)
    unit_of_row = dataset.table()["unit"].to_numpy()
    for index in (1, 3):                                            # the cup's box faces, the jaw's box faces
        rows = np.flatnonzero(unit_of_row == index)
        again = run_unit(units(dataset.config)[index], dataset.config, backend="mujoco", workers=1)
        grasps, outcomes = dataset.grasps(rows), dataset.outcomes(rows)
        np.testing.assert_allclose(grasps.position, again.grasps.position, atol=1e-6)
        np.testing.assert_allclose(grasps.rotation, again.grasps.rotation, atol=1e-5)
        assert outcomes.label.tolist() == again.outcomes.label.tolist()
        assert outcomes.reason.tolist() == again.outcomes.reason.tolist()
        np.testing.assert_allclose(outcomes.final_pose, again.outcomes.final_pose, atol=1e-6)
        assert dataset.scene(int(rows[0])).to_mjcf() == again.scene.to_mjcf()


def test_the_acronym_export_reads_back_with_the_rows_tcps(uninterrupted, tmp_path):
    h5py = pytest.importorskip("h5py")
    from mjxgrasp.datasets.acronym import read_acronym
    from mjxgrasp.jobs.export import export_acronym

    dataset = Dataset.open(uninterrupted)
    files = export_acronym(dataset, tmp_path)
    table = dataset.table()
    jaw = np.flatnonzero((table["gripper_kind"].to_numpy(zero_copy_only=False) == "jaw")
                         & (table["object"].to_numpy() >= 0))
    hashes = table["object_hash"].to_numpy(zero_copy_only=False)
    franka = mg.ParallelJaw.franka()
    assert len(files) == len(set(hashes[jaw]))
    for path in files:
        rows = jaw[hashes[jaw] == path.stem.rsplit("_", 1)[1]]
        with h5py.File(path) as f:
            hands = f["grasps/transforms"][()]
            held = f["grasps/qualities/mjxgrasp/object_in_gripper"][()]
        scene = dataset.scene(int(rows[0]))
        body = pose_matrix(scene.poses[int(table["object"][int(rows[0])].as_py())])
        # the hand pose's TCP (flange_to_tcp along its z) is the row's TCP in the object's body frame
        tcp_file = hands[:, :3, 3] + franka.flange_to_tcp * hands[:, :3, 2]
        tcp_rows = (np.linalg.inv(body) @ np.c_[dataset.grasps(rows).position, np.ones(len(rows))].T).T[:, :3]
        np.testing.assert_allclose(tcp_file, tcp_rows, atol=1e-5)
        assert held.tolist() == (dataset.outcomes(rows).label == 0).astype(int).tolist()
        back = read_acronym(path, tmp_path, quality="mjxgrasp", decompose=False)
        assert back.success.tolist() == held.astype(bool).tolist()
        np.testing.assert_allclose(back.hand_poses(), hands, atol=1e-6)


def test_uniform_grasps_lie_on_the_surface_and_span_it(tmp_path):
    from mjxgrasp.candidates.uniform import uniform_grasps

    box = mg.Object.box((0.03, 0.02, 0.05), mass=0.2)              # 6 x 4 x 10 cm
    scene = mg.Scene.from_objects([box], "table", seed=0)
    centre = scene.poses[0, :3]
    cup = uniform_grasps(scene, mg.SuctionCup(diameter=0.02), 64, seed=1)
    rot = quat_to_matrix(scene.poses[0, 3:])
    local = (cup.position - centre) @ rot                              # in the box's frame
    assert np.all(np.abs(local) <= [0.0301, 0.0201, 0.0501])
    # a cup approaches along the inward normal of the face its point lies on
    approach = cup.approach @ rot
    axis = np.argmax(np.abs(approach), axis=1)
    rows = np.arange(64)
    assert np.allclose(np.abs(approach[rows, axis]), 1.0, atol=1e-4)
    np.testing.assert_allclose(np.abs(local[rows, axis]), np.array([0.03, 0.02, 0.05])[axis], atol=1e-4)
    assert np.all(np.sign(approach[rows, axis]) == -np.sign(local[rows, axis]))
    assert len(set(axis.tolist())) == 3                               # every face pair is drawn
    jaw = uniform_grasps(scene, mg.ParallelJaw.franka(), 32, seed=1)
    assert jaw.valid.all()
    x_local = np.abs(jaw.rotation[:, :, 0] @ rot)
    closing = np.argmax(x_local, axis=1)
    # the jaw closes across the box, through its middle along the closing axis, across at most the stroke
    assert np.allclose(x_local.max(axis=1), 1.0, atol=1e-4)
    tcp_local = (jaw.position - centre) @ rot
    assert np.allclose(tcp_local[np.arange(32), closing], 0.0, atol=1e-4)
    assert np.all(np.array([0.06, 0.04, 0.10])[closing] <= 0.08)
    assert np.all(jaw.approach[:, 2] <= 1e-6)                        # from above the support


def test_mesh_folder_scenes_and_a_mesh_that_does_not_load(tmp_path):
    import trimesh

    folder = tmp_path / "meshes"
    folder.mkdir()
    trimesh.creation.box((40.0, 30.0, 60.0)).export(folder / "block.stl")            # millimetres
    (folder / "broken.obj").write_text("v 0 0 0\nf 1 2 3\n")
    config = {"candidates": 3, "scenes": [{"meshes": str(folder), "seeds": [0, 6], "objects": 1, "scale": 0.001,
                                            "mass": 0.1, "support": "table"}],
              "grippers": [{"kind": "jaw", "preset": "franka"}], "sources": [{"kind": "uniform"}]}
    dataset = label(config, tmp_path / "out", backend="mujoco", workers=1)
    manifest = dataset.manifest
    # seeds draw a file each; the broken one fails its unit with the reason, the job goes on
    assert len(manifest["units"]) + len(manifest["failed"]) == 6 and manifest["units"] and manifest["failed"]
    assert all("broken" in reason or "mesh" in reason for reason in manifest["failed"].values())
    assert set(dataset.table()["object_name"].to_pylist()) <= {"block", ""}
    assert "units failed" in dataset.summary()
    with pytest.raises(ValueError, match=r"^scenes\[0\]\.meshes: .*existing folder"):
        load_config({**config, "scenes": [{"meshes": str(tmp_path / "none")}]})
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match=r"^scenes\[0\]\.meshes: .*without any"):
        load_config({**config, "scenes": [{"meshes": str(tmp_path / "empty")}]})


def test_a_full_disk_is_named_and_lists_no_half_written_shard(tmp_path, monkeypatch):
    import errno

    import mjxgrasp.jobs.run as run

    def full(path, table):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(run, "write_shard", full)
    one = {**SMALL, "grippers": [SMALL["grippers"][0]], "sources": [{"kind": "suction"}]}
    with pytest.raises(ValueError, match=r"^out: .*u00000.parquet.*No space left"):
        label(one, tmp_path / "out", backend="mujoco", workers=1)
    assert json.loads((tmp_path / "out" / "manifest.json").read_text())["units"] == {}


def test_units_spread_over_four_jax_devices_give_the_same_rows(uninterrupted, tmp_path):
    """Four CPU devices stand in for the GPUs of a machine: one worker thread per device."""
    out = tmp_path / "devices"
    code = "import json, sys; import mjxgrasp as mg; mg.label(json.loads(sys.argv[2]), sys.argv[1], backend='mujoco', workers=1)"
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4", "MJXGRASP_PROGRESS": "0"}
    done = subprocess.run([sys.executable, "-c", code, str(out), json.dumps(SMALL)], env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    devices = {u["device"] for u in json.loads((out / "manifest.json").read_text())["units"].values()}
    assert len(devices) >= 2 and all(d.startswith("TFRT_CPU_") or "cpu" in d.lower() for d in devices)
    assert Dataset.open(out).table().equals(Dataset.open(uninterrupted).table())


def test_a_ray_job_survives_a_killed_worker_and_equals_the_local_one(uninterrupted, tmp_path):
    ray = pytest.importorskip("ray")
    from mjxgrasp.jobs.executors import RayExecutor, work

    markers = tmp_path / "markers"
    markers.mkdir()

    def crash_once(unit, config, out, backend, workers, device=""):
        """The worker running unit 1 dies the first time (as a killed or preempted node would)."""
        marker = markers / unit.id
        if unit.index == 1 and not marker.exists():
            marker.write_text("crashed")
            os._exit(1)
        return work(unit, config, out, backend, workers, device)

    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        dataset = label(SMALL, tmp_path / "ray", backend="mujoco", workers=1,
                        executor=RayExecutor(task=crash_once, max_retries=2))
    finally:
        ray.shutdown()
    assert (markers / "u00001").read_text() == "crashed"               # the worker did die once
    assert dataset.table().equals(Dataset.open(uninterrupted).table())


def test_units_in_shared_world_batches_give_the_per_unit_rows(tmp_path):
    """Two units whose scenes have one structure (a block drawn from a one-file folder) labelled
    together on the world engine give the rows of one unit at a time on MJX (MuJoCo Warp)."""
    pytest.importorskip("warp")
    import threading

    import trimesh

    from mjxgrasp.trials import worlds

    folder = tmp_path / "meshes"
    folder.mkdir()
    trimesh.creation.box((40.0, 30.0, 60.0)).export(folder / "block.stl")
    config = {"candidates": 2, "perturb": 1, "recordings": 0,
              "scenes": [{"meshes": str(folder), "seeds": [0, 2], "objects": 1, "scale": 0.001, "mass": 0.1,
                          "support": "table"}],
              "grippers": [{"kind": "jaw", "preset": "franka"}], "sources": [{"kind": "uniform"}],
              "trial": {"settle_time": 0.01, "clearance": 0.01, "close_time": 0.5, "lift_height": 0.03,
                        "lift_speed": 0.3, "hold_time": 0.05}}
    one = label(config, tmp_path / "one", backend="mjx")
    compiled = []                                       # the threads that compiled a scene's trial model for it
    prepared = worlds.prepared_model
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(worlds, "prepared_model", lambda *a: compiled.append(threading.current_thread().name)
                      or prepared(*a))
        worlds.forget_trial_models()
        shared = label(config, tmp_path / "shared", backend="mjx", scenes_per_batch=2)
    assert len(compiled) == 2 and all(name.startswith("mjxgrasp-prepare-") for name in compiled)
    columns = ["unit", "rank", "label", "reason", "robustness", "copies_held"]
    assert shared.table().select(columns).equals(one.table().select(columns))
    np.testing.assert_allclose(shared.table()["final_z"].to_numpy(), one.table()["final_z"].to_numpy(), atol=1e-4)
    assert {u["engine"] for u in shared.manifest["units"].values()} == {"mjx-warp-worlds"}
    with pytest.raises(ValueError, match=r"^scenes_per_batch: expected 1 unless the backend is MJX"):
        label(config, tmp_path / "c", backend="mujoco", scenes_per_batch=2)
    with pytest.raises(ValueError, match=r"^scenes_per_batch: expected an integer >= 1, got 0"):
        label(config, tmp_path / "zero", backend="mjx", scenes_per_batch=0)
