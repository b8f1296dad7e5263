"""Minimum-volume oriented boxes of point sets and their recursive decomposition (seed 000).

Pure JAX, fixed shapes, float32 with full-precision matrix products (also on GPUs, where
JAX's default would be TF32): a point set is ``points`` (N, 3) with a ``mask`` (N,) bool
(False on padding); :func:`decompose` returns ``max_boxes`` padded boxes. Batch over
objects with ``jax.vmap`` (:func:`decompose_batch`). Lengths are in the points' unit
(metres); box frames are rotation matrices whose columns are the box axes, sorted by
decreasing half-extent, right-handed, each of the first two with its largest-magnitude
component positive (a canonical frame: the same box always comes out the same way).

**Minimum-volume box** (:func:`min_volume_box`). The exact minimum-volume box of a
point set (O'Rourke's algorithm) is cubic in the hull size and branchy; this is a
search over rotations that is exact for the extents of the frame it picks:

1. *Support subset*: the points extreme along each of ``N_SUPPORT_DIRS`` fixed directions
   (a Fibonacci sphere, ~6 degrees apart) and along their opposites. A box frame's
   extents over the subset are lower bounds of those over all points, within ~0.5% for
   curved surfaces (exact for polytope vertices whose normal cone holds a direction). Point
   arrays (padding included: the choice is static) of at most ``2 * N_SUPPORT_DIRS`` rows
   are used whole.
2. *Candidate frames*: the identity, the principal axes of the points (PCA) and a grid of
   ``N_GRID_UP`` "up" directions on a Fibonacci hemisphere times ``N_GRID_SPIN`` spins in
   [0, pi/2) about each.
3. *Refinement*: the ``N_STARTS`` best candidates are refined by a pattern search on
   SO(3): moves ``R @ exp(h w)`` along the 18 directions ``w`` (the 3 axes and 6 face
   diagonals, both signs), keeping the best improving move and halving ``h`` (from
   ``STEP0`` radians) when none improves, for ``N_REFINE`` iterations; the best start wins.
4. *Polish*: the best refined frame is searched again over **all** points (``N_POLISH``
   iterations from ``POLISH_STEP`` radians): the subset's extents are only lower bounds,
   and on random clouds of 1,500-10,000 points the subset's best frame alone gave boxes up
   to 6% above trimesh's ``oriented_bounds`` (3-4 of 30 sets above 2%); polished, at most
   0.5% above it (over 40 sets each of Gaussian and uniform clouds).
5. The frame's extents over **all** points give the box: every point is inside it, so its
   volume is never below the true minimum (nor the hull's volume).

The search minimises ``prod(2 h_i + eps)`` with ``eps = EPS_REL`` x the points' bounding
diagonal, so a flat (coplanar) set gets its minimum-area rectangle with a zero
half-extent along the plane's normal (a *flat box*), and a collinear one a segment.

**Decomposition** (:func:`decompose`), after Huebner, Ruthotto and Kragic, "Minimum
Volume Bounding Box Decomposition for Shape Approximation in Robot Grasping" (ICRA 2008,
the seed's reference [1]): starting from the minimum-volume box of all points, a box is
split by a plane orthogonal to one of its axes. Cut positions are searched along each
axis between every pair of consecutive point projections (sorted; prefix and suffix
minima / maxima give the two sides' boxes in the parent frame for all cuts at once), and
the cut that minimises the summed volume of the two sides' parent-frame boxes is taken;
both sides then get their own minimum-volume boxes. With ``V`` the parent's and ``V1``,
``V2`` the children's (regularised) volumes, the split's gain is ``1 - (V1 + V2) / V``.
Splits are made best-first (the box whose split gains most, over all current boxes)
while the best gain is at least ``gain`` and fewer than ``max_boxes`` boxes exist; a cut
must leave at least ``min_points`` points on each side.

Volumes in the cut search and the gain are those of the boxes grown by ``resolution``
along every axis, ``prod(2 h_i + resolution)``: the point cloud's noise or sampling
resolution. Without it a thin, noisy patch (a box top seen by one depth camera) is
"almost flat", and splitting it into slivers that each follow the noise looks like a large
relative gain; with it, parts thinner than the resolution count as that thick. The boxes'
frames are fitted with the same growth (the search minimises ``prod(2 h_i + resolution)``;
the extents stay the tight ones over the points): two visible faces of a box seen by one
camera are two flat boxes, where tight fits, for which a frame diagonal to both faces ties with
the aligned one, cut them into 5-6 strips.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .precision import full_precision

__all__ = ["Box", "Decomposition", "min_volume_box", "decompose", "decompose_batch", "box_volume",
           "DEFAULT_GAIN", "DEFAULT_MIN_POINTS", "DEFAULT_MAX_BOXES", "DEFAULT_RESOLUTION"]

#: Fixed directions whose extreme points (both ways) form the support subset.
N_SUPPORT_DIRS = 512
#: Grid of candidate frames: up directions on a hemisphere x spins about each.
N_GRID_UP, N_GRID_SPIN = 64, 8
#: Candidate frames refined by the pattern search, its iterations and first step (rad).
N_STARTS, N_REFINE, STEP0 = 6, 40, 0.15
#: The polish of the best frame over all points: iterations and first step (rad).
N_POLISH, POLISH_STEP = 16, 0.03
#: Volume regularisation relative to the bounding diagonal (flat sets keep a defined area).
EPS_REL = 1e-5
#: Defaults of :func:`decompose`: least relative volume gain of a split, least points on each
#: side of a cut, most boxes per point set, resolution (metres: depth noise of ~1 mm, x3).
DEFAULT_GAIN, DEFAULT_MIN_POINTS, DEFAULT_MAX_BOXES, DEFAULT_RESOLUTION = 0.1, 32, 8, 0.003


class Box(NamedTuple):
    """One oriented box: ``centre`` (3,), ``rotation`` (3, 3) (columns = axes) and
    ``half_extents`` (3,) (>= 0, decreasing)."""

    centre: jax.Array
    rotation: jax.Array
    half_extents: jax.Array


class Decomposition(NamedTuple):
    """``max_boxes`` padded boxes (leading axis) and the points' box index ``membership`` (N,)
    (-1 on padding points); ``valid`` (max_boxes,) marks the boxes that exist (the first
    ``count``)."""

    boxes: Box
    membership: jax.Array
    valid: jax.Array
    count: jax.Array


def _fibonacci(n: int, hemisphere: bool = False) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere (z >= 0 only for ``hemisphere``)."""
    i = np.arange(n) + 0.5
    z = 1.0 - i / n if hemisphere else 1.0 - 2.0 * i / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _frame_grid() -> np.ndarray:
    """(N_GRID_UP * N_GRID_SPIN, 3, 3) rotations: each up direction as z, spun about it."""
    frames = []
    for up in _fibonacci(N_GRID_UP, hemisphere=True):
        ref = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = ref - (ref @ up) * up
        x /= np.linalg.norm(x)
        y = np.cross(up, x)
        for a in np.arange(N_GRID_SPIN) * (0.5 * np.pi / N_GRID_SPIN):
            c, s = np.cos(a), np.sin(a)
            frames.append(np.stack([c * x + s * y, -s * x + c * y, up], axis=1))
    return np.asarray(frames, np.float32)


