"""Suction grasp-quality heuristic on depth images (Knak et al., ICVS 2023; seed 002).

Pure JAX, one image per call, fixed-size padded outputs; batch with :func:`suction_batch`
(``jax.vmap``). Conventions as in :mod:`mjxgrasp.kernels.depth` (metres, camera frame
x right / y down / z forward, pixel (u, v) = (column, row)).

The paper names the hyperparameters (neighbourhood ``A`` = 5x5, threshold ``c`` = 0.9,
``T`` = 5 iterations), ray-casting rejection against the cup and pruning by the cup
diameter, but not the formulas. The choices made here:

**Normals.** Missing depth is filled (:func:`~mjxgrasp.kernels.depth.inpaint`); normals
come from a least-squares plane fit over a ``normal_window`` patch (default 7x7), which
keeps the normal error of 1 mm depth noise at 0.6 m near 4 degrees.

**Quality (the heuristic).** With ``A(p)`` the ``A x A`` pixels around ``p``,
``obs`` the observed (non-missing) mask and ``n`` the unit normals::

    s(p, p') = [n(p) . n(p') >= c]                             (consistent neighbour)
    q_0(p)   = obs(p)
    q_t+1(p) = obs(p) * mean_{observed p' in A(p)} s(p, p') * q_t(p')
    Q        = q_T

``q_T(p)`` is the probability that a ``T``-step random walk with uniform steps to the
observed pixels of ``A`` starting at ``p`` only ever steps between mutually consistent
normals. The mean runs over observed neighbours only, so scattered missing pixels (a few
percent on real sensors) do not lower the quality; holes are kept away from grasps by
the candidate and rim rules below. It is 1 inside a
planar region farther than ``T * (A // 2)`` pixels from any crease, edge or hole and
decays towards them, so each iteration pushes the maxima away from edges, into the
middle of flat regions. Lowering ``c`` lets more tilted normals count as consistent, so
quality stays high closer to rounded edges and grasps move towards them (the appendix's
observation for c = 0.7). ``T = 0`` gives ``Q = obs``.

**Score and centring.** Regions wider than ``2 T (A // 2)`` pixels have a plateau of
``Q = 1``; to put the best grasp in the middle of such a face, the ranking score adds a
small centring term: ``S = (1 - eps) Q + eps D / (D + D0)``, with ``D`` the Euclidean
distance in pixels to the nearest pixel outside the caller's mask or with ``Q < floor``
(isolated missing pixels, whose ``A x A`` window is at least half observed, do not count;
exact distance transform
on a grid coarsened to at most ``160`` cells a side, bilinearly upsampled), ``eps = 0.05``,
``D0 = 16`` px. ``S`` is in [0, 1] and orders like ``Q`` except between near-equal values.

**Candidates.** Local maxima of ``S`` over an ``A x A`` window with ``Q >= floor``, inside
the caller's mask, at observed pixels whose ``A x A`` window is at least 90% observed
(so hole borders never yield grasps); the ``max_candidates`` best go on.

**Approach.** Each candidate's normal is refitted as the plane through the smoothed
surface under the cup's footprint (:func:`footprint_normal`); approach = -normal.

**Approach cone (optional).** Given a support plane's normal ``n_s`` (towards the camera)
and a largest tilt ``theta``, a candidate whose normal makes more than ``theta`` with
``n_s`` is dropped before ray casting and pruning (side grasps on container walls and on
objects' flanks, which a robot reaching from above cannot take).

**Ray-casting rejection.** The cup (radius ``r``) is placed on the candidate's point with
its axis along the normal. For each of ``n_rim`` rim points a ray is marched along
``-n`` from ``+tol`` to ``-tol`` (``tol`` = lip tolerance) against the smoothed depth
surface: the rim seals there only if the ray starts in free space and ends inside the
surface, i.e. the surface lies within ``tol`` of the rim plane. Rim samples that land
outside the image or in holes (window under 50% observed) do not seal. The approach
column (radius ``r``, from ``2 tol`` up to ``column_height`` along the normal) must be
free: every sample must lie in front of the observed surface. Out-of-view column samples
count as blocked. A candidate survives only if all rim points seal and the column is free.

**Pruning.** Greedy in score order: a candidate closer (3-D distance) than one cup
diameter to a better surviving one is dropped.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .precision import full_precision
from .depth import box_mean, inpaint, normal_planes, observed_mask, planes_at, project

__all__ = [
    "SuctionParams",
    "tangent_basis",
    "SuctionResult",
    "quality_map",
    "quality_of_planes",
    "score_map",
    "centring_region",
    "distance_to_outside",
    "local_maxima",
    "ray_check",
    "prune_by_distance",
    "suction_image",
    "suction_batch",
]

CENTRING_WEIGHT = 0.05
CENTRING_SCALE_PX = 16.0
CANDIDATE_OBSERVED_FRACTION = 0.9
RIM_OBSERVED_FRACTION = 0.5
DISTANCE_GRID_CELLS = 160


class SuctionParams(NamedTuple):
    """Traced (non-static) parameters: changing them does not recompile.

    Attributes:
      c: normal-consistency threshold on the cosine, in (0, 1].
      floor: minimum quality ``Q`` of a candidate, in [0, 1].
      cup_radius: metres.
      lip_tolerance: metres the surface may deviate from the rim plane and still seal.
      column_height: metres of free approach column required above the cup.
    """

    c: jax.Array
    floor: jax.Array
    cup_radius: jax.Array
    lip_tolerance: jax.Array
    column_height: jax.Array


class SuctionResult(NamedTuple):
    """Ranked, padded candidates of one image (``K = top_k``), camera frame.

    Attributes:
      position: (K, 3) metres, contact point of the cup centre on the surface.
      normal: (K, 3) unit surface normals facing the camera (approach = -normal).
      score: (K,) ranking score ``S`` in [0, 1]; -inf where invalid.
      quality: (K,) heuristic quality ``Q`` in [0, 1].
      uv: (K, 2) float32 pixel (column, row).
      valid: (K,) bool, True for real candidates; valid ones come first, best first.
      quality_map: (H, W) ``Q``, or a (0, 0) array when maps are not requested.
      score_map: (H, W) ``S``, or a (0, 0) array.
    """

    position: jax.Array
    normal: jax.Array
    score: jax.Array
    quality: jax.Array
    uv: jax.Array
    valid: jax.Array
    quality_map: jax.Array
    score_map: jax.Array


def _padded_shifts(x: jax.Array, r: int, fill):
    """All shifts of ``x`` by up to ``r`` pixels from one padded copy.

    Returns a function ``shifted(dv, du)`` with ``shifted(dv, du)[v, u] = x[v + dv, u + du]``
    for the leading two axes and ``fill`` outside the image.
    """
    h, w = x.shape[:2]
    p = jnp.pad(x, [(r, r), (r, r)] + [(0, 0)] * (x.ndim - 2), constant_values=fill)
    return lambda dv, du: p[r + dv:r + dv + h, r + du:r + du + w]


def quality_map(normals: jax.Array, observed: jax.Array, c, A: int, T: int) -> jax.Array:
    """Iterated normal-consistency quality ``Q = q_T`` (formula in the module docstring).

    Args:
      normals: (H, W, 3) unit normals.
      observed: (H, W) bool, measured pixels.
      c: cosine threshold in (0, 1] (traced).
      A: odd neighbourhood side (static).
      T: number of iterations >= 0 (static).

    Returns:
      (H, W) float32 in [0, 1].
    """
    return quality_of_planes(tuple(normals[..., i] for i in range(3)), observed, c, A, T)


def quality_of_planes(normals: tuple[jax.Array, jax.Array, jax.Array], observed: jax.Array, c, A: int,
                      T: int) -> jax.Array:
    """:func:`quality_map` of normals given as planes; the same values.

    Args:
      normals: three (H, W) planes (nx, ny, nz) of unit normals, as
        :func:`~mjxgrasp.kernels.depth.normal_planes` gives them.
      observed, c, A, T: as :func:`quality_map`'s.

    Returns:
      (H, W) float32 in [0, 1].
    """
    r = A // 2
    obs = observed.astype(jnp.float32)
    offsets = [(dv, du) for dv in range(-r, r + 1) for du in range(-r, r + 1)]
    planes_at = [_padded_shifts(x, r, 0.0) for x in normals]
    obs_at = _padded_shifts(obs, r, 0.0)
    # the A*A consistency flags, packed 32 to a uint32 word: 1/32 of the memory of float maps
    words = [jnp.zeros(obs.shape, jnp.uint32) for _ in range(-(-len(offsets) // 32))]
    for k, (dv, du) in enumerate(offsets):
        flag = sum(x * x_at(dv, du) for x, x_at in zip(normals, planes_at)) >= c
        words[k // 32] = words[k // 32] | (flag.astype(jnp.uint32) << (k % 32))
    n_observed = sum(obs_at(dv, du) for dv, du in offsets)

    def step(_, q):
        q_at = _padded_shifts(q, r, 0.0)
        acc = sum(jnp.where((words[k // 32] >> (k % 32)) & 1, q_at(dv, du), 0.0)
                  for k, (dv, du) in enumerate(offsets))
        return obs * acc / jnp.maximum(n_observed, 1.0)

    return jax.lax.fori_loop(0, T, step, obs)


def _distance_1d(outside: jax.Array) -> jax.Array:
    """Distance (in cells) along axis 0 to the nearest True of ``outside``; large if none."""
    n = outside.shape[0]
    idx = jnp.arange(n, dtype=jnp.float32)[:, None] * jnp.ones_like(outside, jnp.float32)
    big = float(4 * sum(outside.shape))
    before = jax.lax.cummax(jnp.where(outside, idx, -big), axis=0)
    after = jax.lax.cummin(jnp.where(outside, idx, 2 * big), axis=0, reverse=True)
    return jnp.minimum(idx - before, after - idx)


def _nearest_parabola(g: jax.Array) -> jax.Array:
    """Squared distance along axis 1 to the nearest cell of a row distance ``g`` (H, W):
    ``out[i, x] = min_x' (x - x')**2 + g[i, x']**2``, (H, W) float32.

    A rolling minimum over the offsets ``k = 1 .. W - 1`` (both directions), each step
    elementwise on (H, W); the same sums as the direct (H, W, W) minimum, so the same values.
    The direct form is one reduce over W**2 terms per row whose GPU compile takes minutes at
    batch 64 (BENCHMARKS.md, suction kernels); this loop, unrolled 8 (20 iterations: on a GPU
    each costs launches), compiled in half a second on an H100. In the score stage on a CPU,
    unrolled 1 / 8 / 32 took 2.7 / 6-8 / 45 ms an image: 8 is the GPU's choice.
    """
    w = g.shape[1]
    g2 = g * g
    far = jnp.full_like(g2, jnp.inf)
    padded = jnp.concatenate([far, g2, far], axis=1)            # (H, 3W): shifts past the ends are inf

    def offset(k, best):
        right = jax.lax.dynamic_slice_in_dim(padded, w + k, w, axis=1)
        left = jax.lax.dynamic_slice_in_dim(padded, w - k, w, axis=1)
        return jnp.minimum(best, jnp.minimum(left, right) + (k * k).astype(jnp.float32))

    return jax.lax.fori_loop(1, w, offset, g2, unroll=8)


def _upsample_linear(d: jax.Array, f: int) -> jax.Array:
    """(h, w) -> (h f, w f) bilinear upsampling by an integer factor, as
    ``jax.image.resize(d, (h f, w f), "linear")``: half-pixel centres, the border clamped.

    Static gathers and lerps (two samples per output along each axis); ``jax.image.resize``
    builds the same weights as dense matrices and compiles for seconds on a GPU.
    """
    if f == 1:
        return d
    for axis in (0, 1):
        n = d.shape[axis]
        s = np.clip((np.arange(n * f) + 0.5) / f - 0.5, 0.0, n - 1)
        lo = np.minimum(np.floor(s), max(n - 2, 0)).astype(np.int32)
        hi = np.minimum(lo + 1, n - 1)
        t = jnp.asarray((s - lo).astype(np.float32))
        t = t[:, None] if axis == 0 else t[None, :]
        d = jnp.take(d, lo, axis=axis) * (1.0 - t) + jnp.take(d, hi, axis=axis) * t
    return d


def distance_to_outside(inside: jax.Array) -> jax.Array:
    """Approximate Euclidean distance (pixels) from each inside pixel to the nearest outside one.

    Exact separable distance transform on a grid coarsened by the smallest integer factor
    ``f`` giving at most ``DISTANCE_GRID_CELLS`` cells a side (a cell is inside only if all
    its pixels are), scaled by ``f`` and bilinearly upsampled. Outside pixels get 0; the
    image border does not count as outside.

    Args:
      inside: (H, W) bool.

    Returns:
      (H, W) float32 pixels.
    """
    h, w = inside.shape
    f = max(1, -(-max(h, w) // DISTANCE_GRID_CELLS))
    hc, wc = -(-h // f), -(-w // f)
    padded = jnp.pad(inside, ((0, hc * f - h), (0, wc * f - w)), constant_values=True)
    cells = padded.reshape(hc, f, wc, f).all(axis=(1, 3))
    g = _distance_1d(~cells)                                   # (hc, wc) along rows
    d = jnp.sqrt(_nearest_parabola(g)) * f
    return jnp.where(inside, _upsample_linear(d, f)[:h, :w], 0.0)


def score_map(quality: jax.Array, inside: jax.Array) -> jax.Array:
    """Ranking score ``S = (1 - eps) Q + eps D / (D + D0)`` (module docstring); (H, W) in [0, 1].

    ``inside`` (H, W) bool is the region whose centre is favoured: ``D`` is the distance
    to its complement (see :func:`centring_region`).
    """
    d = distance_to_outside(inside)
    return (1.0 - CENTRING_WEIGHT) * quality + CENTRING_WEIGHT * d / (d + CENTRING_SCALE_PX)


def centring_region(quality: jax.Array, floor, observed: jax.Array, density: jax.Array,
                    mask: jax.Array) -> jax.Array:
    """Pixels that count as inside for the centring distance: (H, W) bool.

    Allowed pixels (``mask``) with ``Q >= floor``, plus isolated missing pixels (window at
    least half observed) so that scattered sensor dropouts do not pull centres around;
    the mask is not trusted at missing pixels.
    """
    dropout = ~observed & (density >= RIM_OBSERVED_FRACTION)
    return ((quality >= floor) | dropout) & (mask | ~observed)


def local_maxima(score: jax.Array, size: int) -> jax.Array:
    """(H, W) bool: pixels equal to the maximum of ``score`` over a ``size`` x ``size`` window."""
    peak = jax.lax.reduce_window(score, -jnp.inf, jax.lax.max, (size, size), (1, 1), "SAME")
    return score >= peak


def tangent_basis(n: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Two unit vectors (3,) spanning the plane orthogonal to the unit vector ``n`` (3,): the
    frame of the cup's rim wherever one is laid out (heuristic, seal rays, seal model)."""
    helper = jnp.where(jnp.abs(n[0]) < 0.9, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0]))
    e1 = jnp.cross(n, helper)
    e1 = e1 / jnp.linalg.norm(e1)
    return e1, jnp.cross(n, e1)


