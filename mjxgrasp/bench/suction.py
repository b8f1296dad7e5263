"""Speed of the suction heuristic: JAX kernels against the plain NumPy baseline (``mjxgrasp bench suction``).

Builds a batch of depth images of the packaged-food tray (:func:`mjxgrasp.world.synthetic.packaged_food_depth_scene`,
1 mm noise and 1% missing pixels, a different noise seed per image), then measures the median
wall time per image of

* the JAX kernels (:func:`mjxgrasp.kernels.suction.suction_batch`, compiled before timing, inputs
  already on the device, ``with_maps=False``, ``jax.block_until_ready``) at each batch size, and at
  batch 1 also without the ray check;
* the NumPy baseline (:func:`mjxgrasp.bench.numpy_suction.suction_image_numpy`), one image at a time.

With ``profile`` (``--profile DIR``), :data:`PROFILED_CALLS` more calls of each JAX configuration
run after its timing inside ``jax.profiler.trace`` (with a Perfetto trace), one folder per
configuration (``DIR/batch64``, ``DIR/batch1-no-ray``): open ``perfetto_trace.json.gz`` in
ui.perfetto.dev or the folder in TensorBoard / XProf. The heuristic's stages are named scopes
(``inpaint``, ``normals``, ``quality``, ``density``, ``score``, ``candidates``, ``footprint``,
``ray_check``, ``prune``), so a kernel's op name tells its stage. The timed calls are never traced.

Needs only numpy and jax (no mujoco, no rerun).
"""

from __future__ import annotations

import json
import os
from importlib import resources
from pathlib import Path
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..grippers import SuctionCup
from ..kernels import suction as ks
from ..world.synthetic import add_noise, load_primitives, overhead_camera, render
from . import common
from .common import Column, cpu_label, device_name, median_seconds, ratio_cell, timed_first_call
from .numpy_suction import suction_image_numpy

__all__ = ["scene_batch", "run", "format_table"]

DEFAULT_REPEATS = {"jax_small": 10, "jax_large": 3, "numpy": 3}   # batch <= 4 counts as small
QUICK_SHRINK = 4                                                   # quick mode: images 4x smaller a side
PROFILED_CALLS = 3


def scene_batch(n: int, width: int = 640, height: int = 480, seed: int = 0):
    """``n`` noisy depth images of the packaged-food tray at ``width`` x ``height`` pixels.

    The camera keeps the scene's field of view (focal length scaled with the width).

    Returns:
      ``(depth, intrinsics, mask)``: (n, H, W) float32 metres, (n, 4) float32, (n, H, W) bool
      (object pixels, the tray excluded).
    """
    spec = json.loads(resources.files("mjxgrasp.scenes").joinpath("packaged_food_depth.json").read_text())
    _, prims = load_primitives(spec)
    cam = spec["camera"]
    camera = overhead_camera(cam["height"], width, height, cam["f"] * width / cam["width_px"])
    clean, seg = render(camera, prims)
    frames = [add_noise(clean, 0.001, 0.01, seed + i) for i in range(n)]
    depth = np.stack([f.depth for f in frames]).astype(np.float32)
    intrinsics = np.stack([f.camera.intrinsics for f in frames]).astype(np.float32)
    mask = np.broadcast_to(seg >= 0, depth.shape).copy()
    return depth, intrinsics, mask


COLUMNS = (
    Column("backend", 8, "<", lambda r: r["backend"]),
    Column("device", 22, "<", lambda r: r["device"][:22]),
    Column("batch", 5, ">", lambda r: str(r["batch"])),
    Column("ray", 5, ">", lambda r: str(r["ray_check"])),
    Column("ms/image", 10, ">", lambda r: f"{r['ms_per_image']:.2f}"),
    Column("images/s", 10, ">", lambda r: f"{r['images_per_s']:.1f}"),
    Column("vs numpy", 9, ">", lambda r: ratio_cell(r["speedup_vs_numpy"])),
    Column("first s", 7, ">", lambda r: f"{r['compile_s']:.1f}" if r["backend"] == "jax" else "-"),
)


def format_table(rows: Sequence[dict]) -> str:
    """The rows of :func:`run` as a fixed-width text table."""
    return common.format_table(rows, COLUMNS)


