"""GPU-only checks: the kernels give the CPU's answer on an accelerator. Skipped without a GPU."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp.world import synthetic as sy
from mjxgrasp.bench.rollout import small_trials
from mjxgrasp.kernels import suction as ks
from mjxgrasp.trials.mjx_engine import available_impls, run_trials_mjx
from mjxgrasp.trials.mujoco_engine import run_trials


def _gpus():
    try:
        return jax.devices("gpu")
    except RuntimeError:
        return []


pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not _gpus(), reason="no GPU")]


def test_gpu_batch_matches_cpu():
    frame, _ = sy.packaged_food_depth_scene()
    frame = mg.remove_support(frame)
    frames = [sy.add_noise(frame, 0.001, 0.01, seed=s) for s in range(4)]
    depth = np.stack([f.depth for f in frames])
    k = np.stack([f.camera.intrinsics for f in frames])
    mask = np.stack([f.allowed for f in frames])
    cup = mg.SuctionCup()
    params = ks.SuctionParams(*(np.float32(x) for x in (0.9, 0.5, cup.radius, cup.lip_tolerance, cup.column_height)))
    out = {}
    for name, device in (("cpu", jax.devices("cpu")[0]), ("gpu", _gpus()[0])):
        args = jax.device_put((depth, k, mask, params), device)
        out[name] = jax.device_get(ks.suction_batch(*args, with_maps=True))
    # A pixel's quality counts neighbours whose normals agree within the threshold c: where a dot
    # product lies within float32 rounding of c, the two devices' roundings flip that neighbour
    # (one flip moves a quality by about 1 / 25); measured on an H100: 201 of 1,228,800 pixels.
    diff = np.abs(out["gpu"].quality_map - out["cpu"].quality_map)
    assert np.mean(diff > 1e-4) < 1e-3
    assert np.max(diff) <= 2.5 / 25
    for b in range(len(frames)):
        assert abs(int(out["gpu"].valid[b].sum()) - int(out["cpu"].valid[b].sum())) <= 2
        np.testing.assert_allclose(out["gpu"].position[b, 0], out["cpu"].position[b, 0], atol=1e-3)


@pytest.mark.skipif("warp" not in available_impls(), reason="needs warp-lang")
def test_warp_with_sleeping_gives_the_c_labels():
    """On a GPU MuJoCo Warp keeps the trial model's sleeping (rollout_mjx: "sleeping"), as C does."""
    scene, cup, grasps, scales, config = small_trials(8)
    c = run_trials(scene, grasps, cup, config, scales=scales, workers=1)
    x = run_trials_mjx(scene, grasps, cup, config, scales=scales, impl="warp")
    assert x.names == c.names
    np.testing.assert_allclose(x.time_held, c.time_held, atol=5 * config.timestep)


def test_a_labelling_job_on_mjx_agrees_with_the_c_engine(tmp_path):
    """The job's MJX path (one batch size for every unit) labels as MuJoCo C does (>= 90% of rows)."""
    pytest.importorskip("pyarrow")
    config = {"candidates": 8, "scenes": [{"seeds": [0, 1], "objects": 3, "support": "tray"}],
              "grippers": [{"kind": "suction", "diameter": 0.03}, {"kind": "jaw", "preset": "franka"}],
              "sources": [{"kind": "boxes"}]}
    mjx = mg.label(config, tmp_path / "mjx", backend="mjx").table()
    c = mg.label(config, tmp_path / "c", backend="mujoco").table()
    assert mjx.num_rows == c.num_rows > 0
    same = np.mean(np.array(mjx["label"].to_pylist()) == np.array(c["label"].to_pylist()))
    assert same >= 0.9, same


@pytest.mark.skipif("warp" not in available_impls(), reason="needs warp-lang")
def test_the_world_engine_on_a_gpu_gives_the_c_labels():
    """Trays of one structure in one MuJoCo Warp batch on the GPU (the trial as one JAX program, its
    captured step launched from an FFI call) label as MuJoCo C does on each tray (>= 97% of labels
    and reasons; the standard set's Warp rows give 99.2%, a fault such as world 0's static poses in
    every world 46%), and on the last GPU (``jax.default_device``) as on the first. That a world
    steps as its scene's own MJX run does is tests/test_worlds.py's, on the CPU; C is the reference
    here so that the test compiles no program per tray."""
    from mjxgrasp.bench.scenes import scene_trials
    from mjxgrasp.trials.protocol import SUCTION_CONFIG
    from mjxgrasp.trials.worlds import group_by_structure
    from mjxgrasp.trials.worlds_engine import run_trials_worlds

    cup = mg.SuctionCup()
    trays, grasps, scales = scene_trials(8, candidates=8, copies=3)
    group = max(group_by_structure(trays, cup, SUCTION_CONFIG.for_gripper(cup)), key=len)
    outs = run_trials_worlds([trays[i] for i in group], [grasps[i] for i in group], cup, SUCTION_CONFIG,
                             scales=[scales[i] for i in group])
    with jax.default_device(jax.devices()[-1]):
        last = run_trials_worlds([trays[i] for i in group], [grasps[i] for i in group], cup, SUCTION_CONFIG,
                                 scales=[scales[i] for i in group])
    assert np.mean(np.concatenate([a.label == b.label for a, b in zip(outs, last)])) >= 0.99
    same = total = 0
    for i, out in zip(group, outs):
        ref = run_trials(trays[i], grasps[i], cup, SUCTION_CONFIG, scales=scales[i], workers=None)
        same += int(np.sum((out.label == ref.label) & (out.reason == ref.reason)))
        total += len(ref)
    assert same >= 0.97 * total, (same, total)
