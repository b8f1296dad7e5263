"""Trials of several scenes in one MuJoCo Warp batch (trials.worlds, trials.worlds_engine): the
scenes' structure groups, the shared model's meshes, and labels that are each scene's own.

Three one-object mesh scenes (the same structure: one box mesh in principal axes on the table):
a light box, a light box of other dimensions, and a heavy copy of the first that the weak jaw
cannot hold (2 mu F = 12 N against 29 N). MuJoCo C runs each scene on its own model: the world
engine, running them as worlds of one model, must give each scene's labels and final poses.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from trial_helpers import grasps as _grasps

import mjxgrasp as mg
from mjxgrasp.trials.protocol import TrialConfig

pytest.importorskip("warp")

from mjxgrasp.trials.mjx_engine import run_trials_mjx  # noqa: E402
from mjxgrasp.trials.mujoco_engine import run_trials  # noqa: E402
from mjxgrasp.trials.worlds import WorldSet, group_by_structure, structure_key  # noqa: E402
from mjxgrasp.trials.model import prepared_model  # noqa: E402
from mjxgrasp.trials import mjx_engine  # noqa: E402
from mjxgrasp.trials.worlds_engine import batch_plan, run_trials_worlds  # noqa: E402

JAW = mg.ParallelJaw(force=20.0, pad_friction=0.3)        # 2 mu F = 12 N: 0.3 kg held, 3 kg dropped
CONFIG = TrialConfig(shake=(), settle_time=0.01, clearance=0.01, close_time=0.5, lift_height=0.03, lift_speed=0.3,
                     hold_time=0.05)
HALVES = [(0.02, 0.02, 0.03), (0.015, 0.025, 0.02), (0.02, 0.02, 0.03)]
MASSES = [0.2, 0.3, 3.0]


def _mesh_scene(folder, half, mass) -> mg.Scene:
    path = folder / f"box{len(list(folder.iterdir()))}.stl"
    trimesh.creation.box(2 * np.asarray(half)).export(path)
    obj = mg.Object.from_mesh(path, mass=mass, name="box", axes="principal")
    return mg.Scene((obj,), "table", np.array([[0.0, 0.0, obj.half_extents()[2], 1, 0, 0, 0]]))


def _top_grasps(scene) -> mg.GraspSet:
    """A top-down grasp 12 mm below the top, and one 5 cm above the object (it closes on air)."""
    top = 2 * scene.objects[0].half_extents()[2]
    return _grasps([[0.0, 0.0, top - 0.012], [0.0, 0.0, top + 0.05]])


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("meshes")
    return [_mesh_scene(folder, h, m) for h, m in zip(HALVES, MASSES)]


@pytest.fixture(scope="module")
def worlds(scenes):
    """The world engine's outcomes of the three scenes, in one batch of 8."""
    return run_trials_worlds(scenes, [_top_grasps(s) for s in scenes], JAW, CONFIG, batch_size=8)


def test_each_scene_gets_its_own_labels_and_poses(scenes, worlds):
    names = [o.names for o in worlds]
    assert names == [["held", "invalid: still closing"], ["held", "invalid: still closing"],
                     ["dropped", "invalid: still closing"]]
    for scene, out in zip(scenes, worlds):
        ref = run_trials(scene, _top_grasps(scene), JAW, CONFIG)
        assert out.names == ref.names and out.engine == "mjx-warp-worlds"
        np.testing.assert_allclose(out.final_pose[:, :3], ref.final_pose[:, :3], atol=1e-3)
    # the second box is shorter (40 mm): its held pose ends lower than the first's (60 mm)
    assert worlds[1].final_pose[0, 2] < worlds[0].final_pose[0, 2] - 0.005


def test_a_world_steps_as_its_scene_does_on_mjx_warp(scenes, worlds):
    ref = run_trials_mjx(scenes[1], _top_grasps(scenes[1]), JAW, CONFIG, impl="warp", batch_size=8)
    assert ref.names == worlds[1].names
    np.testing.assert_allclose(worlds[1].final_pose, ref.final_pose, atol=1e-5)


