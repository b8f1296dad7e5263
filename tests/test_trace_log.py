"""Traces the C engine records while it labels (``run_trials(..., record=rows)``, mjxgrasp.trials.trace)
and mjxgrasp.log.log_trials: per-step records of chosen trials in rerun."""

from __future__ import annotations

import numpy as np
import pytest
from rrd_reading import read_recording
from trial_helpers import newton_residual

import mjxgrasp as mg
from mjxgrasp.trials.mujoco_engine import run_trials
from mjxgrasp.trials.protocol import Phase, TrialConfig

TOP_DOWN = np.diag([1.0, -1.0, -1.0])           # x closing along world x, approach straight down
HALF, MASS = 0.02, 0.2                          # a 40 mm cube of 200 g
JAW = mg.ParallelJaw.franka()
CONFIG = TrialConfig(shake=(), close_time=0.6)  # 1.56 s, 782 steps
# rows: held (centred), still closing (10 cm beside: the Franka closes on air for longer than the
# 0.6 s close), padding, collision at pre-grasp (4 cm off
# centre and low: the pre-grasp pose, 5 cm back along the approach, puts the left pad in the box)
POSITIONS = [[0.0, 0.0, HALF], [0.1, 0.0, HALF], [0.0, 0.0, 0.0], [0.04, 0.0, HALF - CONFIG.clearance]]
VALID = np.array([True, True, False, True])
CHOSEN = [0, 1, 3]


@pytest.fixture(scope="module")
def scene():
    return mg.Scene((mg.Object.box((HALF,) * 3, mass=MASS),), "table", np.array([[0.0, 0.0, HALF, 1, 0, 0, 0]]))


@pytest.fixture(scope="module")
def grasps():
    n = len(POSITIONS)
    return mg.GraspSet(position=np.array(POSITIONS), approach=np.tile([0.0, 0.0, -1.0], (n, 1)),
                       rotation=np.tile(TOP_DOWN, (n, 1, 1)), score=np.zeros(n), uv=np.zeros((n, 2)), valid=VALID)


@pytest.fixture(scope="module")
def labelled(scene, grasps):
    """The trials, CHOSEN recorded while they ran (on two workers: traces come back from workers)."""
    return run_trials(scene, grasps, JAW, CONFIG, record=CHOSEN[::-1], workers=2)


@pytest.fixture(scope="module")
def traces(labelled):
    return labelled.traces


def test_traces_are_of_the_labelled_trials_in_row_order(scene, grasps, labelled, traces):
    names = labelled.names
    assert [t.index for t in traces] == CHOSEN
    assert [t.label for t in traces] == [names[i] for i in CHOSEN]
    assert [t.label for t in traces] == ["held", "invalid: still closing", "invalid: collision at pre-grasp"]
    assert {t.engine for t in traces} == {"mujoco"}
    # recording changes nothing: the same labels and metrics as a run without it
    plain = run_trials(scene, grasps, JAW, CONFIG)
    assert plain.traces == ()
    for field in ("label", "reason", "time_held", "slip", "peak_force", "final_pose", "object"):
        np.testing.assert_array_equal(getattr(plain, field), getattr(labelled, field))


def test_take_keeps_the_traces_of_the_rows_taken(labelled):
    part = labelled.take(np.array([3, 2, 0]))
    assert [t.index for t in part.traces] == [0, 2]           # row 3 -> 0, row 0 -> 2; row 2 is padding
    assert [t.label for t in part.traces] == ["invalid: collision at pre-grasp", "held"]


def test_shapes_time_and_phases(traces):
    end_close = round(CONFIG.boundaries()[3] / CONFIG.timestep)
    held, beside, collision = traces
    assert (len(held), len(beside), len(collision)) == (CONFIG.n_steps, end_close, 0)
    for t in traces:
        n = len(t)
        assert t.phase.shape == t.obj.shape == (n,) and t.tcp_pose.shape == (n, 7)
        assert t.gripper_body.shape == (3,) and t.gripper_poses.shape == (n, 3, 7)   # wrist and two fingers
        assert t.object_poses.shape == (n, 1, 7) and t.contact_offsets.shape == (n + 1,)
        assert t.contact_pos.shape == t.contact_force.shape == (t.contact_offsets[-1], 3)
        np.testing.assert_allclose(t.time, np.arange(n) * CONFIG.timestep)
        assert np.all(np.diff(t.phase) >= 0)
    assert set(held.phase.tolist()) == {Phase.PREGRASP, Phase.APPROACH, Phase.CLOSE, Phase.LIFT, Phase.HOLD}
    assert set(beside.phase.tolist()) == {Phase.PREGRASP, Phase.APPROACH, Phase.CLOSE}
    # a jaw knows the object at the end of the close phase
    assert np.all(held.obj[:end_close] == -1) and np.all(held.obj[end_close:] == 0)


