"""Reviewing a labelled dataset (mjxgrasp.review): the plots' numbers, the review recording, replay."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

import mjxgrasp as mg

pa = pytest.importorskip("pyarrow")
pytest.importorskip("matplotlib")

from mjxgrasp import cli                                          # noqa: E402
from mjxgrasp.jobs.run import label                               # noqa: E402
from mjxgrasp.log.review import LABEL_ORDER, OUTCOME_COLORS      # noqa: E402
from mjxgrasp.review import plots                                 # noqa: E402
from mjxgrasp.review.replay import replay_row                     # noqa: E402
from rrd_reading import read_recording                  # noqa: E402

JOB = {"candidates": 4, "scenes": [{"seeds": [5, 6], "objects": 3, "support": "tray"}],
       "grippers": [{"kind": "suction", "diameter": 0.03}, {"kind": "jaw", "preset": "franka"}],
       "sources": [{"kind": "boxes"}, {"kind": "uniform"}]}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return label(JOB, tmp_path_factory.mktemp("review") / "job", backend="mujoco", workers=1)


@pytest.fixture(scope="module")
def review(dataset, tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "review.rrd"
    assert cli.main(["review", str(dataset.path), "--save", str(path)]) == 0
    return path


def _rows(dataset):
    t = dataset.table().to_pydict()
    return [dict(zip(t, values)) for values in zip(*t.values())]


def test_the_plots_numbers_are_the_tables(dataset):
    rows, table = _rows(dataset), dataset.table()
    mix = plots.label_mix_numbers(table)
    for (source, gripper), counts in mix.items():
        mine = [r for r in rows if r["source"] == source and r["gripper"] == gripper]
        assert sum(counts.values()) == len(mine)
        assert counts.get("held", 0) == sum(r["label"] == "held" for r in mine)
    for name, (n, rate) in plots.held_by_object_numbers(table).items():
        mine = [r["label"] == "held" for r in rows if r["object_name"] == name]
        assert n == len(mine) and rate == pytest.approx(np.mean(mine))
    for source, d in plots.held_by_score_numbers(table).items():
        mine = [r for r in rows if r["source"] == source]
        assert d["n"].sum() == len(mine)
        top = int(np.flatnonzero(d["n"])[-1])                          # the highest bin with trials
        best = [r["label"] == "held" for r in mine if r["score"] >= d["edges"][top]]
        assert d["n"][top] == len(best) and d["held"][top] == pytest.approx(np.mean(best))
    assert plots.robustness_numbers(table)["counts"].sum() == 0                      # the job did not perturb


def test_the_review_recording_has_its_layout_colours_and_the_tables_counts(dataset, review):
    data, views = read_recording(review, with_types=False)
    names = {v["display_name"] for v in views.values()}
    assert {"label_mix: held", "held_by_object: held_rate", "held_by_object: trials", "robustness: trials",
            "label_mix (plot)", "u00000"} <= names
    assert {f"held_by_score: {s}" for s in ("boxes", "uniform")} <= names          # one chart per series
    rows = _rows(dataset)
    for uid in sorted({r["unit_id"] for r in rows})[:4]:
        entity = f"/world/units/{uid}/candidates"
        mine = [r for r in rows if r["unit_id"] == uid]
        ids = data[entity]["Arrows3D:class_ids"].values.to_numpy()
        expected = [LABEL_ORDER.index(plots.outcome_name(r["label"], r["reason"])) for r in mine]
        assert ids.tolist() == expected                                    # each candidate's class is its outcome
        (context,) = data[entity]["AnnotationContext:context"].as_py()
        colours = {c["class_id"]: c["class_description"]["info"]["color"] for c in context}
        for i, name in enumerate(LABEL_ORDER):                              # and the legend gives it its colour
            r, g, b = OUTCOME_COLORS[name]
            assert colours[i] == (r << 24) | (g << 16) | (b << 8) | 255
        labels = data[entity]["Arrows3D:labels"].as_py()
        assert all(f"({uid}," in text for text in labels)
    mix = plots.label_mix_numbers(dataset.table())
    groups = sorted(mix)
    import rerun as rr

    present = sorted({name for counts in mix.values() for name, k in counts.items() if k})
    assert len(present) >= 2
    for name in present:
        (tensor,) = data[f"/overview/label_mix/{rr.escape_entity_path_part(name)}"]["BarChart:values"].as_py()
        assert tensor["buffer"] == [mix[g].get(name, 0) for g in groups]       # the bars are the table's counts
    assert (dataset.path / "plots" / "label_mix.png").stat().st_size > 0


def test_engine_agreement_matches_rows_by_unit_and_rank(dataset, tmp_path):
    # a second run of the same config on the same engine: every row the same
    again = label(JOB, tmp_path / "again", backend="mujoco", workers=1)
    agreement = plots.engine_agreement_numbers(dataset.table(), again.table())
    assert sum(n for n, _ in agreement.values()) == len(dataset) and all(same == 1.0 for _, same in agreement.values())
    # one outcome changed: its group's agreement drops by one row
    table = again.table()
    labels = table.column("label").to_pylist()
    flipped = table.set_column(table.schema.get_field_index("label"), "label",
                               pa.array(["dropped" if labels[0] != "dropped" else "held"] + labels[1:]))
    key = (table.column("source")[0].as_py(), table.column("gripper")[0].as_py())
    n, same = plots.engine_agreement_numbers(dataset.table(), flipped)[key]
    assert same == pytest.approx((n - 1) / n)
    with pytest.raises(ValueError, match="^against: .*same config"):
        plots.write_plots(dataset, tmp_path / "p", against=label({**JOB, "candidates": 3}, tmp_path / "other",
                                                                 backend="mujoco", workers=1))


def test_replay_gives_the_stored_labels(dataset):
    n = len(dataset)
    for row in np.linspace(0, n - 1, 6).astype(int):
        r = replay_row(dataset, int(row))
        assert r.same, (row, r.outcome.names, r.stored.names)
        trace = r.outcome.traces[0]
        assert trace.label == r.stored.names[0]
        assert len(trace) > 1 or trace.label == "invalid: collision at pre-grasp"   # stopped before it moved


def test_review_and_replay_name_bad_input(dataset, tmp_path, capsys):
    assert cli.main(["replay", str(dataset.path), "--row", str(len(dataset))]) == 2
    assert "error: row: expected row indices 0 to" in capsys.readouterr().err
    assert cli.main(["review", str(tmp_path), "--save", str(tmp_path / "r.rrd")]) == 2
    assert "error: path: expected a dataset folder" in capsys.readouterr().err
    (tmp_path / "notes.txt").write_text("not a recording")
    assert cli.main(["review", str(tmp_path / "notes.txt")]) == 2
    assert "error: path: expected a dataset folder" in capsys.readouterr().err
    assert cli.main(["review", str(tmp_path / "missing.rrd")]) == 2
    assert "error: path: expected a dataset folder or an existing .rrd" in capsys.readouterr().err
    (tmp_path / "broken.rrd").write_bytes(b"not a recording")
    assert cli.main(["review", str(tmp_path / "broken.rrd")]) == 2
    assert "error: path: expected a readable .rrd recording" in capsys.readouterr().err
    import rerun as rr

    other = rr.RecordingStream("someone-elses-app")
    other.save(tmp_path / "other.rrd")
    other.log("points", rr.Points3D([[0.0, 0.0, 0.0]]))
    other.disconnect()
    assert cli.main(["review", str(tmp_path / "other.rrd")]) == 2
    assert "error: path: expected a recording mjxgrasp wrote" in capsys.readouterr().err


class _Window:
    """A stand-in for MuJoCo's passive viewer: keeps the joint positions shown at each sync and
    closes after ``close_after`` syncs."""

    def __init__(self, data, close_after=None):
        self.data, self.close_after, self.shown, self.closed = data, close_after, [], False

    def sync(self):
        self.shown.append(self.data.qpos.copy())

    def is_running(self):
        return not self.closed and (self.close_after is None or len(self.shown) < self.close_after)

    def close(self):
        self.closed = True


def test_replay_plays_the_trial_in_mujocos_viewer(dataset, monkeypatch, capsys):
    from mjxgrasp.review.viewer import play_trial

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert cli.main(["replay", str(dataset.path), "--row", "0", "--viewer"]) == 2
    assert "error: --viewer: expected a display for MuJoCo's viewer" in capsys.readouterr().err
    row = dataset.table().column("label").to_pylist().index("held")
    r = replay_row(dataset, row)
    trace = r.outcome.traces[0]
    windows = []

    def launch(model, data, close_after=None):
        windows.append(_Window(data, close_after))
        return windows[-1]

    assert play_trial(r.scene, r.gripper, trace, speed=1e6, launch=launch, keep_open=False) == len(trace)
    np.testing.assert_array_equal(np.array(windows[-1].shown), trace.qpos)       # every snapshot, in order
    assert windows[-1].closed
    shown = play_trial(r.scene, r.gripper, trace, speed=1e6, launch=lambda m, d: launch(m, d, close_after=5))
    assert shown == 5 and windows[-1].closed                                     # the window was closed early
    with pytest.raises(ValueError, match="^speed: expected a finite number > 0"):
        play_trial(r.scene, r.gripper, trace, speed=0.0, launch=launch)
    other = next(g for g in (mg.SuctionCup(), mg.ParallelJaw.franka()) if type(g) is not type(r.gripper))
    with pytest.raises(ValueError, match="^trace: expected a trace of this scene and gripper"):
        play_trial(r.scene, other, trace, launch=launch)


@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="needs Xvfb (Debian's xvfb) for a display")
def test_the_mujoco_viewer_opens_on_a_virtual_display(dataset):
    """MuJoCo's viewer on a display (Xvfb), in a process of its own (the viewer keeps its GLFW
    connection until the process ends): the window opens and every snapshot of the trial is shown.
    The process leaves with ``os._exit`` once it has said so: MuJoCo's passive viewer sometimes
    crashes (SIGSEGV) in the interpreter's shutdown under Xvfb's software GL, after the trial played
    (seen in 2 of 4 runs on 2 cores; reported in the closing note of 2026-12-18)."""
    display = next(n for n in range(90, 200) if not os.path.exists(f"/tmp/.X11-unix/X{n}"))
    server = subprocess.Popen(["Xvfb", f":{display}", "-screen", "0", "1024x768x24"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30
        while not os.path.exists(f"/tmp/.X11-unix/X{display}") and time.monotonic() < deadline:
            time.sleep(0.1)
        row = dataset.table().column("label").to_pylist().index("held")
        code = ("import sys; from mjxgrasp.jobs.dataset import Dataset; from mjxgrasp.review.replay import replay_row; "
                "from mjxgrasp.review.viewer import play_trial; "
                f"r = replay_row(Dataset.open(sys.argv[1]), {row}); t = r.outcome.traces[0]; "
                "print('shown', play_trial(r.scene, r.gripper, t, speed=20.0, keep_open=False), 'of', len(t), flush=True); "
                "import os; os._exit(0)")
        run = subprocess.run([sys.executable, "-c", code, str(dataset.path)], capture_output=True, text=True,
                             timeout=300, env={**os.environ, "DISPLAY": f":{display}"})
        assert run.returncode == 0, run.stderr[-2000:]
        shown, total = run.stdout.split()[-3], run.stdout.split()[-1]
        assert shown == total and int(total) > 1
    finally:
        server.terminate()
        server.wait()