def _lookup(surface: jax.Array, usable: jax.Array, uv: jax.Array):
    """Nearest-pixel depth lookup: (..., 2) pixel coordinates -> (depth, usable) (...,)."""
    h, w = surface.shape
    col = jnp.round(uv[..., 0]).astype(jnp.int32)
    row = jnp.round(uv[..., 1]).astype(jnp.int32)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    col, row = jnp.clip(col, 0, w - 1), jnp.clip(row, 0, h - 1)
    return surface[row, col], usable[row, col] & inside


def ray_check(point, normal, surface, usable, intrinsics, params: SuctionParams,
              n_rim: int = 16, n_march: int = 9, n_column: int = 8) -> jax.Array:
    """Does a cup placed at ``point`` along ``normal`` seal, with a free approach column?

    Args:
      point: (3,) candidate contact point, camera frame, metres.
      normal: (3,) unit normal facing the camera.
      surface: (H, W) smoothed, filled depth in metres (the surface rays are cast against).
      usable: (H, W) bool, pixels whose depth may seal a rim (observed neighbourhood).
      intrinsics: (4,) ``(fx, fy, cx, cy)``.
      params: traced :class:`SuctionParams`.
      n_rim, n_march, n_column: static sample counts (rim points, steps per rim ray,
        heights in the approach column).

    Returns:
      () bool.
    """
    e1, e2 = tangent_basis(normal)
    theta = jnp.linspace(0.0, 2.0 * jnp.pi, n_rim, endpoint=False)
    ring = jnp.cos(theta)[:, None] * e1 + jnp.sin(theta)[:, None] * e2          # (R, 3)
    rim = point + params.cup_radius * ring                                      # (R, 3)

    steps = jnp.linspace(1.0, -1.0, n_march) * params.lip_tolerance             # (M,)
    ray = rim[:, None, :] + steps[None, :, None] * normal                       # (R, M, 3)
    uv, z = project(ray, intrinsics)
    depth, ok = _lookup(surface, usable, uv)
    free = z < depth                                                            # (R, M)
    seals = ok.all(axis=1) & free[:, 0] & ~free[:, -1]

    heights = jnp.linspace(2.0 * params.lip_tolerance, params.column_height, n_column)
    radial = jnp.concatenate([jnp.zeros((1, 3)), params.cup_radius * ring], axis=0)  # (R+1, 3)
    column = point + heights[:, None, None] * normal + radial[None]             # (C, R+1, 3)
    uv_c, z_c = project(column, intrinsics)
    depth_c, in_view = _lookup(surface, jnp.ones_like(usable), uv_c)
    column_free = (in_view & (z_c < depth_c) & (z_c > 0)).all()
    return seals.all() & column_free


