"""Depth-image kernels: missing-pixel handling, inpainting, back-projection, normals.

Pure JAX array functions, no I/O. Conventions used throughout ``mjxgrasp.kernels``:

* ``depth``: (H, W) float32, metres along the optical axis (z); a pixel is *missing*
  when its value is 0, negative, NaN or infinite.
* ``intrinsics``: (4,) float32 ``(fx, fy, cx, cy)`` in pixels. Pixel ``(u, v)`` =
  (column, row); the centre of pixel ``(u, v)`` sits at integer coordinates (OpenCV).
* Camera frame: x right, y down, z forward (optical axis). Points are (..., 3) metres.

Every function works on one image; batch with ``jax.vmap``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = [
    "observed_mask",
    "inpaint",
    "box_mean",
    "pixel_grid",
    "backproject",
    "project",
    "smoothed_depth_and_gradients",
    "normal_planes",
    "planes_at",
    "normals_from_depth",
]


def observed_mask(depth: jax.Array) -> jax.Array:
    """(H, W) bool: True where ``depth`` holds a finite, positive measurement."""
    return jnp.isfinite(depth) & (depth > 0)


def _block_sum2(x: jax.Array) -> jax.Array:
    """Sum over 2x2 blocks of an (H, W) array, zero-padding odd sizes: (ceil(H/2), ceil(W/2))."""
    h, w = x.shape
    x = jnp.pad(x, ((0, h % 2), (0, w % 2)))
    return x.reshape(x.shape[0] // 2, 2, x.shape[1] // 2, 2).sum(axis=(1, 3))


def _push_pull(values: jax.Array, weights: jax.Array) -> jax.Array:
    """Fill pixels of zero weight from a pyramid of weighted block means (push-pull).

    Recursion runs at trace time over static shapes, so the result compiles to a fixed
    graph: log2(max(H, W)) levels of 2x2 pooling and nearest upsampling.
    """
    h, w = values.shape
    has = weights > 0
    if h == 1 and w == 1:
        return values
    sums = _block_sum2(values * weights)
    wsum = _block_sum2(weights)
    coarse = jnp.where(wsum > 0, sums / jnp.maximum(wsum, 1e-12), 0.0)
    coarse = _push_pull(coarse, jnp.minimum(wsum, 1.0))
    up = jnp.repeat(jnp.repeat(coarse, 2, axis=0), 2, axis=1)[:h, :w]
    return jnp.where(has, values, up)


def inpaint(depth: jax.Array, *, smoothing_iterations: int = 32) -> jax.Array:
    """Fill missing depth: push-pull pyramid fill, then harmonic smoothing of the holes.

    Chosen instead of Telea's fast-marching inpainting (used by the suction paper)
    because fast marching is a sequential priority-queue algorithm with no static-shape
    formulation; push-pull is a fixed graph of poolings that jit-compiles and vmaps.
    The pyramid gives every hole a value from its nearest surroundings at the coarsest
    scale that contains valid pixels; ``smoothing_iterations`` Jacobi sweeps of the
    4-neighbour Laplace equation (observed pixels held fixed) then remove the block
    artefacts, so small holes come out as the smooth (harmonic) interpolation of their
    border. ``tests/test_depth.py`` compares the result with OpenCV's Telea on the
    same holes.

    Args:
      depth: (H, W) float depth in metres; missing = 0 / NaN / inf / negative.
      smoothing_iterations: static number of Jacobi sweeps over the hole pixels.

    Returns:
      (H, W) float32 depth with every pixel finite and positive (if any pixel was
      observed; an all-missing image stays all zero).
    """
    depth = jnp.asarray(depth, jnp.float32)
    known = observed_mask(depth)
    clean = jnp.where(known, depth, 0.0)
    filled = _push_pull(clean, known.astype(jnp.float32))

    def sweep(_, z):
        p = jnp.pad(z, 1, mode="edge")
        mean4 = 0.25 * (p[:-2, 1:-1] + p[2:, 1:-1] + p[1:-1, :-2] + p[1:-1, 2:])
        return jnp.where(known, clean, mean4)

    return jax.lax.fori_loop(0, smoothing_iterations, sweep, filled, unroll=_sweeps_unrolled(smoothing_iterations))


def _sweeps_unrolled(n: int) -> int:
    """Unroll factor of :func:`inpaint`'s ``n`` sweeps (static): all of them on a GPU, where each
    iteration of a device loop costs a round trip of its own (~12 us on an H200: at batch 1 the
    unrolled sweeps took 0.59 ms against 0.99, the whole heuristic 0.82 ms against 1.17; same
    values), none on a CPU, where the unrolled program ran slower (BENCHMARKS.md, suction
    kernels). Read when the program is traced, on JAX's default backend."""
    return max(n, 1) if jax.default_backend() != "cpu" else 1


def _window_sum_1d(x: jax.Array, radius: int, axis: int, weights=None) -> jax.Array:
    """Sum of ``x`` over a window of 2*radius+1 along ``axis`` (edge-padded), optionally weighted."""
    pad = [(0, 0)] * x.ndim
    pad[axis] = (radius, radius)
    p = jnp.pad(x, pad, mode="edge")
    n = x.shape[axis]
    total = jnp.zeros_like(x)
    for i, offset in enumerate(range(-radius, radius + 1)):
        w = 1.0 if weights is None else weights[i]
        total = total + w * jax.lax.slice_in_dim(p, i, i + n, axis=axis)
    return total


def box_mean(x: jax.Array, size: int) -> jax.Array:
    """Mean of an (H, W) array over a ``size`` x ``size`` window (odd ``size``, edge-padded)."""
    r = size // 2
    return _window_sum_1d(_window_sum_1d(x, r, 0), r, 1) / float(size * size)


