"""GPU-only checks: the kernels give the CPU's answer on an accelerator. Skipped without a GPU."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import mjxgrasp as mg
from mjxgrasp import synthetic as sy
from mjxgrasp.kernels import suction as ks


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
    np.testing.assert_allclose(out["gpu"].quality_map, out["cpu"].quality_map, atol=1e-4)
    for b in range(len(frames)):
        assert abs(int(out["gpu"].valid[b].sum()) - int(out["cpu"].valid[b].sum())) <= 2
        np.testing.assert_allclose(out["gpu"].position[b, 0], out["cpu"].position[b, 0], atol=1e-3)