def footprint_normal(point, normal, surface, intrinsics, radius, n_rings: int = 3,
                     n_angles: int = 16) -> jax.Array:
    """Normal of the plane fitted to the surface under a cup footprint of ``radius``.

    Samples ``n_rings`` rings of ``n_angles`` points (plus the centre) on the disk in
    the tangent plane of ``normal``, looks up the smoothed depth ``surface`` at their
    pixels, back-projects and fits a plane by PCA. Averaging over the whole footprint
    makes the approach direction far less sensitive to depth noise than a per-pixel
    normal. Falls back to ``normal`` where the fit is degenerate.

    Args:
      point, normal: (3,) camera frame; surface: (H, W) metres; intrinsics: (4,);
      radius: metres (traced).

    Returns:
      (3,) unit normal facing the camera.
    """
    fx, fy, cx, cy = intrinsics
    e1, e2 = tangent_basis(normal)
    theta = jnp.linspace(0.0, 2.0 * jnp.pi, n_angles, endpoint=False)
    radii = radius * jnp.arange(1, n_rings + 1) / n_rings
    disk = (radii[:, None, None] * (jnp.cos(theta)[:, None] * e1 + jnp.sin(theta)[:, None] * e2)).reshape(-1, 3)
    samples = point + jnp.concatenate([jnp.zeros((1, 3)), disk], axis=0)
    uv, _ = project(samples, intrinsics)
    h, w = surface.shape
    col = jnp.clip(jnp.round(uv[:, 0]), 0, w - 1)
    row = jnp.clip(jnp.round(uv[:, 1]), 0, h - 1)
    z = surface[row.astype(jnp.int32), col.astype(jnp.int32)]
    pts = jnp.stack([(col - cx) * z / fx, (row - cy) * z / fy, z], axis=-1)
    centred = pts - pts.mean(axis=0)
    vals, vecs = jnp.linalg.eigh(centred.T @ centred)
    n = vecs[:, 0]
    n = jnp.where(jnp.dot(n, point) > 0, -n, n)
    ok = jnp.all(jnp.isfinite(n)) & (vals[1] > 1e-12)
    return jnp.where(ok, n, normal)