def run(batch_sizes: Sequence[int] = (1, 64), repeats: int | None = None, width: int = 640, height: int = 480,
        ray_check: bool = True, out: Callable[[str], object] | None = print, quick: bool = False,
        profile: str | os.PathLike | None = None) -> list[dict]:
    """Benchmark the suction heuristic; prints a table through ``out`` and returns its rows.

    Args:
      batch_sizes: JAX batch sizes to time (each compiles once, outside the timing).
      repeats: timed calls per configuration (median reported); ``None`` picks 10 for JAX
        batches up to 4, 3 for larger ones and 3 for NumPy (about a minute in all for the
        defaults on a 2-core CPU).
      width, height: image size in pixels.
      ray_check: whether the main JAX rows and the NumPy row run the ray-casting check (a
        JAX batch-1 row without it is added when True).
      out: a ``print``-like function for progress and the table, or None for silence.
      quick: smoke-test mode: one timed call each and images 4x smaller a side.
      profile: None, or a folder for a profiler trace of each JAX configuration (module docstring).

    Returns:
      One dict per configuration: ``backend`` ("jax" / "numpy"), ``device``, ``batch``,
      ``ray_check``, ``ms_per_image``, ``images_per_s``, ``speedup_vs_numpy`` (NumPy time
      per image over this one's), ``repeats``, ``compile_s`` (JAX; 0 for NumPy), ``width``,
      ``height``.
    """
    say = out if out is not None else (lambda *_: None)
    batch_sizes = [int(b) for b in batch_sizes]
    if not batch_sizes or min(batch_sizes) < 1:
        raise ValueError(f"batch_sizes: expected positive integers, got {batch_sizes!r}")
    if repeats is not None and (isinstance(repeats, bool) or int(repeats) != repeats or repeats < 1):
        raise ValueError(f"repeats: expected an integer >= 1 or None, got {repeats!r}")
    if quick:
        width, height = max(16, width // QUICK_SHRINK), max(16, height // QUICK_SHRINK)

    def reps(kind: str) -> int:
        return 1 if quick else int(repeats) if repeats is not None else DEFAULT_REPEATS[kind]

    cup = SuctionCup()
    depth, intrinsics, mask = scene_batch(max(batch_sizes), width, height)
    params = ks.SuctionParams(c=jnp.float32(0.9), floor=jnp.float32(0.5), cup_radius=jnp.float32(cup.radius),
                              lip_tolerance=jnp.float32(cup.lip_tolerance),
                              column_height=jnp.float32(cup.column_height))
    device = device_name()
    say(f"suction benchmark: {width}x{height} packaged-food depth, jax {jax.__version__} on {device}, "
        f"{os.cpu_count()} CPU cores")

    rows = []

    # NumPy baseline: one image at a time.
    n_reps = reps("numpy")
    np_call = lambda: suction_image_numpy(depth[0], intrinsics[0], mask[0], cup_radius=cup.radius,  # noqa: E731
                                          lip_tolerance=cup.lip_tolerance, column_height=cup.column_height,
                                          ray_check=ray_check)
    np_s = median_seconds(np_call, n_reps)
    rows.append(dict(backend="numpy", device=cpu_label(), batch=1, ray_check=bool(ray_check),
                     ms_per_image=1e3 * np_s, images_per_s=1.0 / np_s, speedup_vs_numpy=1.0, repeats=n_reps,
                     compile_s=0.0, width=width, height=height))
    say(f"  numpy  batch 1: {1e3 * np_s:.1f} ms/image")

    configs = [(b, bool(ray_check)) for b in batch_sizes]
    if ray_check and 1 in batch_sizes:
        configs.insert(configs.index((1, True)) + 1, (1, False))
    for b, rc in configs:
        args = (jnp.asarray(depth[:b]), jnp.asarray(intrinsics[:b]), jnp.asarray(mask[:b]))
        jax.block_until_ready(args)
        call = lambda: jax.block_until_ready(  # noqa: E731
            ks.suction_batch(*args, params, ray_check_enabled=rc, with_maps=False))
        compile_s = timed_first_call(call)
        n_reps = reps("jax_small" if b <= 4 else "jax_large")
        per_image = median_seconds(call, n_reps) / b
        rows.append(dict(backend="jax", device=device, batch=b, ray_check=rc, ms_per_image=1e3 * per_image,
                         images_per_s=1.0 / per_image, speedup_vs_numpy=np_s / per_image, repeats=n_reps,
                         compile_s=compile_s, width=width, height=height))
        say(f"  jax    batch {b} ray_check={rc}: {1e3 * per_image:.2f} ms/image (first call {compile_s:.1f} s)")
        if profile is not None:
            trace = Path(profile) / f"batch{b}{'' if rc else '-no-ray'}"
            with jax.profiler.trace(str(trace), create_perfetto_trace=True):
                for _ in range(PROFILED_CALLS):
                    call()
            say(f"         profile of {PROFILED_CALLS} calls: {trace}")

    say(format_table(rows))
    return rows


if __name__ == "__main__":
    run()