def test_the_shared_model_holds_each_distinct_mesh_once(scenes):
    config = CONFIG.for_gripper(JAW)
    one = WorldSet.of([scenes[0], scenes[2]], JAW, config)          # the same mesh, other masses
    assert one.model.nmesh == prepared_model(scenes[0], JAW, config)[0].nmesh
    assert "geom_dataid" not in one.varying and one.varying["body_mass"].shape[0] == 2
    both = WorldSet.of(scenes[:2], JAW, config)
    assert both.model.nmesh == 2 * one.model.nmesh
    ids = both.varying["geom_dataid"]
    mesh_geoms = np.flatnonzero(np.asarray(both.model.geom_type) == 7)
    assert np.all(ids[0, mesh_geoms] != ids[1, mesh_geoms])


def test_scenes_group_by_structure(scenes):
    config = CONFIG.for_gripper(JAW)
    box = mg.Scene.from_objects([mg.Object.box((0.02, 0.02, 0.02), mass=0.1)], "table", seed=0, settle=False)
    two = mg.Scene.from_objects([mg.Object.box((0.02, 0.02, 0.02), mass=0.1),
                                 mg.Object.box((0.03, 0.02, 0.01), mass=0.2)], "table", seed=0, settle=False)
    bigger = mg.Scene.from_objects([mg.Object.box((0.03, 0.01, 0.02), mass=0.4)], "table", seed=3, settle=False)
    assert group_by_structure([box, scenes[0], two, bigger, scenes[1]], JAW, config) == [[0, 3], [1, 4], [2]]
    assert structure_key(prepared_model(box, JAW, config)[0]) != structure_key(prepared_model(two, JAW, config)[0])
    with pytest.raises(ValueError, match=r"^scenes: .*one structure.*got scene 1 of another structure"):
        WorldSet.of([box, two], JAW, config)


def test_bad_inputs_name_the_argument(scenes):
    g = [_top_grasps(s) for s in scenes[:2]]
    with pytest.raises(ValueError, match=r"^grasps: expected one GraspSet per scene \(2\), got 1"):
        run_trials_worlds(scenes[:2], g[:1], JAW, CONFIG)
    with pytest.raises(ValueError, match=r"^scales: expected None or one \(N, 3\) array per scene"):
        run_trials_worlds(scenes[:2], g, JAW, CONFIG, scales=[np.ones((2, 3))])
    with pytest.raises(ValueError, match=r"^scales: expected an \(2, 3\) array"):
        run_trials_worlds(scenes[:2], g, JAW, CONFIG, scales=[np.ones((2, 3)), np.ones((3, 3))])
    with pytest.raises(ValueError, match=r"^batch_size: expected None or a positive integer, got 0"):
        run_trials_worlds(scenes[:2], g, JAW, CONFIG, batch_size=0)
    with pytest.raises(ValueError, match=r"^max_batch_size: expected an integer >= 1, got 0"):
        run_trials_worlds(scenes[:2], g, JAW, CONFIG, max_batch_size=0)
    with pytest.raises(ValueError, match=r"^scenes: expected a non-empty sequence of mjxgrasp.Scene"):
        WorldSet.of([], JAW, CONFIG)


def test_threads_sharing_a_batch_run_one_at_a_time(scenes, worlds):
    """Two threads run the same scenes (one engine, one batch of 8) with their grasps in other
    orders: each gets its own trials' labels, as run alone (the batch is loaded and run under its
    device's lock)."""
    from concurrent.futures import ThreadPoolExecutor

    orders = ([0, 1], [1, 0])
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda o: run_trials_worlds(scenes, [_top_grasps(s).take(o) for s in scenes], JAW,
                                                         CONFIG, batch_size=8), orders))
    for order, outs in zip(orders, runs):
        for out, alone in zip(outs, worlds):
            np.testing.assert_array_equal(out.label, alone.label[order])
            np.testing.assert_allclose(out.final_pose, alone.final_pose[order], atol=1e-6)