#: Row length of :func:`top_k_exact`'s first stage by JAX backend (None: one ``jax.lax.top_k``), and
#: for backends not named. On an H200 (the whole heuristic, 640x480, BENCHMARKS.md) rows of 2,048
#: took batch 64 from 4,882-4,914 to 5,295 images/s and batch 256 from 5,743-5,756 to 5,821, batch 1
#: from 0.75-0.78 to 0.84 ms; on a CPU the two stages were 8-10x slower than one.
TOP_K_ROW = {"cpu": None}
TOP_K_ROW_DEFAULT = 2048


def top_k_exact(x: jax.Array, k: int) -> tuple[jax.Array, jax.Array]:
    """``jax.lax.top_k(x, k)`` of a long (N,) ``x``: the same values and indices (ties to the lower
    index), in two stages where :data:`TOP_K_ROW` gives a row length R: the top ``k`` of each row
    of R elements (the last padded with -inf), then the top ``k`` of those. The rows' winners,
    concatenated in row order, hold equal values in index order, and ``jax.lax.top_k`` puts the
    lower index first among equals, so the result is the one-stage result. On a GPU the
    one-stage top 256 of an image's 307,200 pixels is a sort of all of them; on a CPU it is the
    faster form and is used. ``x``: (N,) float32; returns ((k,) values, (k,) int32 indices).
    """
    row = TOP_K_ROW.get(jax.default_backend(), TOP_K_ROW_DEFAULT)
    n = x.shape[0]
    if row is None or k > row or n <= 2 * row:
        return jax.lax.top_k(x, k)
    rows = -(-n // row)
    padded = jnp.pad(x, (0, rows * row - n), constant_values=-jnp.inf)
    values, idx = jax.lax.top_k(padded.reshape(rows, row), k)
    idx = idx + (jnp.arange(rows, dtype=idx.dtype) * row)[:, None]
    best, pick = jax.lax.top_k(values.reshape(-1), k)
    return best, idx.reshape(-1)[pick]


def prune_by_distance(positions: jax.Array, valid: jax.Array, min_distance) -> jax.Array:
    """Greedy suppression in index order (best first): (K, 3), (K,) -> (K,) bool kept.

    Candidate ``i`` is kept iff it is valid and no kept candidate ``j < i`` lies closer than
    ``min_distance``. That recursion has exactly one solution, the greedy one; it is found
    as the fixed point of applying the rule to all candidates at once (``keep_i <- valid_i
    and no kept earlier neighbour``), which reaches it after as many rounds as the longest
    chain of suppressions (a handful, instead of K sequential steps; at most K).
    """
    k = positions.shape[0]
    dist = jnp.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=-1)
    blocks = (jnp.arange(k)[None, :] < jnp.arange(k)[:, None]) & (dist < min_distance) & valid[None, :]

    def rule(keep):
        return valid & ~jnp.any(blocks & keep[None, :], axis=1)

    def changing(state):
        keep, previous, rounds = state
        return jnp.any(keep != previous) & (rounds < k)

    def step(state):
        keep, _, rounds = state
        return rule(keep), keep, rounds + 1

    first = rule(valid)
    keep, _, _ = jax.lax.while_loop(changing, step, (rule(first), first, jnp.int32(1)))
    return keep