def test_joint_positions_are_one_step_ahead_of_the_poses_and_a_jaw_never_seals(scene, traces):
    import mujoco

    from mjxgrasp.trials.model import trial_model

    model, _ = trial_model(scene, JAW)
    data = mujoco.MjData(model)
    held = traces[0]
    assert held.qpos.shape == (len(held), model.nq)
    for k in (0, len(held) // 2, len(held) - 2):
        data.qpos[:] = held.qpos[k]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.xpos[model.body("object0_box").id], held.object_poses[k + 1, 0, :3], atol=1e-9)
    for t in traces:
        assert not t.sealed.any() and np.isnan(t.seal_gap).all() and t.seal_gap.shape == t.sealed.shape == (len(t),)


def test_held_trial_lifts_the_box_and_squeezes_it(traces):
    held = traces[0]
    close = np.flatnonzero(held.phase == Phase.CLOSE)
    # the TCP sits at the grasp while closing; the box rises by the lift height
    np.testing.assert_allclose(held.tcp_pose[close[-1], :3], POSITIONS[0], atol=0.003)
    assert held.object_poses[-1, 0, 2] - held.object_poses[0, 0, 2] == pytest.approx(CONFIG.lift_height, abs=0.005)
    # end of the close phase: both pads press with the actuator's force along the closing axis (x)
    points, force = held.contacts(close[-1])
    assert len(points) > 0 and np.all(np.abs(points[:, 0]) == pytest.approx(HALF, abs=0.002))
    assert np.sum(np.abs(force[:, 0])) == pytest.approx(2 * JAW.force, rel=0.1)
    # held still at the end: the gripper carries the box's weight (its forces on the box point up)
    _, force = held.contacts(len(held) - 1)
    np.testing.assert_allclose(force.sum(axis=0), [0.0, 0.0, MASS * 9.81], atol=0.1)
    # and all through the lift and hold, the recorded forces are what moves the box: F + m g = m a
    residual = newton_residual(held, MASS, CONFIG.timestep, clear_of=HALF + 0.005)
    assert len(residual) > 100 and np.abs(residual).max() < 1e-6


def test_no_contact_and_collision_have_no_contacts(traces):
    for t in traces[1:]:
        assert t.contact_offsets[-1] == 0 and np.all(t.contact_offsets == 0)


def test_bad_rows_to_record(scene, grasps):
    for bad in ([4], [-1], [2], [0, 0], [0.5], 0, [[0]], "0"):
        with pytest.raises(ValueError, match="record"):
            run_trials(scene, grasps, JAW, CONFIG, record=bad)
        with pytest.raises(ValueError, match="record"):
            mg.evaluate(scene, grasps, JAW, config=CONFIG, backend="mujoco", record=bad)


# ---- rerun -----------------------------------------------------------------------------------------

def _chunks(path) -> dict[str, list]:
    """{entity: [(timeline names, record batch) of each chunk]}."""
    from rerun.chunk import RrdReader

    out = {}
    for chunk in RrdReader(path).store().stream():
        batch = chunk.to_record_batch()
        names = {f.name for f in batch.schema if (f.metadata or {}).get(b"rerun:kind") == b"index"}
        out.setdefault(chunk.entity_path, []).append((names, batch))
    return out


def _series(chunks, entity: str, component: str, timeline: str):
    """(seconds (n,), values) of ``component`` of ``entity`` on ``timeline``, in time order."""
    times, values = [], []
    for names, batch in chunks[entity]:
        if timeline in names and component in batch.schema.names:
            ns = batch.column(timeline).cast("int64").to_numpy()
            times += (ns / 1e9).tolist()
            values += batch.column(component).to_pylist()
    order = np.argsort(times, kind="stable")
    return np.array(times)[order], [values[i] for i in order]


