"""The suction heuristic of :mod:`mjxgrasp.kernels.suction` in plain NumPy (one image, CPU).

A line-by-line re-implementation of :func:`mjxgrasp.kernels.suction.suction_image` with
NumPy only (no SciPy, no JAX): the baseline of ``mjxgrasp bench suction`` and an
independent cross-check of the JAX kernels (``tests/test_numpy_baseline.py``). The
formulas are documented in the module docstring of :mod:`mjxgrasp.kernels.suction`;
every helper here mirrors the JAX function of the same name, in float32 and with the
same order of operations where it matters, so quality and score maps agree to float
rounding (a few pixels may differ where a cosine or a quality lands exactly on a
threshold).

Conventions as in :mod:`mjxgrasp.kernels.depth`: depth (H, W) float32 metres, missing =
0 / NaN / inf / negative; intrinsics (4,) ``(fx, fy, cx, cy)`` pixels; camera frame x
right, y down, z forward; pixel (u, v) = (column, row) with integer pixel centres.

Ties are broken as ``jax.lax.top_k`` breaks them (equal scores: lower flat index first).
"""

from __future__ import annotations

import numpy as np

from ..kernels.suction import (
    CANDIDATE_OBSERVED_FRACTION,
    CENTRING_SCALE_PX,
    CENTRING_WEIGHT,
    DISTANCE_GRID_CELLS,
    RIM_OBSERVED_FRACTION,
)

__all__ = [
    "suction_image_numpy",
    "inpaint",
    "box_mean",
    "normals_from_depth",
    "quality_map",
    "distance_to_outside",
    "score_map",
    "local_maxima",
    "footprint_normals",
    "ray_check",
    "prune_by_distance",
]

F32 = np.float32
SMOOTHING_ITERATIONS = 32       # kernels.depth.inpaint default
N_RIM, N_MARCH, N_COLUMN = 16, 9, 8          # kernels.suction.ray_check defaults
N_RINGS, N_ANGLES = 3, 16                    # kernels.suction.footprint_normal defaults


# ----------------------------------------------------------------------------- depth

def observed_mask(depth: np.ndarray) -> np.ndarray:
    """(H, W) bool: True where ``depth`` holds a finite, positive measurement."""
    return np.isfinite(depth) & (depth > 0)