def pixel_grid(height: int, width: int) -> tuple[jax.Array, jax.Array]:
    """(H, W) float32 column (u) and row (v) coordinates of the pixel centres."""
    v, u = jnp.meshgrid(jnp.arange(height, dtype=jnp.float32),
                        jnp.arange(width, dtype=jnp.float32), indexing="ij")
    return u, v


def backproject(depth: jax.Array, intrinsics: jax.Array) -> jax.Array:
    """(H, W) depth + (4,) intrinsics -> (H, W, 3) camera-frame points in metres."""
    fx, fy, cx, cy = intrinsics
    u, v = pixel_grid(*depth.shape)
    return jnp.stack([(u - cx) * depth / fx, (v - cy) * depth / fy, depth], axis=-1)


def project(points: jax.Array, intrinsics: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(..., 3) camera-frame points -> ((..., 2) pixel (u, v), (...,) depth z in metres)."""
    fx, fy, cx, cy = intrinsics
    z = points[..., 2]
    safe = jnp.where(jnp.abs(z) > 1e-9, z, 1e-9)
    uv = jnp.stack([fx * points[..., 0] / safe + cx, fy * points[..., 1] / safe + cy], axis=-1)
    return uv, z


def smoothed_depth_and_gradients(depth: jax.Array, window: int):
    """Least-squares local plane fit of depth over a ``window`` x ``window`` pixel patch.

    Fits ``z(u + i, v + j) ~ z0 + i*dz_du + j*dz_dv`` around every pixel; with a square,
    symmetric patch the fit separates into a box mean (``z0``) and two first-derivative
    Savitzky-Golay filters. A 7x7 patch averages 49 samples, which takes 1 mm depth
    noise at 0.6 m (about 1 px = 1 mm there) down to a normal error of about 4 degrees.

    Returns:
      ``(z0, dz_du, dz_dv)``: (H, W) float32 each; metres and metres per pixel.
    """
    r = window // 2
    offsets = [float(i) for i in range(-r, r + 1)]
    norm = float(sum(i * i for i in offsets) * window)
    z0 = box_mean(depth, window)
    dz_du = _window_sum_1d(_window_sum_1d(depth, r, 1, offsets), r, 0) / norm
    dz_dv = _window_sum_1d(_window_sum_1d(depth, r, 0, offsets), r, 1) / norm
    return z0, dz_du, dz_dv


def normal_planes(depth: jax.Array, intrinsics: jax.Array, window: int = 7):
    """:func:`normals_from_depth` as planes: the same values, each component its own (H, W) array.

    The suction heuristic reads its normals and points a component at a time (neighbour dot
    products, lookups at candidate pixels); the (H, W, 3) layout interleaves them, and the
    compiled heuristic then held two transposes and two copies of whole (H, W, 3) images
    (XLA on a CPU, jax 0.10.2) that the planes do without (``BENCHMARKS.md``, suction).

    Args:
      depth: (H, W) float32 depth in metres, without holes (see :func:`inpaint`).
      intrinsics: (4,) ``(fx, fy, cx, cy)``.
      window: odd patch size of the local plane fit (static).

    Returns:
      ``(normals, points)``: each a tuple of three (H, W) float32 planes (x, y, z), camera frame;
      unit normals towards the camera and points of the smoothed surface in metres.
    """
    fx, fy, cx, cy = intrinsics
    z, zu, zv = smoothed_depth_and_gradients(depth, window)
    u, v = pixel_grid(*depth.shape)
    ru, rv = (u - cx) / fx, (v - cy) / fy
    du = (z / fx + ru * zu, rv * zu, zu)                         # dP/du
    dv = (ru * zv, z / fy + rv * zv, zv)                         # dP/dv
    n = (du[1] * dv[2] - du[2] * dv[1], du[2] * dv[0] - du[0] * dv[2], du[0] * dv[1] - du[1] * dv[0])
    points = (ru * z, rv * z, z)
    away = n[0] * points[0] + n[1] * points[1] + n[2] * points[2] > 0
    n = tuple(jnp.where(away, -c, c) for c in n)
    length = jnp.maximum(jnp.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), 1e-12)
    return tuple(c / length for c in n), points


def planes_at(planes, row: jax.Array, col: jax.Array) -> jax.Array:
    """(..., 3) vectors of three (H, W) planes (as :func:`normal_planes` gives them) at the
    pixels ``(row, col)``, integer arrays of one shape (...)."""
    return jnp.stack([p[row, col] for p in planes], axis=-1)


def normals_from_depth(depth: jax.Array, intrinsics: jax.Array, window: int = 7):
    """Unit surface normals from a filled depth image, oriented towards the camera.

    The surface is ``P(u, v) = z(u, v) * ((u - cx)/fx, (v - cy)/fy, 1)``; its normal is
    ``dP/du x dP/dv`` with the depth derivatives from :func:`smoothed_depth_and_gradients`.
    Normals are flipped so that ``n . P < 0`` (facing the camera at the origin).
    (:func:`normal_planes` gives the same as planes.)

    Args:
      depth: (H, W) float32 depth in metres, without holes (see :func:`inpaint`).
      intrinsics: (4,) ``(fx, fy, cx, cy)``.
      window: odd patch size of the local plane fit (static).

    Returns:
      ``(normals, points)``: (H, W, 3) unit normals and (H, W, 3) points of the smoothed
      surface, camera frame, metres.
    """
    normals, points = normal_planes(depth, intrinsics, window)
    return jnp.stack(normals, axis=-1), jnp.stack(points, axis=-1)