def test_log_trials_rrd(scene, traces, tmp_path):
    pytest.importorskip("rerun.chunk", reason="needs rerun-sdk >= 0.41 (rerun.chunk.RrdReader)")
    from mjxgrasp import log as mlog

    path = tmp_path / "trials.rrd"
    rec = mlog.recording("mjxgrasp_test_trials", path)
    mlog.log_trials(rec, scene, traces, gripper=JAW, every=5)
    rec.disconnect()
    chunks = _chunks(path)
    data, _ = read_recording(path, with_types=False)
    for t in traces:
        base, timeline = f"/world/trials/{t.index}", f"trial_{t.index}"
        parts = ["objects/0_box", "support", "tcp", "label", "gripper/gripper_wrist", "gripper/gripper_left_finger",
                 "gripper/gripper_right_finger"] + (["contacts", "forces", "phase"] if len(t) else [])
        for part in parts:
            assert set().union(*(names for names, _ in chunks[f"{base}/{part}"])) - {"log_time"} == {timeline}, part
        assert data[f"{base}/label"]["TextLog:text"].as_py() == [t.label]
        assert data[f"{base}/gripper/gripper_left_finger"]["Boxes3D:half_sizes"] is not None
    # colours: green held, grey invalid (rerun packs RGBA as 0xRRGGBBAA)
    colors = [data[f"/world/trials/{i}/label"]["TextLog:color"].as_py()[0] for i in CHOSEN]
    assert colors[0] == (40 << 24) | (170 << 16) | (70 << 8) | 255 and colors[1] == colors[2]
    held, beside = traces[:2]
    times, phases = _series(chunks, "/world/trials/0/phase", "TextDocument:text", "trial_0")
    assert [p[0] for p in phases] == ["pregrasp", "approach", "close", "lift", "hold"]
    np.testing.assert_allclose(times[1:], CONFIG.boundaries()[[1, 2, 3, 5]], atol=CONFIG.timestep)
    # every 5th step and the last, after log_scene's pose at t = 0
    times, moves = _series(chunks, "/world/trials/0/objects/0_box", "Transform3D:translation", "trial_0")
    steps = np.r_[np.arange(0, len(held), 5), len(held) - 1]
    np.testing.assert_allclose(times, np.r_[0.0, held.time[steps]], atol=1e-9)
    np.testing.assert_allclose(moves[-1][0], held.object_poses[-1, 0, :3], atol=1e-6)
    _, vectors = _series(chunks, "/world/trials/0/forces", "Arrows3D:vectors", "trial_0")
    np.testing.assert_allclose(vectors[-1], mlog.FORCE_SCALE * held.contacts(len(held) - 1)[1], atol=1e-6)
    # the time series: the lifted box rises by the lift height, the pads press it with the grip force
    _, height = _series(chunks, "/world/trials/0/plots/object_height", "Scalars:scalars", "trial_0")
    np.testing.assert_allclose(height[-1][0], held.object_poses[-1, 0, 2], atol=1e-6)
    assert height[-1][0] - height[0][0] == pytest.approx(CONFIG.lift_height, abs=0.01)
    _, force = _series(chunks, "/world/trials/0/plots/grip_force", "Scalars:scalars", "trial_0")
    np.testing.assert_allclose(force[-1][0], np.linalg.norm(held.contacts(len(held) - 1)[1], axis=1).sum(), rtol=1e-5)
    _, points = _series(chunks, "/world/trials/1/contacts", "Points3D:positions", "trial_1")
    assert len(points) == len(np.r_[np.arange(0, len(beside), 5), len(beside) - 1]) and not any(points)

    import rerun as rr

    memory = rr.RecordingStream("mjxgrasp_test_trials_bad")   # buffers in memory, never written
    mlog.log_trials(memory, scene, traces)                      # no gripper: the TCP only
    with pytest.raises(ValueError, match="every"):
        mlog.log_trials(memory, scene, traces, every=0)
    with pytest.raises(ValueError, match="traces"):
        mlog.log_trials(memory, scene, traces[:1] * 2)
    with pytest.raises(ValueError, match="gripper"):
        mlog.log_trials(memory, scene, traces, gripper=mg.SuctionCup())


