"""The MJX engine gives the C engine's labels on the same inputs (small, on CPU), with each of
MJX's implementations available here (``jax``; ``warp`` where warp-lang is installed).

MJX on CPU compiles a trial in ~25 s (2 cores) and a new scene MJCF compiles again: the jaw
tests share one scene (a heavier box is a mass scale, not a new scene), the cup tests another.
"""

from __future__ import annotations

import importlib.util
import time

import numpy as np
import pytest
from mjxgrasp.kernels.raycast import mat_to_quat
from trial_helpers import grasps as _grasps, newton_residual

import mjxgrasp as mg
from mjxgrasp.bench.rollout import small_trials
from mjxgrasp.outcomes import DROPPED, HELD, INVALID, NO_CONTACT, NONE, label_from_quantities
from mjxgrasp.trials.mjx_engine import available_impls, default_impl, run_trials_mjx, trace_count
from mjxgrasp.trials.mujoco_engine import run_jaw_trials, run_trials
from mjxgrasp.trials.protocol import TrialConfig

H = 0.02                                             # 40 mm cube
JAW = mg.ParallelJaw.franka(pad_friction=0.3)      # 2 mu F = 42 N: 0.5 kg holds, 8 kg slips
# 387 steps: short approach, 0.5 s close (the Franka needs 0.4 s for 80 -> 40 mm, so closing on
# air it is still moving at the end: "still closing"), 3 cm lift
CONFIG = TrialConfig(shake=(), settle_time=0.01, clearance=0.01, close_time=0.5, lift_acceleration=2.0,
                     lift_speed=0.8, lift_height=0.03, hold_time=0.05)
RECORDED = [1, 3]          # rows whose trials are recorded (every MJX call here records two: one compile)


@pytest.fixture(params=available_impls())
def impl(request):
    """Each MJX implementation this machine can run."""
    return request.param


def _scene(mass: float) -> mg.Scene:
    box = mg.Object.box((H, H, H), mass=mass, friction=0.3)
    return mg.Scene((box,), "table", np.array([[0.0, 0.0, H, 1.0, 0.0, 0.0, 0.0]]))


def _agree(c, x):
    assert list(x.label) == list(c.label) and list(x.reason) == list(c.reason), (c.names, x.names)
    assert x.object.tolist() == c.object.tolist()
    # a sliding drop's moment moves with the solvers' convergence (CG float32 against Newton float64)
    np.testing.assert_allclose(x.time_held, c.time_held, atol=5 * CONFIG.timestep + 1e-6)
    np.testing.assert_allclose(x.slip, c.slip, atol=1e-3)
    # a held grasp's peak is the squeeze (both actuators at their force limit) plus the closing
    # impact (160-170 N against 140 N here), which moves with the solver (float32 CG or Newton
    # against float64 Newton: up to 5% apart); a sliding drop's peak is an impact transient
    # alone, so there both need only the squeeze
    squeeze = 2 * JAW.force
    held = c.label == HELD
    np.testing.assert_allclose(x.peak_force[held], c.peak_force[held], rtol=0.06)
    dropped = c.label == DROPPED
    for out in (c, x):
        assert np.all(out.peak_force[held | dropped] >= squeeze), out.peak_force
    np.testing.assert_allclose(x.final_pose[:, :3], c.final_pose[:, :3], atol=1e-3)


def _traces_agree(c, x):
    """The engines' traces of the same trials: same rows, labels and lengths; poses within 1 mm;
    a held trial's recorded forces move the box as Newton's second law says, in both."""
    assert [t.index for t in x.traces] == [t.index for t in c.traces] == RECORDED
    for tc, tx in zip(c.traces, x.traces):
        assert tx.label == tc.label and tx.engine.startswith("mjx") and len(tx) == len(tc)
        np.testing.assert_array_equal(tx.obj, tc.obj)
        np.testing.assert_array_equal(tx.gripper_body, tc.gripper_body)
        assert tx.qpos.shape == tc.qpos.shape
        np.testing.assert_allclose(tx.qpos, tc.qpos, atol=2e-3)
        assert not (tx.sealed.any() or tc.sealed.any()) and np.isnan(tx.seal_gap).all() and np.isnan(tc.seal_gap).all()
        np.testing.assert_allclose(tx.tcp_pose[:, :3], tc.tcp_pose[:, :3], atol=1e-3)
        np.testing.assert_allclose(tx.object_poses[..., :3], tc.object_poses[..., :3], atol=1e-3)
        same_rotation = np.abs(np.sum(tx.gripper_poses[..., 3:] * tc.gripper_poses[..., 3:], axis=-1))
        np.testing.assert_allclose(same_rotation, 1.0, atol=1e-4)
        if tc.label == "held":
            # the recorded forces are those that move the box: F + m g = m a over the lift and hold
            # (float64 C to rounding, float32 MJX to its precision)
            for t, tol in ((tc, 1e-6), (tx, 0.01)):
                residual = newton_residual(t, 0.5, CONFIG.timestep, clear_of=H + 0.005)
                assert len(residual) > 50 and np.abs(residual).max() < tol, np.abs(residual).max()
        else:
            assert tx.contact_offsets[-1] == tc.contact_offsets[-1] == 0    # closed on air