_SUPPORT_DIRS = _fibonacci(N_SUPPORT_DIRS).astype(np.float32)
_GRID = _frame_grid()
_MOVES = np.concatenate([np.eye(3), [[1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1], [0, 1, 1], [0, 1, -1]]])
_MOVES = (_MOVES / np.linalg.norm(_MOVES, axis=1, keepdims=True))
_MOVES = np.concatenate([_MOVES, -_MOVES]).astype(np.float32)          # (18, 3)


def _rotvec_to_mat(w: jax.Array) -> jax.Array:
    """Rodrigues: (..., 3) rotation vectors (rad) to (..., 3, 3) matrices."""
    theta = jnp.linalg.norm(w, axis=-1)[..., None, None]
    k = w / jnp.maximum(theta[..., 0], 1e-12)
    kx = jnp.zeros(w.shape[:-1] + (3, 3), w.dtype)
    kx = kx.at[..., 0, 1].set(-k[..., 2]).at[..., 0, 2].set(k[..., 1]).at[..., 1, 0].set(k[..., 2])
    kx = kx.at[..., 1, 2].set(-k[..., 0]).at[..., 2, 0].set(-k[..., 1]).at[..., 2, 1].set(k[..., 0])
    return jnp.eye(3, dtype=w.dtype) + jnp.sin(theta) * kx + (1.0 - jnp.cos(theta)) * (kx @ kx)