def _block_sum2(x: np.ndarray) -> np.ndarray:
    """Sum over 2x2 blocks of (H, W), zero-padding odd sizes: (ceil(H/2), ceil(W/2))."""
    h, w = x.shape
    x = np.pad(x, ((0, h % 2), (0, w % 2)))
    return x.reshape(x.shape[0] // 2, 2, x.shape[1] // 2, 2).sum(axis=(1, 3), dtype=F32)


def _push_pull(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Fill zero-weight pixels of (H, W) ``values`` from a pyramid of 2x2 weighted means."""
    h, w = values.shape
    if h == 1 and w == 1:
        return values
    sums = _block_sum2(values * weights)
    wsum = _block_sum2(weights)
    with np.errstate(invalid="ignore", divide="ignore"):
        coarse = np.where(wsum > 0, sums / np.maximum(wsum, F32(1e-12)), F32(0.0)).astype(F32)
    coarse = _push_pull(coarse, np.minimum(wsum, F32(1.0)))
    up = np.repeat(np.repeat(coarse, 2, axis=0), 2, axis=1)[:h, :w]
    return np.where(weights > 0, values, up)


def inpaint(depth: np.ndarray, smoothing_iterations: int = SMOOTHING_ITERATIONS) -> np.ndarray:
    """Push-pull fill of missing depth, then Jacobi sweeps of the 4-neighbour Laplace equation.

    Args:
      depth: (H, W) metres, missing = 0 / NaN / inf / negative.
      smoothing_iterations: Jacobi sweeps over the hole pixels (observed ones held fixed).

    Returns:
      (H, W) float32 metres, holes filled.
    """
    depth = np.asarray(depth, F32)
    known = observed_mask(depth)
    clean = np.where(known, depth, F32(0.0)).astype(F32)
    z = _push_pull(clean, known.astype(F32))
    for _ in range(smoothing_iterations):
        p = np.pad(z, 1, mode="edge")
        mean4 = F32(0.25) * (p[:-2, 1:-1] + p[2:, 1:-1] + p[1:-1, :-2] + p[1:-1, 2:])
        z = np.where(known, clean, mean4)
    return z


def _window_sum_1d(x: np.ndarray, radius: int, axis: int, weights=None) -> np.ndarray:
    """Sum of ``x`` over 2*radius+1 samples along ``axis`` (edge-padded), optionally weighted."""
    pad = [(0, 0)] * x.ndim
    pad[axis] = (radius, radius)
    p = np.pad(x, pad, mode="edge")
    n = x.shape[axis]
    total = np.zeros_like(x)
    for i in range(2 * radius + 1):
        w = F32(1.0 if weights is None else weights[i])
        window = [slice(None)] * x.ndim
        window[axis] = slice(i, i + n)
        total += w * p[tuple(window)]
    return total


def box_mean(x: np.ndarray, size: int) -> np.ndarray:
    """Mean of an (H, W) float32 array over a ``size`` x ``size`` window (odd, edge-padded)."""
    r = size // 2
    return _window_sum_1d(_window_sum_1d(x, r, 0), r, 1) / F32(size * size)


def _pixel_grid(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float32 column (u) and row (v) coordinates of the pixel centres."""
    v, u = np.meshgrid(np.arange(height, dtype=F32), np.arange(width, dtype=F32), indexing="ij")
    return u, v


def normals_from_depth(depth: np.ndarray, intrinsics: np.ndarray, window: int = 7):
    """Unit normals (facing the camera) from a least-squares plane fit over ``window`` pixels.

    Args:
      depth: (H, W) float32 filled depth, metres.
      intrinsics: (4,) float32 ``(fx, fy, cx, cy)``.
      window: odd patch side.

    Returns:
      ``(normals, points)``: (H, W, 3) unit normals and (H, W, 3) points of the smoothed
      surface (camera frame, metres).
    """
    fx, fy, cx, cy = (F32(x) for x in intrinsics)
    r = window // 2
    offsets = [float(i) for i in range(-r, r + 1)]
    norm = F32(sum(i * i for i in offsets) * window)
    z = box_mean(depth, window)
    zu = _window_sum_1d(_window_sum_1d(depth, r, 1, offsets), r, 0) / norm
    zv = _window_sum_1d(_window_sum_1d(depth, r, 0, offsets), r, 1) / norm
    u, v = _pixel_grid(*depth.shape)
    ru, rv = (u - cx) / fx, (v - cy) / fy
    du = np.stack([z / fx + ru * zu, rv * zu, zu], axis=-1)
    dv = np.stack([ru * zv, z / fy + rv * zv, zv], axis=-1)
    n = np.cross(du, dv)
    points = np.stack([ru * z, rv * z, z], axis=-1)
    n = np.where(np.sum(n * points, axis=-1, keepdims=True) > 0, -n, n)
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), F32(1e-12))
    return n.astype(F32), points.astype(F32)