def test_a_batch_that_cannot_fit_is_refused_before_it_is_allocated(monkeypatch, scenes, worlds):
    """A new batch whose data and per-world fields exceed what Warp's device can hold is refused,
    naming the argument that chose its size; a batch already allocated (the fixture's 8) still runs."""
    from mjxgrasp.trials import worlds_engine

    engine = worlds_engine._engine(tuple(scenes), JAW, CONFIG)
    per_world, shared = engine.world_bytes
    assert per_world > 0 and shared >= 0
    room = int(worlds_engine.WARP_MEMORY_FACTOR * (shared + per_world * 10.5))      # room for 10 worlds
    monkeypatch.setattr(worlds_engine, "_warp_memory", lambda device: (room, "the test's device"))
    grasps = [_top_grasps(s) for s in scenes]
    with pytest.raises(ValueError, match=r"^batch_size: expected batches that fit the .* GB of the test's device: "
                                         r"at most about 10 trials .*, got 16 \(about .* GB\)"):
        run_trials_worlds(scenes, grasps, JAW, CONFIG, batch_size=16)
    fourfold = [mg.GraspSet.concatenate([g] * 4) for g in grasps]            # 24 trials: one batch of 24
    with pytest.raises(ValueError, match=r"^max_batch_size: expected batches that fit .* at most about 10 trials"):
        run_trials_worlds(scenes, fourfold, JAW, CONFIG, max_batch_size=32)
    eleven = [mg.GraspSet.concatenate([grasps[0]] * 3), mg.GraspSet.concatenate([grasps[1]] * 2), grasps[2].take([0])]
    with pytest.raises(ValueError, match=r"^max_batch_size: expected batches .* got 5 \+ 6 \(about"):
        run_trials_worlds(scenes, eleven, JAW, CONFIG, max_batch_size=6)   # 6 + 5: each fits, not both at once
    assert [o.names for o in run_trials_worlds(scenes, grasps, JAW, CONFIG, batch_size=8)] == [o.names for o in worlds]


def test_a_trial_program_runs_only_on_a_bound_batch():
    import jax
    import jax.numpy as jnp

    from mjxgrasp.trials.worlds_engine import _physics

    with pytest.raises(RuntimeError, match="world-engine trial program ran on .* with no batch bound there"):
        jax.block_until_ready(jax.jit(lambda: _physics("read", {}, (("nacon", (1,), "int32"),),
                                                       jnp.zeros(1, jnp.int32)))())


def test_a_failed_step_leaves_no_batch_bound_and_the_next_run_whole(monkeypatch, scenes, worlds):
    from mjxgrasp.trials import worlds_engine

    def broken(self, op, *args):
        raise ValueError("the test's broken step")

    grasps = [_top_grasps(s) for s in scenes]
    with monkeypatch.context() as patch:
        patch.setattr(worlds_engine._Batch, "apply", broken)
        with pytest.raises(RuntimeError, match="the test's broken step"):
            run_trials_worlds(scenes, grasps, JAW, CONFIG, batch_size=8)
    assert worlds_engine._BOUND == {} and not any(lock.locked() for lock in worlds_engine._DEVICE_LOCKS.values())
    outs = run_trials_worlds(scenes, grasps, JAW, CONFIG, batch_size=8)
    assert [o.names for o in outs] == [o.names for o in worlds]


