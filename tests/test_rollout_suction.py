"""The MuJoCo C engine for suction trials: labels pinned by physics (vacuum pull limit, seal check)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from trial_helpers import TOP_DOWN, grasps as _grasps

import mjxgrasp as mg
from mjxgrasp.outcomes import DROPPED, HELD, NONE
from mjxgrasp.trials.mujoco_engine import run_suction_trials
from mjxgrasp.trials.protocol import TrialConfig

G = 9.81
CUP = mg.SuctionCup(diameter=0.02, vacuum=20_000.0)   # pull dP A = 6.28 N
HALF = (0.03, 0.03, 0.02)                        # a flat-topped 60 x 60 x 40 mm box
# Shake-free: the lift's start (a = 2 m/s^2 for 0.15 s) is the largest load, m (g + a).
CONFIG = TrialConfig(shake=(), close_time=0.3, lift_acceleration=2.0, lift_speed=0.3, lift_height=0.1, press=0.0)
# The lip must touch (a MuJoCo contact) to seal: the TCP goes 0.2 mm past the surface. Much
# more overtravel (1 mm) makes the lift start with the bellows relaxing, so the cup jerks the
# object off the table at speed and breaks the seal early.
PRESS = 0.0002


def _scene(obj) -> mg.Scene:
    return mg.Scene((obj,), "table", np.array([[0.0, 0.0, obj.half_extents()[2], 1.0, 0.0, 0.0, 0.0]]))


TOP_CENTRE = [0.0, 0.0, 2 * HALF[2] - PRESS]


def test_suction_limit_transition_within_10_percent():
    """Held while m (g + a) < dP A, dropped above: the label flips within 10% of m*."""
    m_star = CUP.max_pull / (G + CONFIG.lift_acceleration)          # 0.532 kg
    ratios = np.array([0.7, 0.85, 0.9, 0.95, 1.05, 1.2])
    labels = []
    for r in ratios:
        out = run_suction_trials(_scene(mg.Object.box(HALF, mass=r * m_star)), _grasps(TOP_CENTRE), CUP, CONFIG)
        assert out.reason[0] == NONE, out.names
        labels.append(int(out.label[0]))
    labels = np.array(labels)
    assert set(labels) == {HELD, DROPPED}, labels
    first_drop = int(np.argmax(labels == DROPPED))
    assert np.all(labels[:first_drop] == HELD) and np.all(labels[first_drop:] == DROPPED), labels   # one flip
    transition = 0.5 * (ratios[first_drop - 1] + ratios[first_drop])
    assert abs(transition - 1.0) <= 0.1, (ratios, labels)


def test_a_side_face_grasp_holds_by_friction_up_to_mu_times_the_pull():
    """The load of a plate held on its side face is all shear, carried by the lip's friction
    (mu = 1) under the pull: held well below mu dP A / (g + a), dropped well above."""
    plate = (0.03, 0.005, 0.04)                                      # standing, 10 mm thick
    side = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])   # approach +y, closing x
    m_star = 1.0 * CUP.max_pull / (G + CONFIG.lift_acceleration)
    names = []
    for ratio in (0.8, 1.5):
        scene = mg.Scene((mg.Object.box(plate, mass=ratio * m_star),), "table",
                         np.array([[0.0, 0.0, plate[2], 1.0, 0.0, 0.0, 0.0]]))
        names += run_suction_trials(scene, _grasps([0.0, -plate[1] + PRESS, plate[2]], rotation=side), CUP,
                                    CONFIG).names
    assert names == ["held", "dropped"]

def test_seal_check_edge_small_sphere_and_face():
    box = _scene(mg.Object.box(HALF, mass=0.2))
    face = run_suction_trials(box, _grasps(TOP_CENTRE), CUP, CONFIG)
    assert face.names == ["held"]
    assert face.final_pose[0, 2] > HALF[2] + 0.5 * CONFIG.lift_height
    assert face.slip[0] < 0.002
    edge = run_suction_trials(box, _grasps([HALF[0], 0.0, 2 * HALF[2] - PRESS]), CUP, CONFIG)
    assert edge.names == ["invalid: unsealed"]
    ball = mg.Object.sphere(0.004, mass=0.01)                      # 8 mm ball under a 20 mm cup
    small = run_suction_trials(_scene(ball), _grasps([0.0, 0.0, 0.008 - 0.001]), CUP, CONFIG)
    assert small.names == ["invalid: unsealed"]
    beside = run_suction_trials(box, _grasps([0.1, 0.0, 2 * HALF[2] - PRESS]), CUP, CONFIG)
    assert beside.names == ["invalid: no contact"]


def _tilted_labels(cup, degrees):
    box = _scene(mg.Object.box(HALF, mass=0.2))
    labels = []
    for d in degrees:
        a = np.radians(d)
        tilt = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
        labels += run_suction_trials(box, _grasps(TOP_CENTRE, tilt @ TOP_DOWN), cup, CONFIG).names
    return labels


def test_tilted_rigid_lip_seals_while_the_rim_gap_of_the_tilt_is_within_the_lip_tolerance():
    """A rigid lip (``max_tilt=0``) tilted by theta over a flat face leaves 2 r sin(theta) between
    its low and high rim points: 2.1 mm at 6 degrees seals (tolerance 3 mm), 4.2 mm at 12 degrees
    does not, however long the lip is pressed on (the seal is tried at every step of the close)."""
    rigid = replace(CUP, max_tilt=0.0)
    assert 2 * CUP.radius * np.sin(np.radians(6.0)) < CUP.lip_tolerance < 2 * CUP.radius * np.sin(np.radians(12.0))
    assert _tilted_labels(rigid, (6.0, 12.0)) == ["held", "invalid: unsealed"]


def test_the_bellows_tilts_the_lip_onto_a_face_the_rigid_lip_misses():
    """The default cup's lip tilts on its bellows (up to 26.6 degrees): at 12 and 20 degrees off
    the face's normal it turns onto the face and seals; at 45 degrees, past the tilt limit plus
    the lip's flexion (35 degrees), it does not."""
    assert _tilted_labels(CUP, (12.0, 20.0, 45.0)) == ["held", "held", "invalid: unsealed"]


