"""No lost work: outputs checked before the work, writes that a kill cannot half-do, CLI options
checked as the API checks them, worker processes that die with their parent, batches that
cannot fit refused up front."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from trial_helpers import box_scene, grasps

import mjxgrasp as mg
from mjxgrasp import cli
from mjxgrasp.files import atomic_path, check_output_path, write_json

ROOT = Path(__file__).resolve().parents[1]


def _bad_outputs(tmp_path) -> dict[str, str]:
    (tmp_path / "folder").mkdir()
    bad = {"missing folder": str(tmp_path / "nowhere" / "x.json"), "a directory": str(tmp_path / "folder")}
    if os.path.isdir("/proc/self"):
        bad["virtual file system"] = "/proc/self/mjxgrasp.json"
    if os.path.exists("/dev/full"):
        bad["device"] = "/dev/full"
    return bad


def test_unwritable_outputs_fail_before_any_work(tmp_path, monkeypatch, capsys):
    def no_work(*args, **kwargs):
        raise AssertionError("the work started")

    monkeypatch.setattr(mg.Scene, "packaged_food", no_work)
    for kind, path in _bad_outputs(tmp_path).items():
        for argv, flag in ((["scene", "--out", path], "--out"), (["evaluate", "--rrd", path], "--rrd"),
                           (["scene", "--out", str(tmp_path / "s.xml"), "--render", path], "--render"),
                           (["bench", "suction", "--json", path], "--json")):
            assert cli.main(argv) == 2, (kind, argv)
            err = capsys.readouterr().err
            assert f"{flag}: expected a writable file path" in err, (kind, err)
        with pytest.raises(ValueError, match="out"):
            check_output_path("out", path)
    assert not (tmp_path / "s.xml").exists()
    assert check_output_path("out", tmp_path / "new.json") == tmp_path / "new.json"


def test_an_interrupted_write_keeps_the_previous_file(tmp_path):
    """A file-size limit (as a full disk would) stops the write: the previous file is intact and
    no temporary file is left."""
    target = tmp_path / "grasps.json"
    write_json(target, {"good": [1.0, 2.0]})
    script = textwrap.dedent(f"""
        import resource, signal
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)       # the write fails with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        from mjxgrasp.files import write_json
        write_json({str(target)!r}, list(range(100000)))
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode != 0 and "File too large" in run.stderr, run.stderr
    assert json.loads(target.read_text()) == {"good": [1.0, 2.0]}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grasps.json"]
    with pytest.raises(RuntimeError):                      # an error inside the block: nothing replaced
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError
    assert json.loads(target.read_text()) == {"good": [1.0, 2.0]}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grasps.json"]


def test_json_is_strict_nan_becomes_null(tmp_path):
    path = tmp_path / "x.json"
    write_json(path, {"a": float("nan"), "b": [1.0, float("inf"), {"c": -float("inf")}], "d": "NaN"})

    def no_constants(name):
        raise AssertionError(f"not JSON: {name}")

    assert json.loads(path.read_text(), parse_constant=no_constants) == {"a": None, "b": [1.0, None, {"c": None}],
                                                                         "d": "NaN"}


@pytest.mark.parametrize("argv, flag", [
    (["evaluate", "--backend", "mujoco", "--batch-size", "8"], "--batch-size"),
    (["evaluate", "--backend", "mujoco", "--impl", "jax"], "--impl"),
    (["evaluate", "--backend", "mjx", "--workers", "2"], "--workers"),
    (["demo", "--impl", "warp"], "--impl"),                       # the demo runs on MuJoCo C
    (["evaluate", "--perturb", "-1"], "--perturb"),
    (["evaluate", "--log-trials", "-2"], "--log-trials"),
])
def test_cli_refuses_what_the_api_refuses_before_any_work(argv, flag, monkeypatch, capsys):
    monkeypatch.setattr(mg.Scene, "packaged_food", lambda *a, **k: pytest.fail("the work started"))
    assert cli.main(argv) == 2
    assert f"{flag}: expected" in capsys.readouterr().err