def suction_image(depth: jax.Array, intrinsics: jax.Array, mask: jax.Array, params: SuctionParams,
                  cone: jax.Array | None = None, *, A: int = 5, T: int = 5, normal_window: int = 7,
                  max_candidates: int = 256, top_k: int = 32, ray_check_enabled: bool = True,
                  prune: bool = True, with_maps: bool = False) -> SuctionResult:
    """The whole suction heuristic on one depth image.

    Args:
      depth: (H, W) float32 metres; 0 / NaN = missing.
      intrinsics: (4,) float32 ``(fx, fy, cx, cy)``.
      mask: (H, W) bool, pixels allowed to hold a grasp (e.g. object pixels).
      params: traced :class:`SuctionParams`.
      cone: optional (4,) float32 approach cone ``(n_s, cos(theta))``: the support's unit
        normal (camera frame, towards the camera) and the cosine of the largest tilt of a
        candidate's normal from it (module docstring); None: no cone.
      A, T, normal_window, max_candidates, top_k, ray_check_enabled, prune, with_maps:
        static (each combination compiles once per image shape).

    Returns:
      :class:`SuctionResult` with ``top_k`` rows.
    """
    h, w = depth.shape
    depth = jnp.asarray(depth, jnp.float32)
    stage = jax.named_scope                          # stage names in profiles (bench suction --profile)
    with stage("inpaint"):
        observed = observed_mask(depth)
        filled = inpaint(depth)
    with stage("normals"):
        normals, points = normal_planes(filled, intrinsics, normal_window)      # (H, W) planes x, y, z
    with stage("quality"):
        q = quality_of_planes(normals, observed, params.c, A, T)
    with stage("density"):
        density = box_mean(observed.astype(jnp.float32), A)
    with stage("score"):
        s = score_map(q, centring_region(q, params.floor, observed, density, mask))
    with stage("candidates"):
        eligible = (mask & observed & (density >= CANDIDATE_OBSERVED_FRACTION) & (q >= params.floor)
                    & local_maxima(s, A))
        flat = jnp.where(eligible, s, -jnp.inf).reshape(-1)
        flat = jnp.pad(flat, (0, max(0, max_candidates - h * w)), constant_values=-jnp.inf)  # tiny images
        top_score, idx = top_k_exact(flat, max_candidates)
        idx = jnp.minimum(idx, h * w - 1)
        valid = jnp.isfinite(top_score)
        row, col = idx // w, idx % w
        pos, surface = planes_at(points, row, col), points[2]
    with stage("footprint"):
        nrm = jax.vmap(footprint_normal, in_axes=(0, 0, None, None, None))(
            pos, planes_at(normals, row, col), surface, intrinsics, params.cup_radius)

    if cone is not None:
        valid = valid & (nrm @ cone[:3] >= cone[3])
    if ray_check_enabled:
        with stage("ray_check"):
            usable = density >= RIM_OBSERVED_FRACTION
            ok = jax.vmap(ray_check, in_axes=(0, 0, None, None, None, None))(
                pos, nrm, surface, usable, intrinsics, params)
        valid = valid & ok
    if prune:
        with stage("prune"):
            valid = prune_by_distance(pos, valid, 2.0 * params.cup_radius)

    ranked = jnp.where(valid, top_score, -jnp.inf)
    best, order = jax.lax.top_k(ranked, top_k)
    empty = jnp.zeros((0, 0), jnp.float32)
    return SuctionResult(
        position=pos[order], normal=nrm[order], score=best, quality=q[row, col][order],
        uv=jnp.stack([col, row], axis=-1)[order].astype(jnp.float32), valid=jnp.isfinite(best),
        quality_map=q if with_maps else empty, score_map=s if with_maps else empty)