def test_cup_trials_log_their_seal_gap_and_lay_out_their_time_series(tmp_path):
    """A cup sealed on a box's top and one on its edge (rim rays beyond the edge miss: drawn at the
    cap), logged with the layout of trials_blueprint: a tab per trial with its time series."""
    pytest.importorskip("rerun.chunk", reason="needs rerun-sdk >= 0.41 (rerun.chunk.RrdReader)")
    from test_rollout_mjx import _suction_set

    from mjxgrasp import log as mlog
    from mjxgrasp.log.trials import SEAL_GAP_CAP

    scene, cup, g, scales, config, _ = _suction_set()
    out = run_trials(scene, g, cup, config, scales=scales, record=[0, 6])
    path = tmp_path / "cup.rrd"
    rec = mlog.recording("mjxgrasp_test_cup", path, layout=mlog.trials_blueprint([0, 6], suction=True))
    mlog.log_trials(rec, scene, out.traces, gripper=cup)
    rec.disconnect()
    chunks = _chunks(path)
    for t in out.traces:
        checked = ~np.isnan(t.seal_gap)
        times, gaps = _series(chunks, f"/world/trials/{t.index}/plots/seal_gap", "Scalars:scalars", f"trial_{t.index}")
        np.testing.assert_allclose(times, t.time[checked], atol=1e-9)
        np.testing.assert_allclose([v[0] for v in gaps], np.minimum(t.seal_gap[checked], SEAL_GAP_CAP * cup.lip_tolerance))
        _, tolerance = _series(chunks, f"/world/trials/{t.index}/plots/lip_tolerance", "Scalars:scalars",
                               f"trial_{t.index}")
        assert [v[0] for v in tolerance] == [cup.lip_tolerance] * 2
        times, phases = _series(chunks, f"/world/trials/{t.index}/plots/phase", "Scalars:scalars", f"trial_{t.index}")
        change = np.flatnonzero(np.diff(t.phase, prepend=-1))
        assert [v[0] for v in phases] == t.phase[change].tolist()
    _, edge = _series(chunks, "/world/trials/6/plots/seal_gap", "Scalars:scalars", "trial_6")
    assert all(v[0] == SEAL_GAP_CAP * cup.lip_tolerance for v in edge)
    _, views = read_recording(path, with_types=False)
    origins = {(v["display_name"], v["space_origin"]) for v in views.values()}
    for row in (0, 6):
        assert {(name, f"/world/trials/{row}/plots") for name in
                ("object height (m)", "grip force (N)", "seal gap (m)", "phase")} <= origins
        assert (f"trial {row}", "/world") in origins
    rec = mlog.recording("mjxgrasp_test_jaw", tmp_path / "jaw.rrd", layout=mlog.trials_blueprint([0]))
    rec.disconnect()
    _, views = read_recording(tmp_path / "jaw.rrd", with_types=False)
    names = {v["display_name"] for v in views.values()}
    assert "grip force (N)" in names and "seal gap (m)" not in names       # a jaw: no seal gap view


def test_log_outcomes_colours_arrows_by_label(scene, grasps, labelled, tmp_path):
    pytest.importorskip("rerun.chunk", reason="needs rerun-sdk >= 0.41 (rerun.chunk.RrdReader)")
    from rrd_reading import as_array

    from mjxgrasp import log

    out = labelled
    path = tmp_path / "outcomes.rrd"
    rec = log.recording(path=path)
    log.log_outcomes(rec, grasps, out)
    rec.disconnect()
    data, _ = read_recording(str(path), with_types=False)
    arrows = data["/world/outcomes"]
    labels = arrows["Arrows3D:labels"].as_py()
    assert labels == [f"row {i}: {out.names[i]}" for i in np.flatnonzero(grasps.valid)]
    colors = np.asarray(arrows["Arrows3D:colors"].as_py(), np.uint32)
    held = colors[[n == "held" for n in (out.names[i] for i in np.flatnonzero(grasps.valid))]]
    assert len(held) == 1 and held[0] == (40 << 24 | 170 << 16 | 70 << 8 | 255)   # green, RGBA packed
    tips = as_array(arrows["Arrows3D:origins"], 3) + as_array(arrows["Arrows3D:vectors"], 3)
    np.testing.assert_allclose(tips, grasps.position[grasps.valid], atol=1e-6)    # arrow tips at the contact points
    with pytest.raises(ValueError, match="outcomes"):
        log.log_outcomes(rec, grasps, out.take([0]))