def test_auto_backend_on_a_cpu_refuses_mjx_options(monkeypatch, capsys):
    import jax

    if jax.default_backend() != "cpu":
        pytest.skip("an accelerator: auto is MJX here")
    monkeypatch.setattr(mg.Scene, "packaged_food", lambda *a, **k: pytest.fail("the work started"))
    assert cli.main(["evaluate", "--batch-size", "64"]) == 2
    assert "MuJoCo C on this machine" in capsys.readouterr().err


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads child processes from Linux's /proc")
def test_workers_die_with_a_killed_parent(tmp_path):
    """SIGKILL of a process labelling on two workers: both workers are gone within a few seconds."""
    script = textwrap.dedent("""
        import numpy as np, sys
        sys.path.insert(0, %r)
        import mjxgrasp as mg
        from trial_helpers import box_scene, grasps
        from mjxgrasp.trials.mujoco_engine import run_trials
        scene = box_scene((0.02, 0.02, 0.02), 0.2)
        g = grasps(np.tile([[0.0, 0.0, 0.02]], (64, 1)))
        run_trials(scene, g, mg.ParallelJaw.franka(), workers=2)     # a minute of work
    """ % str(ROOT / "tests"))
    parent = subprocess.Popen([sys.executable, "-c", script], cwd=tmp_path, env={**os.environ, "MJXGRASP_PROGRESS": "0"})
    try:
        deadline = time.monotonic() + 60
        while len(_children(parent.pid)) < 2 and time.monotonic() < deadline and parent.poll() is None:
            time.sleep(0.2)
        workers = _children(parent.pid)
        assert len(workers) >= 2, "the workers never started"
        time.sleep(1.0)                                      # in the middle of their blocks
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 10
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers), "workers outlived their killed parent"
    finally:
        if parent.poll() is None:
            parent.kill()
        for w in _children(parent.pid):
            os.kill(w, signal.SIGKILL)


@pytest.mark.parametrize("impl, batch_size", [("jax", 10**7), ("warp", 10**9)])
def test_a_batch_that_cannot_fit_is_refused_before_allocating(impl, batch_size):
    from mjxgrasp.trials.mjx_engine import available_impls, run_trials_mjx

    if impl not in available_impls():
        pytest.skip(f"no {impl}")
    scene = box_scene((0.02, 0.02, 0.02), 0.2)
    with pytest.raises(ValueError, match=r"batch_size: expected a batch that fits the .* GB of .*: at most about"):
        run_trials_mjx(scene, grasps([0.0, 0.0, 0.02]), mg.ParallelJaw.franka(), batch_size=batch_size, impl=impl)


def test_a_failed_recording_keeps_the_previous_rrd(tmp_path):
    pytest.importorskip("rerun")
    from mjxgrasp import log

    path = tmp_path / "run.rrd"
    with log.saved_recording(path) as rec:
        log.log_scene(rec, box_scene((0.02, 0.02, 0.02), 0.2))
    good = path.read_bytes()
    assert len(good) > 0
    with pytest.raises(RuntimeError):
        with log.saved_recording(path) as rec:
            log.log_scene(rec, box_scene((0.03, 0.03, 0.03), 0.2))
            raise RuntimeError("the run failed")
    assert path.read_bytes() == good and sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]


def test_the_fork_guard_keeps_forks_out_of_sections():
    """A fork waits for the sections under way (a BLAS call must not see one), then runs alone."""
    import threading

    from mjxgrasp.workers import ForkGuard

    guard, order = ForkGuard(), []
    inside, release = threading.Event(), threading.Event()

    def section():
        with guard.section():
            order.append("section in")
            inside.set()
            release.wait(10)
            order.append("section out")

    def fork():
        with guard.forking():
            order.append("fork")

    worker = threading.Thread(target=section)
    worker.start()
    assert inside.wait(10)
    forker = threading.Thread(target=fork)
    forker.start()
    forker.join(0.3)
    assert forker.is_alive() and order == ["section in"]          # the fork is waiting
    release.set()
    worker.join(10)
    forker.join(10)
    assert order == ["section in", "section out", "fork"]