def _project(points: np.ndarray, intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(..., 3) camera-frame points -> ((..., 2) pixel (u, v), (...,) depth z)."""
    fx, fy, cx, cy = (F32(x) for x in intrinsics)
    z = points[..., 2]
    safe = np.where(np.abs(z) > F32(1e-9), z, F32(1e-9))
    uv = np.stack([fx * points[..., 0] / safe + cx, fy * points[..., 1] / safe + cy], axis=-1)
    return uv, z


# ----------------------------------------------------------------------------- quality and score

def _padded_shifts(x: np.ndarray, r: int, fill):
    """``shifted(dv, du)[v, u] = x[v + dv, u + du]`` (leading two axes), ``fill`` outside."""
    h, w = x.shape[:2]
    p = np.pad(x, [(r, r), (r, r)] + [(0, 0)] * (x.ndim - 2), constant_values=fill)
    return lambda dv, du: p[r + dv:r + dv + h, r + du:r + du + w]


def quality_map(normals: np.ndarray, observed: np.ndarray, c: float, A: int, T: int) -> np.ndarray:
    """Iterated normal-consistency quality ``Q = q_T``.

    Args:
      normals: (H, W, 3) unit normals; observed: (H, W) bool; c: cosine threshold;
      A: odd neighbourhood side; T: iterations >= 0.

    Returns:
      (H, W) float32 in [0, 1].
    """
    r = A // 2
    c = F32(c)
    obs = observed.astype(F32)
    offsets = [(dv, du) for dv in range(-r, r + 1) for du in range(-r, r + 1)]
    planes = [np.ascontiguousarray(normals[..., i]) for i in range(3)]
    planes_at = [_padded_shifts(x, r, 0.0) for x in planes]
    obs_at = _padded_shifts(obs, r, 0.0)
    consistent = [((planes[0] * planes_at[0](dv, du) + planes[1] * planes_at[1](dv, du)
                    + planes[2] * planes_at[2](dv, du)) >= c).astype(F32) for dv, du in offsets]
    n_observed = sum(obs_at(dv, du) for dv, du in offsets)
    denom = np.maximum(n_observed, F32(1.0))
    q = obs
    for _ in range(T):
        q_at = _padded_shifts(q, r, 0.0)
        acc = np.zeros_like(q)
        for s, (dv, du) in zip(consistent, offsets):
            acc += s * q_at(dv, du)
        q = obs * acc / denom
    return q.astype(F32)


def _distance_1d(outside: np.ndarray) -> np.ndarray:
    """Distance (cells) along axis 0 to the nearest True of (N, M) ``outside``; large if none."""
    n = outside.shape[0]
    idx = np.arange(n, dtype=F32)[:, None] * np.ones(outside.shape, F32)
    big = F32(4 * sum(outside.shape))
    before = np.maximum.accumulate(np.where(outside, idx, -big), axis=0)
    after = np.minimum.accumulate(np.where(outside, idx, 2 * big)[::-1], axis=0)[::-1]
    return np.minimum(idx - before, after - idx)


def _linear_resize_weights(n_in: int, n_out: int) -> np.ndarray:
    """(n_in, n_out) float32 weights of ``jax.image.resize(..., 'linear')`` along one axis.

    Half-pixel centres: output ``o`` samples input coordinate ``(o + 0.5) / scale - 0.5``
    with a triangle kernel; weights are normalised over the input samples that exist, so
    the border is clamped (as ``jax._src.image.scale.compute_weight_mat`` without antialias
    scaling, which only applies when downsampling).
    """
    if n_in == n_out:
        return np.eye(n_in, dtype=F32)
    scale = n_out / n_in
    inv_scale = F32(1.0 / scale)
    kernel_scale = F32(max(1.0 / scale, 1.0))
    sample_f = (np.arange(n_out, dtype=F32) + F32(0.5)) * inv_scale - F32(0.0) - F32(0.5)
    x = np.abs(sample_f[None, :] - np.arange(n_in, dtype=F32)[:, None]) / kernel_scale
    weights = np.maximum(F32(0.0), F32(1.0) - x)
    total = weights.sum(axis=0, keepdims=True)
    weights = np.where(np.abs(total) > F32(1000.0 * np.finfo(np.float32).eps),
                       weights / np.where(total != 0, total, F32(1.0)), F32(0.0))
    in_range = (sample_f >= -0.5) & (sample_f <= n_in - 0.5)
    return np.where(in_range[None, :], weights, F32(0.0)).astype(F32)


def distance_to_outside(inside: np.ndarray) -> np.ndarray:
    """Distance (pixels) to the nearest outside pixel on a coarse grid, bilinearly upsampled.

    The grid is coarsened by the smallest integer factor ``f`` giving at most
    ``DISTANCE_GRID_CELLS`` cells a side (a cell is inside only if all its pixels are);
    exact separable Euclidean distance transform there, times ``f``, upsampled like
    ``jax.image.resize(..., 'linear')``. The image border does not count as outside.

    Args:
      inside: (H, W) bool.

    Returns:
      (H, W) float32 pixels, 0 outside.
    """
    h, w = inside.shape
    f = max(1, -(-max(h, w) // DISTANCE_GRID_CELLS))
    hc, wc = -(-h // f), -(-w // f)
    padded = np.pad(inside, ((0, hc * f - h), (0, wc * f - w)), constant_values=True)
    cells = padded.reshape(hc, f, wc, f).all(axis=(1, 3))
    g = _distance_1d(~cells)                                            # (hc, wc), along rows
    x = np.arange(wc, dtype=F32)
    d2 = np.min((x[None, :, None] - x[None, None, :]) ** 2 + g[:, None, :] ** 2, axis=-1)
    d = np.sqrt(d2) * F32(f)
    up = _linear_resize_weights(hc, hc * f).T @ d @ _linear_resize_weights(wc, wc * f)
    return np.where(inside, up[:h, :w], F32(0.0)).astype(F32)


def score_map(quality: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """``S = (1 - eps) Q + eps D / (D + D0)`` with ``D`` the distance to the outside of ``inside``."""
    d = distance_to_outside(inside)
    return (F32(1.0 - CENTRING_WEIGHT) * quality
            + F32(CENTRING_WEIGHT) * d / (d + F32(CENTRING_SCALE_PX))).astype(np.float32)


def centring_region(quality, floor, observed, density, mask) -> np.ndarray:
    """Allowed pixels with ``Q >= floor`` plus isolated dropouts (mask ignored where missing)."""
    dropout = ~observed & (density >= F32(RIM_OBSERVED_FRACTION))
    return ((quality >= F32(floor)) | dropout) & (mask | ~observed)


def local_maxima(score: np.ndarray, size: int) -> np.ndarray:
    """(H, W) bool: pixels equal to the maximum of ``score`` over a ``size`` x ``size`` window."""
    r = size // 2
    at = _padded_shifts(score, r, -np.inf)
    peak = score.copy()
    for dv in range(-r, r + 1):
        for du in range(-r, r + 1):
            np.maximum(peak, at(dv, du), out=peak)
    return score >= peak


# ----------------------------------------------------------------------------- candidates

def _tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) unit normals -> two (K, 3) unit vectors spanning each tangent plane."""
    helper = np.where((np.abs(n[:, 0]) < 0.9)[:, None], np.array([1.0, 0.0, 0.0], F32),
                      np.array([0.0, 1.0, 0.0], F32))
    e1 = np.cross(n, helper)
    with np.errstate(invalid="ignore", divide="ignore"):
        e1 = e1 / np.linalg.norm(e1, axis=-1, keepdims=True)
    return e1, np.cross(n, e1)


def _ring(n: np.ndarray, count: int) -> np.ndarray:
    """(K, count, 3) unit vectors evenly around each tangent plane of (K, 3) ``n``."""
    e1, e2 = _tangent_basis(n)
    theta = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False).astype(F32)
    return np.cos(theta)[None, :, None] * e1[:, None, :] + np.sin(theta)[None, :, None] * e2[:, None, :]