@pytest.mark.parametrize("backend, cap", [("gpu", 16384), ("cpu", 32)])
def test_batches_are_as_few_as_the_cap_allows_and_little_padded(monkeypatch, backend, cap):
    monkeypatch.setattr(mjx_engine.jax, "default_backend", lambda: backend)
    quantum = cap // 8
    for n in [1, 2, 3, 7, 100, 2144, 7856, 9264, 16383, 16384, 16385, 18528, 27824, 50000, 71952, 108000, 1_000_000]:
        sizes = batch_plan(n)
        assert len(sizes) == -(-n // cap) and max(sizes) <= cap, (n, sizes)     # no more batches than full ones need
        assert n <= sum(sizes) < n + len(sizes) * quantum, (n, sizes)          # under an eighth of the cap each
        assert all(s == cap or s % quantum == 0 or s & (s - 1) == 0 for s in sizes), (n, sizes)
        assert len(set(sizes)) == 1 or set(sizes[:-1]) == {cap}, (n, sizes)    # equal, or full ones and a last
        per = -(-n // len(sizes))
        assert sum(sizes) <= len(sizes) * min(cap, per + quantum), (n, sizes)   # never more than equal batches


def test_the_plan_of_fewer_worlds_is_chosen():
    assert batch_plan(27824, cap=16384) == (14336, 14336)          # equal (28,672 worlds either way)
    assert batch_plan(71952, cap=16384) == (16384,) * 4 + (8192,)  # 73,728 worlds, not 5 x 16,384
    assert batch_plan(27824, cap=32768) == (28672,)                # one batch, padded to an eighth of the cap
    assert batch_plan(54208, cap=32768) == (28672, 28672)          # not 32,768 + 21,440 padded to 24,576: a tie
    assert batch_plan(5, cap=4) == (4, 1)                          # five worlds, not two batches of 3
    with pytest.raises(ValueError, match=r"^cap: expected an integer >= 1, got 0"):
        batch_plan(10, cap=0)


def test_cup_trials_seal_on_each_scene_s_own_geometry():
    """The cup's seal rays are cast against each trial's own scene: a 20 mm cup on a light box's
    top is held, on a heavy one (29 N against the 18.8 N pull) dropped; across an edge, unsealed."""
    cup = mg.SuctionCup()
    light = mg.Scene((mg.Object.box((0.03, 0.025, 0.02), mass=0.2),), "table", np.array([[0, 0, 0.02, 1, 0, 0, 0]]))
    heavy = mg.Scene((mg.Object.box((0.025, 0.03, 0.03), mass=3.0),), "table", np.array([[0, 0, 0.03, 1, 0, 0, 0]]))
    config = TrialConfig(shake=(), settle_time=0.01, clearance=0.01, close_time=0.1, lift_height=0.03,
                         lift_speed=0.3, hold_time=0.05, press=0.002)
    rot = np.diag([1.0, -1.0, -1.0])
    grasps = [_grasps([[0.0, 0.0, 2 * s.objects[0].size[2]], [s.objects[0].size[0], 0.0, 2 * s.objects[0].size[2]]],
                      rot) for s in (light, heavy)]
    outs = run_trials_worlds([light, heavy], grasps, cup, config)
    refs = [run_trials(s, g, cup, config) for s, g in zip((light, heavy), grasps)]
    assert [o.names for o in outs] == [r.names for r in refs] == [["held", "invalid: unsealed"],
                                                                  ["dropped", "invalid: unsealed"]]


def test_seal_geometry_sizes_are_rounded_up_to_a_few_per_octave():
    from mjxgrasp.trials.worlds_engine import _rounded_up

    assert [_rounded_up(n, 1) for n in (1, 2, 3, 4, 5, 9)] == [1, 2, 4, 4, 8, 16]
    sizes = [_rounded_up(n, 4) for n in range(1, 2049)]
    assert all(n <= m <= 1.25 * n for n, m in zip(range(1, 2049), sizes))
    assert len(set(sizes[1024:])) == 4                     # 1,025 .. 2,048: 1,280, 1,536, 1,792, 2,048


def test_cup_world_sets_of_three_and_four_scenes_share_one_trial_program():
    """The seal geometry is padded to four scenes in both sets (a power of two), so the second set
    reuses the first's compiled program; the scenes they share get the same labels."""
    from mjxgrasp.trials.worlds_engine import trace_count

    cup = mg.SuctionCup()
    boxes = [mg.Scene((mg.Object.box(size, mass=mass),), "table", np.array([[0, 0, size[2], 1, 0, 0, 0]]))
             for size, mass in [((0.03, 0.025, 0.02), 0.2), ((0.025, 0.03, 0.03), 3.0), ((0.03, 0.03, 0.025), 0.3),
                                ((0.028, 0.024, 0.022), 0.25)]]
    config = TrialConfig(shake=(), settle_time=0.01, clearance=0.01, close_time=0.1, lift_height=0.03,
                         lift_speed=0.3, hold_time=0.05, press=0.002)
    grasps = [_grasps([[0.0, 0.0, 2 * s.objects[0].size[2]]], np.diag([1.0, -1.0, -1.0])) for s in boxes]
    three = run_trials_worlds(boxes[:3], grasps[:3], cup, config, batch_size=4)
    traced = trace_count()
    four = run_trials_worlds(boxes, grasps, cup, config, batch_size=4)
    assert trace_count() == traced
    assert [o.names for o in four[:3]] == [o.names for o in three] == [["held"], ["dropped"], ["held"]]


def test_trays_of_the_same_objects_in_other_orders_share_a_batch_and_keep_their_indices():
    cup = mg.SuctionCup()
    box, can = mg.Object.box((0.03, 0.025, 0.02), mass=0.2, name="box"), mg.Object.cylinder(0.03, 0.025, mass=0.15,
                                                                                            name="can")
    first = mg.Scene((box, can), "table", np.array([[-0.06, 0, 0.02, 1, 0, 0, 0], [0.06, 0, 0.025, 1, 0, 0, 0]]))
    second = mg.Scene((can, box), "table", np.array([[-0.06, 0, 0.025, 1, 0, 0, 0], [0.06, 0, 0.02, 1, 0, 0, 0]]))
    config = TrialConfig(shake=(), settle_time=0.01, clearance=0.01, close_time=0.1, lift_height=0.03,
                         lift_speed=0.3, hold_time=0.05, press=0.002)
    assert group_by_structure([first, second], cup, config.for_gripper(cup)) == [[0, 1]]
    rot = np.diag([1.0, -1.0, -1.0])
    on_box = [_grasps([[-0.06, 0.0, 0.04], [0.06, 0.0, 0.05]], rot), _grasps([[0.06, 0.0, 0.04], [-0.06, 0.0, 0.05]], rot)]
    outs = run_trials_worlds([first, second], on_box, cup, config)
    assert [o.names for o in outs] == [["held", "held"], ["held", "held"]]
    assert outs[0].object.tolist() == [0, 1] and outs[1].object.tolist() == [1, 0]     # box, can in each tray's order
    np.testing.assert_allclose(outs[0].final_pose[:, :2], outs[1].final_pose[:, :2] * [-1, 1], atol=2e-3)


def test_a_plan_of_a_full_batch_and_a_smaller_last_one_keeps_every_trial(monkeypatch, scenes, worlds):
    """Nine trials under a cap of 8 run as batches of 8 and 1 (batch_plan), each trial with its own labels."""
    from mjxgrasp.trials import worlds_engine

    sizes = []
    run = worlds_engine._Engine.run
    monkeypatch.setattr(worlds_engine._Engine, "run", lambda self, world, *a: sizes.append(len(world)) or
                        run(self, world, *a))
    first = _top_grasps(scenes[0])
    grasps = [mg.GraspSet.concatenate([first, first, first.take([0])])] + [_top_grasps(s) for s in scenes[1:]]
    outs = run_trials_worlds(scenes, grasps, JAW, CONFIG, max_batch_size=8)
    assert sizes == [8, 1]
    assert outs[0].names == worlds[0].names * 2 + worlds[0].names[:1]
    assert [o.names for o in outs[1:]] == [o.names for o in worlds[1:]]


@pytest.fixture(scope="module")
def box_scene():
    """A one-box tray of another structure than the mesh scenes (a box primitive)."""
    return mg.Scene.from_objects([mg.Object.box((0.02, 0.02, 0.02), mass=0.1)], "table", seed=0, settle=False)


@pytest.mark.parametrize("prefetch", [True, False])
def test_scenes_of_several_structures_run_across_in_their_order(monkeypatch, scenes, worlds, box_scene, prefetch):
    """run_trials_across groups the scenes, gives each its own labels in the given order, and with
    prefetch builds the second group's world set on its builder thread while the first one steps."""
    import threading

    from mjxgrasp.trials import worlds_engine
    from mjxgrasp.trials.worlds_runner import run_trials_across

    built = {}                                   # scenes in the world set -> the thread that built it
    of = worlds_engine.WorldSet.of
    monkeypatch.setattr(worlds_engine.WorldSet, "of",
                        lambda *a: built.setdefault(len(a[0]), threading.current_thread().name) and of(*a))
    worlds_engine.forget_world_sets()
    mixed = [scenes[0], box_scene, scenes[1], scenes[2]]
    outs = run_trials_across(mixed, [_top_grasps(s) for s in mixed], JAW, CONFIG, prefetch=prefetch)
    assert [o.names for o in (outs[0], outs[2], outs[3])] == [o.names for o in worlds]
    assert outs[1].names == run_trials(box_scene, _top_grasps(box_scene), JAW, CONFIG).names
    assert sorted(built) == [1, 3] and built[3] == threading.current_thread().name     # the first group's here
    assert built[1].startswith("mjxgrasp-world-sets") == prefetch


def test_bad_inputs_to_run_across_name_the_argument(scenes):
    from mjxgrasp.trials.worlds_runner import run_trials_across

    g = [_top_grasps(s) for s in scenes[:2]]
    with pytest.raises(ValueError, match=r"^grasps: expected one GraspSet per scene \(2\), got 1"):
        run_trials_across(scenes[:2], g[:1], JAW, CONFIG)
    with pytest.raises(ValueError, match=r"^scales: expected None or one \(N, 3\) array per scene \(2\), got 1"):
        run_trials_across(scenes[:2], g, JAW, CONFIG, scales=[np.ones((2, 3))])
    with pytest.raises(ValueError, match=r"^prefetch: expected True or False, got 'yes'"):
        run_trials_across(scenes[:2], g, JAW, CONFIG, prefetch="yes")
    with pytest.raises(ValueError, match=r"^on_group: expected None or a function of a GroupRun, got list"):
        run_trials_across(scenes[:2], g, JAW, CONFIG, on_group=[])
    with pytest.raises(ValueError, match=r"^config: expected an mjxgrasp.trials.protocol.TrialConfig, got dict"):
        run_trials_across(scenes[:2], g, JAW, {})
    assert run_trials_across([], [], JAW, CONFIG) == []


def test_a_world_set_asked_for_by_two_threads_is_built_once_and_a_failed_one_is_not_kept(monkeypatch, scenes):
    import threading
    import time

    from mjxgrasp.trials import worlds_engine

    calls = []
    of = worlds_engine.WorldSet.of

    def slow(*a):
        calls.append(1)
        time.sleep(0.2)                      # the second thread asks while the first builds
        return of(*a)

    worlds_engine.forget_world_sets()
    monkeypatch.setattr(worlds_engine.WorldSet, "of", slow)
    threads = [threading.Thread(target=worlds_engine.prepare_world_set, args=(scenes[:2], JAW, CONFIG))
               for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and len(worlds_engine._ENGINES) == 1

    def broken(*a):
        calls.append(1)
        raise RuntimeError("the test's broken build")

    monkeypatch.setattr(worlds_engine.WorldSet, "of", broken)
    for _ in range(2):                       # not kept: built (and failing) again
        with pytest.raises(RuntimeError, match="the test's broken build"):
            worlds_engine.prepare_world_set(scenes[1:], JAW, CONFIG)
    assert len(calls) == 3 and len(worlds_engine._ENGINES) == 1
    worlds_engine.forget_world_sets()
    assert worlds_engine._ENGINES == {}


def test_grouping_and_building_a_world_set_compile_each_scene_once(monkeypatch, scenes):
    from mjxgrasp.trials import worlds, worlds_engine

    compiled = []
    prepared = worlds.prepared_model
    monkeypatch.setattr(worlds, "prepared_model", lambda *a: compiled.append(1) or prepared(*a))
    worlds.forget_trial_models()
    config = CONFIG.for_gripper(JAW)
    assert group_by_structure(scenes, JAW, config) == [[0, 1, 2]]
    WorldSet.of(scenes, JAW, config)
    worlds_engine.forget_world_sets()                 # the engines only: the models stay
    WorldSet.of(scenes[1:], JAW, config)
    assert len(compiled) == 3
    worlds.forget_trial_models()                      # forgotten: compiled again
    WorldSet.of(scenes[:1], JAW, config)
    assert len(compiled) == 4


def test_a_scene_s_canonical_order_is_made_once_and_forgotten_with_it():
    import gc

    from mjxgrasp.trials import worlds

    import weakref

    tray = mg.Scene.packaged_food(4, seed=1)
    first, order = worlds.canonical(tray)
    assert worlds.canonical(tray)[0] is first and sorted(order) == list(range(4))
    assert [o.name for o in first.objects] == [tray.objects[i].name for i in order]
    assert tray in worlds._CANONICAL
    alive = weakref.ref(tray)
    del tray, first
    gc.collect()
    assert alive() is None                       # the cache did not keep it


def test_each_world_set_is_built_once_and_handed_to_its_group_s_run(monkeypatch):
    """Five structure groups (trays of 1 to 5 boxes): each group after the first gets the world set
    its builder thread made (built once, however the engine cache evicts), the first its own."""
    from mjxgrasp.trials import worlds_engine, worlds_runner

    trays = [mg.Scene.from_objects([mg.Object.box((0.02, 0.02, 0.02), mass=0.1)] * k, "table", seed=k, settle=False)
             for k in range(1, 6)]
    built, handed = [], []

    class Engine:                                 # the world set, not built: its key only
        def __init__(self, world_set, gripper, config, key):
            built.append(len(world_set))
            self.key = key

    def run(scenes, grasps, gripper, config, *, scales, max_batch_size, world_set):
        handed.append(None if world_set is None else len(world_set.key[0]))
        assert world_set is None or world_set.key == worlds_engine._engine_key(
            tuple(worlds.canonical(s)[0] for s in scenes), gripper, config)
        return [len(s.objects) for s in scenes]

    from mjxgrasp.trials import worlds
    monkeypatch.setattr(worlds_engine.WorldSet, "of", lambda scenes, *a: scenes)
    monkeypatch.setattr(worlds_engine, "_Engine", Engine)
    monkeypatch.setattr(worlds_runner, "run_trials_worlds", run)
    worlds_engine.forget_world_sets()
    order = [2, 0, 4, 1, 3, 0]                    # six trays, five structures, the first twice
    grasps = [_top_grasps(trays[k]) for k in order]
    runs = []
    outs = worlds_runner.run_trials_across([trays[k] for k in order], grasps, JAW, CONFIG, on_group=runs.append)
    assert outs == [k + 1 for k in order]
    assert handed == [None, 2, 1, 1, 1] and sorted(built) == [1, 1, 1, 2]
    assert [(r.index, r.scenes) for r in runs] == [(0, (0,)), (1, (1, 5)), (2, (2,)), (3, (3,)), (4, (4,))]
    assert [r.trials for r in runs] == [sum(len(grasps[i]) for i in r.scenes) for r in runs]
    assert runs[0].waited == 0 and all(r.seconds >= 0 and r.waited >= 0 for r in runs)


def test_kept_scene_models_stay_under_their_byte_bound(monkeypatch, scenes):
    """With room for about two of the mesh scenes' models, the least recently used goes first and
    is compiled again when asked for."""
    from mjxgrasp.trials import worlds

    config = CONFIG.for_gripper(JAW)
    worlds.forget_trial_models()
    size = worlds._trial_model(scenes[0], JAW, config)[0].nbuffer
    monkeypatch.setattr(worlds, "TRIAL_MODEL_BYTES", int(2.5 * size))
    compiled = []
    prepared = worlds.prepared_model
    monkeypatch.setattr(worlds, "prepared_model", lambda *a: compiled.append(a[0]) or prepared(*a))
    worlds._trial_model(scenes[1], JAW, config)
    worlds._trial_model(scenes[0], JAW, config)           # used again: now the most recent
    worlds._trial_model(scenes[2], JAW, config)           # the third: scenes[1]'s model goes
    assert len(worlds._TRIAL_MODELS) == 2 and worlds._KEPT_BYTES[0] <= 2.5 * size
    worlds._trial_model(scenes[0], JAW, config)
    assert compiled == [scenes[1], scenes[2]]
    worlds._trial_model(scenes[1], JAW, config)
    assert compiled == [scenes[1], scenes[2], scenes[1]]
    worlds.forget_trial_models()
    assert worlds._TRIAL_MODELS == {} and worlds._KEPT_BYTES[0] == 0