def _bounds(points: jax.Array, mask: jax.Array, rotation: jax.Array):
    """Lowest and highest local coordinates (3,) of the masked points in the frame ``rotation``."""
    local = points @ rotation
    lo = jnp.min(jnp.where(mask[:, None], local, jnp.inf), axis=0)
    hi = jnp.max(jnp.where(mask[:, None], local, -jnp.inf), axis=0)
    return lo, hi


def _objective(points, rotation, eps):
    """Regularised volume of the frame ``rotation`` over ``points`` (all of them count)."""
    local = points @ rotation
    return jnp.prod(jnp.max(local, axis=0) - jnp.min(local, axis=0) + eps)


def _principal_axes(points, mask):
    d = jnp.where(mask[:, None], points - _masked_mean(points, mask), 0.0)
    _, vecs = jnp.linalg.eigh(d.T @ d / jnp.maximum(jnp.sum(mask), 1))
    return vecs.at[:, 0].multiply(jnp.sign(jnp.linalg.det(vecs)) + (jnp.linalg.det(vecs) == 0))


def _counted(points, mask):
    """``points`` with the padding replaced by a counted point (no later step needs the mask)."""
    return jnp.where(mask[:, None], points, points[jnp.argmax(mask)])


def _support_subset(points, mask):
    """Points extreme along the fixed directions, or all (:func:`_counted`) points of small arrays."""
    if points.shape[0] <= 2 * N_SUPPORT_DIRS:
        return _counted(points, mask)
    proj = jnp.asarray(_SUPPORT_DIRS) @ points.T                                 # (D, N)
    bias = jnp.where(mask, 0.0, jnp.inf)[None]
    idx = jnp.concatenate([jnp.argmax(proj - bias, axis=1), jnp.argmin(proj + bias, axis=1)])
    return points[idx]


def _refine(points, rotation, eps, iterations: int = N_REFINE, step0: float = STEP0):
    """Pattern search on SO(3) from ``rotation``: (rotation, objective)."""
    moves = jnp.asarray(_MOVES)

    def step(_, state):
        rot, f, h = state
        cand = rot[None] @ _rotvec_to_mat(h * moves)                            # (18, 3, 3)
        fc = jax.vmap(lambda r: _objective(points, r, eps))(cand)
        k = jnp.argmin(fc)
        better = fc[k] < f
        return jnp.where(better, cand[k], rot), jnp.minimum(fc[k], f), jnp.where(better, h, 0.5 * h)

    rot, f, _ = jax.lax.fori_loop(0, iterations, step, (rotation, _objective(points, rotation, eps),
                                                        jnp.float32(step0)))
    return rot, f


def _orthonormal(rotation):
    u, _, vt = jnp.linalg.svd(rotation)
    r = u @ vt
    return r.at[:, 2].multiply(jnp.sign(jnp.linalg.det(r)))


def _canonical(rotation, lo, hi):
    """Box with axes sorted by decreasing extent and a canonical sign per axis."""
    half = 0.5 * (hi - lo)
    centre = rotation @ (0.5 * (hi + lo))
    order = jnp.argsort(-half, stable=True)
    rot = rotation[:, order]
    big = jnp.take_along_axis(rot, jnp.argmax(jnp.abs(rot), axis=0)[None], axis=0)[0]
    rot = rot * jnp.where(big < 0, -1.0, 1.0)[None]
    rot = rot.at[:, 2].set(jnp.cross(rot[:, 0], rot[:, 1]))
    return centre, rot, half[order]


def _grown_volume(box: Box, grow):
    """Volume (...,) of (stacked) boxes grown by ``grow`` along every axis."""
    return jnp.prod(2.0 * box.half_extents + grow, axis=-1)


def box_volume(box: Box) -> jax.Array:
    """Volume of a box (or of stacked boxes): ``prod(2 * half_extents)``."""
    return _grown_volume(box, 0.0)


def _masked_mean(points, mask):
    return jnp.sum(jnp.where(mask[:, None], points, 0.0), axis=0) / jnp.maximum(jnp.sum(mask), 1)