def _round_pixels(uv: np.ndarray, h: int, w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(..., 2) pixel coordinates -> nearest (row, col) int indices clipped to the image, in-image mask."""
    col = np.round(np.clip(uv[..., 0], -2.0, w + 1.0))      # clip first: no int overflow
    row = np.round(np.clip(uv[..., 1], -2.0, h + 1.0))
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    return (np.clip(row, 0, h - 1).astype(np.int64), np.clip(col, 0, w - 1).astype(np.int64), inside)


def footprint_normals(points: np.ndarray, normals: np.ndarray, surface: np.ndarray, intrinsics,
                      radius: float) -> np.ndarray:
    """Normals of planes fitted (PCA) to the surface under each cup footprint.

    Args:
      points, normals: (K, 3) candidate points and per-pixel normals, camera frame.
      surface: (H, W) smoothed depth, metres; intrinsics: (4,); radius: metres.

    Returns:
      (K, 3) float32 unit normals facing the camera (the input normal where the fit is degenerate).
    """
    fx, fy, cx, cy = (F32(x) for x in intrinsics)
    k = points.shape[0]
    radii = F32(radius) * np.arange(1, N_RINGS + 1, dtype=F32) / F32(N_RINGS)
    disk = (radii[None, :, None, None] * _ring(normals, N_ANGLES)[:, None]).reshape(k, -1, 3)
    samples = points[:, None, :] + np.concatenate([np.zeros((k, 1, 3), F32), disk], axis=1)
    uv, _ = _project(samples, intrinsics)                                  # (K, S, 2)
    row, col, _ = _round_pixels(uv, *surface.shape)
    z = surface[row, col]
    colf, rowf = col.astype(F32), row.astype(F32)
    pts = np.stack([(colf - cx) * z / fx, (rowf - cy) * z / fy, z], axis=-1)
    centred = pts - pts.mean(axis=1, keepdims=True)
    vals, vecs = np.linalg.eigh(np.einsum("ksi,ksj->kij", centred, centred))
    n = vecs[:, :, 0]
    n = np.where((np.sum(n * points, axis=-1) > 0)[:, None], -n, n)
    ok = np.all(np.isfinite(n), axis=-1) & (vals[:, 1] > 1e-12)
    return np.where(ok[:, None], n, normals).astype(F32)


def ray_check(points: np.ndarray, normals: np.ndarray, surface: np.ndarray, usable: np.ndarray,
              intrinsics, cup_radius: float, lip_tolerance: float, column_height: float) -> np.ndarray:
    """Does a cup at each point along its normal seal, with a free approach column?

    Args:
      points, normals: (K, 3) contact points and unit normals facing the camera.
      surface: (H, W) smoothed filled depth, metres; usable: (H, W) bool, pixels that may
        seal a rim; intrinsics: (4,); cup_radius, lip_tolerance, column_height: metres.

    Returns:
      (K,) bool.
    """
    h, w = surface.shape
    ring = _ring(normals, N_RIM)                                            # (K, R, 3)
    rim = points[:, None, :] + F32(cup_radius) * ring                       # (K, R, 3)
    steps = np.linspace(1.0, -1.0, N_MARCH).astype(F32) * F32(lip_tolerance)
    ray = rim[:, :, None, :] + steps[None, None, :, None] * normals[:, None, None, :]  # (K, R, M, 3)
    uv, z = _project(ray, intrinsics)
    row, col, inside = _round_pixels(uv, h, w)
    free = z < surface[row, col]                                            # (K, R, M)
    ok = usable[row, col] & inside
    seals = ok.all(axis=2) & free[:, :, 0] & ~free[:, :, -1]

    heights = np.linspace(2.0 * F32(lip_tolerance), F32(column_height), N_COLUMN).astype(F32)
    k = points.shape[0]
    radial = np.concatenate([np.zeros((k, 1, 3), F32), F32(cup_radius) * ring], axis=1)  # (K, R+1, 3)
    column = (points[:, None, None, :] + heights[None, :, None, None] * normals[:, None, None, :]
              + radial[:, None])                                            # (K, C, R+1, 3)
    uv_c, z_c = _project(column, intrinsics)
    row_c, col_c, in_view = _round_pixels(uv_c, h, w)
    column_free = (in_view & (z_c < surface[row_c, col_c]) & (z_c > 0)).all(axis=(1, 2))
    return seals.all(axis=1) & column_free


_ray_check = ray_check          # suction_image_numpy's keyword ``ray_check`` shadows the function


def prune_by_distance(positions: np.ndarray, valid: np.ndarray, min_distance: float) -> np.ndarray:
    """Greedy suppression in index order (best first): (K, 3), (K,) -> (K,) bool kept."""
    dist = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=-1)
    keep = np.zeros_like(valid)
    for i in np.flatnonzero(valid):
        keep[i] = not np.any(keep[:i] & (dist[i, :i] < F32(min_distance)))
    return keep


def _top_k_indices(values: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` largest of 1-D ``values``, best first, ties -> lower index (``lax.top_k``)."""
    finite = np.flatnonzero(values > -np.inf)
    order = finite[np.argsort(-values[finite], kind="stable")][:k]
    if order.size < k:
        rest = np.flatnonzero(~(values > -np.inf))[:k - order.size]
        order = np.concatenate([order, rest])
    return order


# ----------------------------------------------------------------------------- whole image

def suction_image_numpy(depth, intrinsics, mask, *, c: float = 0.9, floor: float = 0.5,
                        cup_radius: float = 0.01, lip_tolerance: float = 0.003,
                        column_height: float = 0.1, A: int = 5, T: int = 5, normal_window: int = 7,
                        max_candidates: int = 256, top_k: int = 32, ray_check: bool = True,
                        prune: bool = True) -> dict:
    """The whole suction heuristic on one depth image (NumPy twin of ``kernels.suction.suction_image``).

    Args:
      depth: (H, W) metres; 0 / NaN / inf / negative = missing.
      intrinsics: (4,) ``(fx, fy, cx, cy)`` pixels.
      mask: (H, W) bool, pixels allowed to hold a grasp.
      c, floor, cup_radius, lip_tolerance, column_height, A, T, normal_window,
        max_candidates, top_k: as in :func:`mjxgrasp.kernels.suction.suction_image`
        (``cup_radius``, ``lip_tolerance``, ``column_height`` in metres).
      ray_check: reject candidates whose cup does not seal or whose approach is blocked.
      prune: drop candidates closer than one cup diameter to a better one.

    Returns:
      dict of NumPy arrays, ``K = top_k`` rows, valid rows first, best first:
      ``position`` (K, 3) float32 metres, ``normal`` (K, 3) unit normals facing the
      camera, ``score`` (K,) float32 (-inf where invalid), ``quality`` (K,) float32,
      ``uv`` (K, 2) float32 pixel (column, row), ``valid`` (K,) bool, ``quality_map``
      (H, W) float32 ``Q``, ``score_map`` (H, W) float32 ``S``.
    """
    depth = np.asarray(depth, F32)
    intrinsics = np.asarray(intrinsics, F32)
    mask = np.asarray(mask)
    if depth.ndim != 2:
        raise ValueError(f"depth: expected an (H, W) array, got shape {depth.shape}")
    if intrinsics.shape != (4,):
        raise ValueError(f"intrinsics: expected shape (4,) (fx, fy, cx, cy), got {intrinsics.shape}")
    if mask.shape != depth.shape or mask.dtype != bool:
        raise ValueError(f"mask: expected a bool array of shape {depth.shape}, got {mask.dtype} {mask.shape}")
    if not top_k <= max_candidates <= depth.size:
        raise ValueError(f"max_candidates: expected top_k ({top_k}) <= max_candidates <= H*W ({depth.size}), "
                         f"got {max_candidates}")
    h, w = depth.shape

    observed = observed_mask(depth)
    filled = inpaint(depth)
    normals, points = normals_from_depth(filled, intrinsics, normal_window)
    q = quality_map(normals, observed, c, A, T)
    density = box_mean(observed.astype(F32), A)
    s = score_map(q, centring_region(q, floor, observed, density, mask))
    eligible = (mask & observed & (density >= CANDIDATE_OBSERVED_FRACTION) & (q >= F32(floor))
                & local_maxima(s, A))
    flat = np.where(eligible, s, -np.inf).astype(F32).reshape(-1)
    idx = _top_k_indices(flat, max_candidates)
    top_score = flat[idx]
    valid = np.isfinite(top_score)
    row, col = idx // w, idx % w
    surface = points[..., 2]
    pos = points[row, col]
    nrm = footprint_normals(pos, normals[row, col], surface, intrinsics, cup_radius)

    if ray_check:
        usable = density >= RIM_OBSERVED_FRACTION
        valid = valid & _ray_check(pos, nrm, surface, usable, intrinsics, cup_radius, lip_tolerance,
                                   column_height)
    if prune:
        valid = prune_by_distance(pos, valid, 2.0 * cup_radius)

    ranked = np.where(valid, top_score, -np.inf).astype(F32)
    order = _top_k_indices(ranked, top_k)
    best = ranked[order]
    return {
        "position": pos[order], "normal": nrm[order], "score": best, "quality": q[row, col][order],
        "uv": np.stack([col, row], axis=-1)[order].astype(F32), "valid": np.isfinite(best),
        "quality_map": q, "score_map": s,
    }