def test_bitwise_determinism():
    scene = _scene(mg.Object.box(HALF, mass=0.3))
    grasps = _grasps([TOP_CENTRE, [HALF[0], 0.0, 2 * HALF[2] - PRESS], [0.005, 0.0, 2 * HALF[2] - PRESS]])
    first = run_suction_trials(scene, grasps, CUP, CONFIG)
    again = run_suction_trials(scene, grasps, CUP, CONFIG, workers=2)
    assert first.names == ["held", "invalid: unsealed", "held"]
    for name in ("label", "reason", "time_held", "slip", "peak_force", "final_pose"):
        assert np.array_equal(getattr(first, name), getattr(again, name)), name


def test_grasps_on_the_surface_need_the_lip_pressed():
    """A candidate lies exactly on the surface: without a press the lip never touches it."""
    from dataclasses import replace

    box = _scene(mg.Object.box(HALF, mass=0.2))
    on_surface = _grasps([0.0, 0.0, 2 * HALF[2]])
    pressed = run_suction_trials(box, on_surface, CUP, replace(CONFIG, press=0.002))
    assert pressed.names == ["held"]
    assert run_suction_trials(box, on_surface, CUP, replace(CONFIG, press=0.0)).names == ["invalid: no contact"]
    assert run_suction_trials(box, on_surface, CUP, replace(CONFIG, press=None)).names == ["held"]   # the cup's 2 mm


def _leaking(monkeypatch, first: int, steps: int):
    """Make rim point 0 leak (gap inf) at steps ``first`` to ``first + steps - 1`` of the C engine's trials."""
    import mjxgrasp.trials.mujoco_engine as rm

    rim_gaps = rm._rim_gaps

    def leaky(model, data, *args):
        gaps = rim_gaps(model, data, *args)
        k = int(np.rint(data.time / CONFIG.timestep))
        return np.where(np.arange(len(gaps)) == 0, np.inf, gaps) if first <= k < first + steps else gaps

    monkeypatch.setattr(rm, "_rim_gaps", leaky)