STATIC_ARGS = ("A", "T", "normal_window", "max_candidates", "top_k", "ray_check_enabled",
               "prune", "with_maps")


@functools.partial(jax.jit, static_argnames=STATIC_ARGS)
@full_precision
def suction_batch(depth: jax.Array, intrinsics: jax.Array, mask: jax.Array, params: SuctionParams,
                  cones: jax.Array | None = None, *, A: int = 5, T: int = 5, normal_window: int = 7,
                  max_candidates: int = 256, top_k: int = 32, ray_check_enabled: bool = True,
                  prune: bool = True, with_maps: bool = False) -> SuctionResult:
    """:func:`suction_image` vmapped over a batch: (B, H, W), (B, 4), (B, H, W) [, (B, 4) cones]
    -> (B, ...) results.

    ``params`` is shared by the batch; the keywords are static, as in :func:`suction_image`.
    Matrix products run at full float32 precision, on GPUs too (:func:`~.precision.full_precision`).
    """
    single = functools.partial(
        suction_image, A=A, T=T, normal_window=normal_window, max_candidates=max_candidates,
        top_k=top_k, ray_check_enabled=ray_check_enabled, prune=prune, with_maps=with_maps)
    if cones is None:
        return jax.vmap(single, in_axes=(0, 0, 0, None))(depth, intrinsics, mask, params)
    return jax.vmap(single, in_axes=(0, 0, 0, None, 0))(depth, intrinsics, mask, params, cones)