def _centred(points, mask):
    """``(shift, points - shift, eps)``: the masked mean, the points about it (less float32
    cancellation) and the volume regularisation ``EPS_REL`` x the bounding diagonal."""
    points = jnp.asarray(points, jnp.float32)
    shift = _masked_mean(points, mask)
    lo, hi = _bounds(points, mask, jnp.eye(3, dtype=points.dtype))
    return shift, points - shift, EPS_REL * jnp.where(jnp.any(mask), jnp.linalg.norm(hi - lo), 1.0)


def _mvbb(points, mask, eps) -> Box:
    """:func:`min_volume_box` with a given regularisation ``eps`` (points already centred)."""
    sub = _support_subset(points, mask)
    cands = jnp.concatenate([jnp.eye(3, dtype=points.dtype)[None], _principal_axes(points, mask)[None],
                             jnp.asarray(_GRID)])
    f = jax.vmap(lambda r: _objective(sub, r, eps))(cands)
    _, start = jax.lax.top_k(-f, N_STARTS)
    rots, fs = jax.vmap(lambda r: _refine(sub, r, eps))(cands[start])
    rot = rots[jnp.argmin(fs)]
    if sub.shape[0] < points.shape[0]:                                      # the subset was searched
        rot, _ = _refine(_counted(points, mask), rot, eps, N_POLISH, POLISH_STEP)
    rot = _orthonormal(rot)
    lo, hi = _bounds(points, mask, rot)
    some = jnp.any(mask)
    lo, hi = jnp.where(some, lo, 0.0), jnp.where(some, hi, 0.0)
    return Box(*_canonical(rot, lo, hi))


@jax.jit
@full_precision
def min_volume_box(points: jax.Array, mask: jax.Array) -> Box:
    """Minimum-volume oriented box of the masked points (module docstring).

    Args:
      points: (N, 3) float32.
      mask: (N,) bool, the points that count (an all-False mask gives a zero box at the origin).

    Returns:
      :class:`Box` containing every masked point.
    """
    shift, p, eps = _centred(points, mask)
    box = _mvbb(p, mask, eps)
    return box._replace(centre=box.centre + shift)


class _Split(NamedTuple):
    gain: jax.Array        # () relative volume gain, -inf where no cut is allowed
    side: jax.Array        # (N,) bool, points that go to the second child
    first: Box
    second: Box


def _best_cut(points, mask, box: Box, min_points, grow):
    """Best cut of the box's points along its axes by the summed parent-frame child volumes:
    (axis, position in the box frame, total), total = inf where no cut is allowed."""
    local = (points - box.centre) @ box.rotation                                   # (N, 3)
    n = jnp.sum(mask)
    idx = jnp.arange(points.shape[0] - 1)
    left_count, right_count = idx + 1, n - idx - 1

    def along(a):
        order = jnp.argsort(jnp.where(mask, local[:, a], jnp.inf))
        q, m = local[order], mask[order][:, None]
        lo_l = jax.lax.cummin(jnp.where(m, q, jnp.inf), axis=0)
        hi_l = jax.lax.cummax(jnp.where(m, q, -jnp.inf), axis=0)
        lo_r = jax.lax.cummin(jnp.where(m, q, jnp.inf), axis=0, reverse=True)
        hi_r = jax.lax.cummax(jnp.where(m, q, -jnp.inf), axis=0, reverse=True)
        ok = ((left_count >= min_points) & (right_count >= min_points) & m[1:, 0]
              & (q[1:, a] > q[:-1, a]))
        total = jnp.prod(hi_l[:-1] - lo_l[:-1] + grow, axis=1) + jnp.prod(hi_r[1:] - lo_r[1:] + grow, axis=1)
        total = jnp.where(ok, total, jnp.inf)
        k = jnp.argmin(total)
        return total[k], 0.5 * (q[k, a] + q[k + 1, a])

    totals, positions = jax.vmap(along)(jnp.arange(3))
    axis = jnp.argmin(totals)
    return axis, positions[axis], totals[axis], local


def _split(points, mask, box: Box, min_points, eps, grow) -> _Split:
    axis, position, total, local = _best_cut(points, mask, box, min_points, grow)
    side = mask & (local[:, axis] > position)
    first, second = (_mvbb(points, m, eps) for m in (mask & ~side, side))
    gain = 1.0 - (_grown_volume(first, grow) + _grown_volume(second, grow)) / jnp.maximum(_grown_volume(box, grow), 1e-30)
    return _Split(jnp.where(jnp.isfinite(total), gain, -jnp.inf), side, first, second)