def test_quaternions_and_label_rule_match_the_c_engine():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(8, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    import mujoco
    mats = np.zeros((8, 9))
    for i in range(8):
        mujoco.mju_quat2Mat(mats[i], q[i])
    mats = mats.reshape(8, 3, 3)
    ref = q * np.where(q[:, :1] < 0, -1.0, 1.0)                     # the same rotations, w >= 0
    got = np.asarray(mat_to_quat(mats.astype(np.float32)))
    np.testing.assert_allclose(got, ref, atol=1e-5)
    lab = label_from_quantities(np.array([NONE, NONE, NONE, NO_CONTACT]), np.array([True, True, False, True]),
                                np.array([0.02, 0.01, 0.03, 0.03]), 0.03)
    assert list(lab) == [HELD, DROPPED, DROPPED, INVALID]


def test_bad_arguments_name_the_argument():
    scene, g = _scene(0.5), _grasps([0.0, 0.0, H])
    with pytest.raises(ValueError, match="object_index"):
        run_trials_mjx(scene, g, JAW, CONFIG, object_index=2)
    with pytest.raises(ValueError, match="batch_size"):
        run_trials_mjx(scene, g, JAW, CONFIG, batch_size=0)
    with pytest.raises(ValueError, match="impl"):
        run_trials_mjx(scene, g, JAW, CONFIG, impl="torch")
    assert default_impl() == ("warp" if importlib.util.find_spec("warp") else "jax")    # warp-lang installed
    with pytest.raises(ValueError, match="scales"):
        run_trials_mjx(scene, g, JAW, CONFIG, scales=np.ones((1, 2)))
    none = run_trials_mjx(scene, _grasps([0.0, 0.0, H], valid=np.array([False])), JAW, CONFIG)
    assert none.names == ["invalid: no contact"]                 # padding rows: no simulation, no compile


def test_warp_without_warp_lang_is_a_clear_error(monkeypatch):
    from mujoco.mjx import warp as mjx_warp

    monkeypatch.setattr(mjx_warp, "WARP_INSTALLED", False)                # as where warp-lang is missing
    assert available_impls() == ("jax",) and default_impl() == "jax"
    with pytest.raises(ValueError, match="impl.*warp-lang"):
        run_trials_mjx(_scene(0.5), _grasps([0.0, 0.0, H]), JAW, CONFIG, impl="warp")


def test_warp_with_mismatched_mujoco_and_mjx_releases_is_a_clear_error(monkeypatch):
    """MuJoCo Warp inside mujoco-mjx 4.1 fails on mujoco 4.2's models: refused before it runs."""
    from importlib import metadata

    from mujoco.mjx import warp as mjx_warp

    monkeypatch.setattr(mjx_warp, "WARP_INSTALLED", True)
    real = metadata.version
    monkeypatch.setattr(metadata, "version", lambda name: {"mujoco": "4.2.0", "mujoco-mjx": "4.1.0"}.get(name)
                        or real(name))
    assert available_impls() == ("jax",)
    with pytest.raises(ValueError, match=r'impl.*"warp" with mujoco 4\.2\.0 and mujoco-mjx 4\.1\.0'):
        run_trials_mjx(_scene(0.5), _grasps([0.0, 0.0, H]), JAW, CONFIG, impl="warp")
    monkeypatch.setattr(metadata, "version", lambda name: {"mujoco": "4.1.2", "mujoco-mjx": "4.1.0"}.get(name)
                        or real(name))
    assert available_impls() == ("jax", "warp")                   # patch releases of one release pair


def test_light_box_held_and_beside_still_closing_agree_without_recompiling(impl, capsys):
    """Beside the box, the Franka closes on air and is still moving when the 0.5 s close ends."""
    scene = _scene(0.5)
    grasps = _grasps([[0.0, 0.0, H], [0.1, 0.0, H], [0.0, 0.0, 0.0], [0.0, 0.003, H]],
                     valid=np.array([True, True, False, True]))
    c = run_trials(scene, grasps, JAW, CONFIG, record=RECORDED)
    assert c.names == ["held", "invalid: still closing", "invalid: no contact", "held"]    # row 2: padding
    before = trace_count()
    t0 = time.perf_counter()
    # 3 valid rows: 2 chunks, one padded; rows 1 and 3 recorded, one in each chunk
    x = run_trials_mjx(scene, grasps, JAW, CONFIG, batch_size=2, impl=impl, record=RECORDED)
    first = time.perf_counter() - t0
    assert trace_count() == before + 1
    _agree(c, x)
    _traces_agree(c, x)
    # same shapes, other grasps: the compiled rollout is reused
    moved = _grasps([[0.0, 0.002, H], [0.0, 0.1, H], [0.0, 0.0, 0.0], [0.002, 0.0, H]],
                    valid=np.array([True, True, False, True]))
    t0 = time.perf_counter()
    again = run_trials_mjx(scene, moved, JAW, CONFIG, batch_size=2, impl=impl, record=RECORDED)
    second = time.perf_counter() - t0
    assert trace_count() == before + 1, "recompiled"
    _agree(run_jaw_trials(scene, moved, JAW, CONFIG), again)
    assert "load on device" not in capsys.readouterr().out          # Warp's module messages are off
    print(f"\nMJX CPU: first call (compile + run) {first:.1f} s, second {second:.2f} s "
          f"for {CONFIG.n_steps}-step trials, batch 2")


def test_heavy_box_dropped_agrees_through_a_mass_scale_without_recompiling(impl):
    """The 0.5 kg box scaled to 8 kg (2 mu F = 42 N < 8 kg x g) slips out; same compiled rollout."""
    scene = _scene(0.5)
    grasps = _grasps([[0.0, 0.0, H], [0.1, 0.0, H], [0.0, 0.0, 0.0], [0.0, 0.0, H]],
                     valid=np.array([True, True, False, True]))
    scales = np.ones((4, 3))
    scales[[0, 1], 1] = 16.0
    c = run_trials(scene, grasps, JAW, CONFIG, scales=scales)
    assert c.names == ["dropped", "invalid: still closing", "invalid: no contact", "held"]
    before = trace_count()
    x = run_trials_mjx(scene, grasps, JAW, CONFIG, scales=scales, batch_size=2, impl=impl, record=[0, 3])
    assert trace_count() == before
    _agree(c, x)
    assert x.slip[0] > 0.02                                     # slid out of the pads during the lift


def _suction_set():
    """The small suction set's scene and base grasps plus physics-pinned extra rows: the box with
    a tenth of the vacuum (1.9 N < 0.2 kg x (g + a) = 2.4 N: dropped), the can with a twentieth
    (0.9 N < 1.8 N: dropped), a cup across the box's edge (unsealed), one beside both (no contact)."""
    scene, cup, base, _, config = small_trials(4)
    extra = _grasps([[-0.06, 0.0, 0.04], [0.06, 0.0, 0.05], [-0.03, 0.0, 0.04], [0.0, 0.1, 0.04]])
    g = mg.GraspSet.concatenate([base.take(np.arange(4)), extra])
    scales = np.ones((8, 3))
    scales[4, 2], scales[5, 2], scales[1, :2] = 0.1, 0.05, (1.2, 0.8)
    expected = ["held"] * 4 + ["dropped", "dropped", "invalid: unsealed", "invalid: no contact"]
    return scene, cup, g, scales, config, expected


def test_suction_labels_agree_with_the_c_engine_and_a_blow_up_stays_in_its_lane(impl):
    """Cup trials on a box and a (prism-hull) cylinder: MJX gives the C engine's labels, which are
    the physics' ones. Then one trial's object gets a 1e-9 mass factor (a 0.2 ug box under an
    18.8 N pull): that trial is invalid: unstable, and the other trials' results do not change."""
    scene, cup, g, scales, config, expected = _suction_set()
    c = run_trials(scene, g, cup, config, scales=scales, record=[0, 6])
    assert c.names == expected
    x = run_trials_mjx(scene, g, cup, config, scales=scales, batch_size=8, impl=impl, record=[0, 6])
    assert x.names == expected
    for tc, tx in zip(c.traces, x.traces):             # the seal and its gap, step by step (held; on the edge)
        assert len(tx) == len(tc) and abs(int(tx.sealed.sum()) - int(tc.sealed.sum())) <= 2
        # the lip's touches (the steps with a seal check) and a rim ray that grazes the box's edge
        # (hit in one engine, missed in the other: float32 JAX rays against MuJoCo's) may differ
        # at a step or two while the tilting lip settles
        assert np.count_nonzero(np.isnan(tx.seal_gap) != np.isnan(tc.seal_gap)) <= 2
        finite = np.isfinite(tc.seal_gap) & np.isfinite(tx.seal_gap)
        assert np.count_nonzero(np.isfinite(tx.seal_gap) != np.isfinite(tc.seal_gap)) <= 2
        # within the lip tolerance at the same steps; the gaps themselves agree but where the pull
        # starts: the C engine's lip rebounds there by up to 2.3 mm for a few steps, MJX's hardly
        tol = cup.lip_tolerance
        assert np.count_nonzero((tx.seal_gap[finite] <= tol) != (tc.seal_gap[finite] <= tol)) <= 2
        close = np.abs(tx.seal_gap[finite] - tc.seal_gap[finite]) <= 5e-4
        assert not finite.any() or close.mean() >= 0.9, close.mean()           # (on the edge: none finite)
    held = c.label == HELD
    np.testing.assert_allclose(x.time_held[held], c.time_held[held], atol=2 * config.timestep + 1e-6)
    # final positions within 2 mm of C's, but for one: the held can (trial 2) settles in the cup at a
    # tilt that float rounding decides, and MJX's own result for it moves by 3 mm with the batch
    # (the JAX implementation on the CPU, 2026-12-21: batches of 4 and of 8 put it 0.03 mm and
    # 2.9 mm from C's), so one held trial may differ by up to 5 mm
    gap = np.abs(x.final_pose[held, :3] - c.final_pose[held, :3]).max(axis=1)
    assert np.count_nonzero(gap > 2e-3) <= 1 and gap.max() <= 5e-3, gap
    # when a too-weak pull lets go depends on how the lip leaves the surface (float32 against
    # float64 contact dynamics): both engines only agree that it happens during the lift
    for out in (c, x):
        assert np.all((out.time_held[4:6] > 0) & (out.time_held[4:6] < config.lift_time)), out.time_held
    blown = scales.copy()
    blown[2, 1] = 1e-9
    y = run_trials_mjx(scene, g, cup, config, scales=blown, batch_size=8, impl=impl, record=[0, 6])
    assert y.names[2] == "invalid: unstable simulation", y.names
    others = np.arange(8) != 2
    for field in ("label", "reason", "time_held", "slip", "peak_force", "final_pose"):
        np.testing.assert_array_equal(getattr(y, field)[others], getattr(x, field)[others])


@pytest.mark.parametrize("impl", [default_impl()])
def test_free_floating_grasp_from_below_agrees(impl):
    """No support, the box held in place until the jaws closed: a grasp from below holds it and
    lifts it along -approach (down), as in the C engine. On the default implementation only:
    free floating changes the trial's rules, which both implementations share (the JAX one's
    physics is the other tests'; its compile here took a minute on a CPU)."""
    from dataclasses import replace

    scene = _scene(0.5)
    floating = replace(CONFIG, free_floating=True)
    below = _grasps([[0.0, 0.0, H], [0.1, 0.0, H]], rotation=np.eye(3))       # approach +z
    c = run_trials(scene, below, JAW, floating)
    assert c.names == ["held", "invalid: still closing"]
    assert c.final_pose[0, 2] == pytest.approx(H - CONFIG.lift_height, abs=0.005)
    _agree(c, run_trials_mjx(scene, below, JAW, floating, impl=impl))


def test_the_engine_keeps_sleeping_on_warp_gpus_only(monkeypatch):
    """MuJoCo Warp's sleeping is 4-36x slower on a CPU, JAX has none (rollout_mjx: "sleeping")."""
    import mujoco

    from mjxgrasp.trials import mjx_engine as rollout_mjx

    scene, cup, _, _, config = small_trials(1)
    for impl in available_impls():
        engine = rollout_mjx._Engine(scene, cup, config, None, impl)
        assert bool(engine.model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP) is rollout_mjx._sleeps(impl)
    monkeypatch.setattr(rollout_mjx.jax, "default_backend", lambda: "cpu")
    assert not rollout_mjx._sleeps("warp") and not rollout_mjx._sleeps("jax")
    monkeypatch.setattr(rollout_mjx.jax, "default_backend", lambda: "gpu")
    assert rollout_mjx._sleeps("warp") and not rollout_mjx._sleeps("jax")


@pytest.mark.skipif("warp" not in available_impls(), reason="needs warp-lang")
def test_warp_contact_list_overflow_is_warned(monkeypatch):
    """A shared contact list too small for the batch (2 rows for a box resting on a table with 4
    corner contacts) drops contacts, and the engine says so (its own scene: a cached engine with
    this tiny list is used by no other test)."""
    from mjxgrasp.trials import mjx_engine as rollout_mjx

    monkeypatch.setattr(rollout_mjx, "_warp_data_sizes", lambda model, batch_size: {"naconmax": 2, "njmax": 64})
    with pytest.warns(UserWarning, match="overflowed its contact or constraint capacity"):
        run_trials_mjx(_scene(0.6), _grasps([0.0, 0.0, H]), JAW, CONFIG, impl="warp", batch_size=1)