def test_a_leak_breaks_the_seal_only_when_it_lasts_the_leak_window(monkeypatch):
    """A rim leak (a gap beyond the tolerance) shorter than ``leak_window`` is forgiven: held; one
    that lasts it breaks the seal for good at its last step: dropped, held until then."""
    dt, window = CONFIG.timestep, CONFIG.leak_window_steps
    lift_start = CONFIG.boundaries()[3]
    first = int(np.rint((lift_start + 0.1) / dt))            # the first leaking step (data.time = first * dt)
    box = _scene(mg.Object.box(HALF, mass=0.2))
    outcomes = {}
    for steps in (window - 1, window):
        _leaking(monkeypatch, first, steps)
        outcomes[steps] = run_suction_trials(box, _grasps(TOP_CENTRE), CUP, CONFIG)
    assert window > 1
    assert outcomes[window - 1].names == ["held"]
    assert outcomes[window].names == ["dropped"]
    assert np.isclose(outcomes[window].time_held[0], (first + window - 1) * dt - lift_start)
    assert outcomes[window - 1].time_held[0] > outcomes[window].time_held[0]


def test_a_seal_broken_during_the_press_forms_again_and_the_lift_needs_one(monkeypatch):
    """Within the close phase a broken seal forms again once the rim is within tolerance (held);
    a cup whose seal is broken when the close phase ends is ``invalid: unsealed``, not dropped."""
    dt = CONFIG.timestep
    close_start, lift_start = CONFIG.boundaries()[2], CONFIG.boundaries()[3]
    first = int(np.rint((close_start + 0.2) / dt))          # well after the seal formed
    box = _scene(mg.Object.box(HALF, mass=0.2))
    _leaking(monkeypatch, first, 2 * CONFIG.leak_window_steps)
    assert run_suction_trials(box, _grasps(TOP_CENTRE), CUP, CONFIG).names == ["held"]
    _leaking(monkeypatch, first, int(np.rint(lift_start / dt)) - first + 1)   # leaking up to the lift
    assert run_suction_trials(box, _grasps(TOP_CENTRE), CUP, CONFIG).names == ["invalid: unsealed"]


def test_the_trace_records_the_seal_and_its_gap():
    """Traces of the small suction set (C engine): the cup centred on the box's flat top seals at its
    first lip contact and stays sealed with the rim within a fraction of a millimetre; a tenth of
    the vacuum seals, then the lip peels off (gap beyond the tolerance) and the seal breaks; a cup
    on the box's edge never seals: the rim rays beyond the edge miss the box (an infinite gap)."""
    from test_rollout_mjx import _suction_set

    from mjxgrasp.trials.mujoco_engine import run_trials
    from mjxgrasp.trials.protocol import Phase

    scene, cup, g, scales, config, expected = _suction_set()
    out = run_trials(scene, g, cup, config, scales=scales, record=[0, 4, 6])
    assert out.names == expected
    flat, weak, edge = out.traces
    tol = cup.lip_tolerance
    for t in (flat, weak, edge):
        checked = ~np.isnan(t.seal_gap)
        first = int(np.argmax(checked))
        assert t.phase[first] == Phase.CLOSE and not checked[:first].any()     # from the first lip contact
    assert flat.sealed[np.argmax(~np.isnan(flat.seal_gap)):].all()
    assert np.median(flat.seal_gap[flat.sealed]) < 0.1 * tol
    assert weak.sealed.any() and not weak.sealed[-1] and weak.seal_gap[np.flatnonzero(weak.sealed)[-1] + 1] > tol
    checked = ~np.isnan(edge.seal_gap)
    assert not edge.sealed.any() and np.isinf(edge.seal_gap[checked]).all()