def _stack(boxes: Box, i, box: Box) -> Box:
    return Box(*(a.at[i].set(b) for a, b in zip(boxes, box)))


@partial(jax.jit, static_argnames=("max_boxes",))
@full_precision
def decompose(points: jax.Array, mask: jax.Array, gain=DEFAULT_GAIN, min_points=DEFAULT_MIN_POINTS,
              resolution=DEFAULT_RESOLUTION, max_boxes: int = DEFAULT_MAX_BOXES) -> Decomposition:
    """Minimum-volume bounding-box decomposition of one point set (module docstring).

    Args:
      points: (N, 3) float32 (N >= 2).
      mask: (N,) bool, the points that count.
      gain: least relative volume gain ``1 - (V1 + V2) / V`` for a split to be made.
      min_points: least number of points on each side of a cut.
      resolution: length added to every extent in the cut search and the gain (>= 0).
      max_boxes: most boxes (static: the output's padded size).

    Returns:
      :class:`Decomposition`; boxes beyond ``count`` are zero boxes with ``valid`` False.
    """
    shift, p, eps = _centred(points, mask)
    eps = jnp.maximum(eps, resolution)                  # the fits minimise grown volumes too
    root = _mvbb(p, mask, eps)
    first = _split(p, mask, root, min_points, eps, resolution)
    n = p.shape[0]

    def pad(x):
        return jnp.zeros((max_boxes,) + x.shape, x.dtype).at[0].set(x)

    state = dict(boxes=Box(*(pad(x) for x in root)), label=jnp.where(mask, 0, -1).astype(jnp.int32),
                 gain=jnp.full(max_boxes, -jnp.inf).at[0].set(first.gain),
                 side=jnp.zeros((max_boxes, n), bool).at[0].set(first.side),
                 first=Box(*(pad(x) for x in first.first)), second=Box(*(pad(x) for x in first.second)),
                 count=jnp.int32(1))

    def more(s):
        return (s["count"] < max_boxes) & (jnp.max(s["gain"]) >= gain)

    def split_best(s):
        b, j = jnp.argmax(s["gain"]), s["count"]
        label = jnp.where((s["label"] == b) & s["side"][b], j, s["label"])
        kids = [Box(*(a[b] for a in s[k])) for k in ("first", "second")]
        children = Box(*(jnp.stack(x) for x in zip(*kids)))
        masks = jnp.stack([label == b, label == j])
        splits = jax.vmap(lambda m, bx: _split(p, m, bx, min_points, eps, resolution))(masks, children)
        out = dict(s, label=label, count=j + 1)
        boxes, gains, sides, f, sec = s["boxes"], s["gain"], s["side"], s["first"], s["second"]
        for k, i in enumerate((b, j)):
            boxes = _stack(boxes, i, Box(*(x[k] for x in children)))
            gains, sides = gains.at[i].set(splits.gain[k]), sides.at[i].set(splits.side[k])
            f = _stack(f, i, Box(*(x[k] for x in splits.first)))
            sec = _stack(sec, i, Box(*(x[k] for x in splits.second)))
        out.update(boxes=boxes, gain=gains, side=sides, first=f, second=sec)
        return out

    s = jax.lax.while_loop(more, split_best, state)
    valid = jnp.arange(max_boxes) < s["count"]
    boxes = s["boxes"]
    boxes = boxes._replace(centre=jnp.where(valid[:, None], boxes.centre + shift, 0.0))
    return Decomposition(boxes, s["label"], valid, s["count"])


@partial(jax.jit, static_argnames=("max_boxes",))
@full_precision
def decompose_batch(points: jax.Array, mask: jax.Array, gain=DEFAULT_GAIN, min_points=DEFAULT_MIN_POINTS,
                    resolution=DEFAULT_RESOLUTION, max_boxes: int = DEFAULT_MAX_BOXES) -> Decomposition:
    """:func:`decompose` of (B, N, 3) point sets with (B, N) masks (one vmapped call)."""
    return jax.vmap(lambda p, m: decompose(p, m, gain, min_points, resolution, max_boxes))(points, mask)
