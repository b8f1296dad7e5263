"""The box decomposition of :mod:`mjxgrasp.kernels.boxes` in plain NumPy (one point set, CPU).

The baseline of ``mjxgrasp bench boxes``, written as one would write the algorithm in NumPy
(no JAX, no SciPy): a point set is just its (M, 3) points (no padding, no mask), the boxes
of a decomposition are a Python list and the best-first splitting is a Python loop. The
algorithm, its constants, the candidate frame grid, the support directions and the
pattern-search moves are those of :mod:`mjxgrasp.kernels.boxes` (imported from there; the
module docstring there explains them), in float32:

* :func:`min_volume_box`: support subset, candidate frames (identity, principal axes, grid),
  pattern search on SO(3) from the ``N_STARTS`` best candidates (all starts refined together,
  18 moves each per iteration), the best one polished over all points where the subset was
  searched, extents over all points, canonical frame.
* :func:`decompose`: best cut along the box axes by prefix / suffix extents of the sorted
  projections, children's minimum-volume boxes, splits made best-first while the gain
  (volumes grown by ``resolution``) is at least ``gain`` and fewer than ``max_boxes`` boxes exist.

One difference: a set of at most ``2 * N_SUPPORT_DIRS`` points is searched whole here (as the
kernel's docstring says), where the kernel decides on the padded array length, so it searches
the support subset of a small part of a large point set and may settle on a slightly looser
frame there. Results agree with the kernel's to float rounding where both search the same
points (the same box count, volumes within a fraction of a percent), not bit for bit, and
to within about 1.5% of an object's total box volume in ``mjxgrasp bench boxes``.

Lengths are in the points' unit (metres); rotations (3, 3) have the box axes as columns.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..kernels.boxes import (
    _GRID,
    _MOVES,
    _SUPPORT_DIRS,
    DEFAULT_GAIN,
    DEFAULT_MAX_BOXES,
    DEFAULT_MIN_POINTS,
    DEFAULT_RESOLUTION,
    EPS_REL,
    N_POLISH,
    N_REFINE,
    N_STARTS,
    N_SUPPORT_DIRS,
    POLISH_STEP,
    STEP0,
)

__all__ = ["Box", "min_volume_box", "decompose"]

F32 = np.float32


class Box(NamedTuple):
    """One oriented box: ``centre`` (3,), ``rotation`` (3, 3) (columns = axes, sorted by
    decreasing half-extent) and ``half_extents`` (3,), float32 metres."""

    centre: np.ndarray
    rotation: np.ndarray
    half_extents: np.ndarray


# ----------------------------------------------------------------------------- minimum-volume box

def _rotvec_to_mat(w: np.ndarray) -> np.ndarray:
    """Rodrigues: (..., 3) rotation vectors (rad) to (..., 3, 3) matrices."""
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    k = w / np.maximum(theta[..., 0], F32(1e-12))
    kx = np.zeros(w.shape[:-1] + (3, 3), F32)
    kx[..., 0, 1], kx[..., 0, 2], kx[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    kx[..., 1, 0], kx[..., 2, 0], kx[..., 2, 1] = k[..., 2], -k[..., 1], k[..., 0]
    return np.eye(3, dtype=F32) + np.sin(theta) * kx + (1 - np.cos(theta)) * (kx @ kx)


def _bounds(points: np.ndarray, rotations: np.ndarray):
    """Lowest and highest local coordinates (..., 3) of (M, 3) points in (..., 3, 3) frames."""
    local = np.swapaxes(rotations, -1, -2) @ points.T                      # (..., 3, M)
    return local.min(axis=-1), local.max(axis=-1)


def _objective(points: np.ndarray, rotations: np.ndarray, eps) -> np.ndarray:
    """Regularised volumes ``prod(extent + eps)`` (...,) of the points' boxes in (..., 3, 3) frames."""
    lo, hi = _bounds(points, rotations)
    return np.prod(hi - lo + eps, axis=-1)


def _principal_axes(points: np.ndarray) -> np.ndarray:
    """(3, 3) right-handed eigenvectors (columns) of the points' covariance."""
    d = points - points.mean(axis=0)
    _, vecs = np.linalg.eigh(d.T @ d / F32(len(points)))
    if np.linalg.det(vecs) < 0:
        vecs[:, 0] *= -1
    return vecs


def _support_subset(points: np.ndarray) -> np.ndarray:
    """The points extreme along the fixed support directions, both ways (all points of small sets)."""
    if len(points) <= 2 * N_SUPPORT_DIRS:
        return points
    proj = points @ _SUPPORT_DIRS.T                                        # (M, D)
    return points[np.unique(np.concatenate([proj.argmax(axis=0), proj.argmin(axis=0)]))]


def _refine(points: np.ndarray, rotations: np.ndarray, eps, iterations: int = N_REFINE, step0: float = STEP0):
    """Pattern search on SO(3) from each of (S, 3, 3) ``rotations``: (rotations, objectives (S,))."""
    rot = rotations.copy()
    f = _objective(points, rot, eps)
    h = np.full(len(rot), step0, F32)
    for _ in range(iterations):
        cand = rot[:, None] @ _rotvec_to_mat(h[:, None, None] * _MOVES)    # (S, 18, 3, 3)
        fc = _objective(points, cand, eps)                                 # (S, 18)
        k = fc.argmin(axis=1)
        best = fc[np.arange(len(rot)), k]
        better = best < f
        rot[better] = cand[better, k[better]]
        f = np.minimum(f, best)
        h = np.where(better, h, F32(0.5) * h)
    return rot, f


def _orthonormal(rotation: np.ndarray) -> np.ndarray:
    """The rotation nearest (3, 3) ``rotation`` (SVD), right-handed."""
    u, _, vt = np.linalg.svd(rotation)
    r = u @ vt
    r[:, 2] *= np.sign(np.linalg.det(r))
    return r


def _canonical(rotation: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> Box:
    """The box of local bounds ``lo``, ``hi`` (3,) in ``rotation``, axes sorted and signed canonically."""
    half = F32(0.5) * (hi - lo)
    centre = rotation @ (F32(0.5) * (hi + lo))
    order = np.argsort(-half, kind="stable")
    rot = rotation[:, order]
    big = rot[np.abs(rot).argmax(axis=0), np.arange(3)]
    rot = rot * np.where(big < 0, F32(-1), F32(1))
    rot[:, 2] = np.cross(rot[:, 0], rot[:, 1])
    return Box(centre, rot, half[order])


def _mvbb(points: np.ndarray, eps) -> Box:
    """Minimum-volume box of (M, 3) points (M >= 1) with the volume regularisation ``eps`` (metres)."""
    sub = _support_subset(points)
    cands = np.concatenate([np.eye(3, dtype=F32)[None], _principal_axes(points)[None], _GRID])
    f = _objective(sub, cands, eps)
    starts = np.argsort(f, kind="stable")[:N_STARTS]
    rots, fs = _refine(sub, cands[starts], eps)
    rot = rots[fs.argmin()]
    if len(sub) < len(points):                                             # the subset was searched: polish
        rot = _refine(points, rot[None], eps, N_POLISH, POLISH_STEP)[0][0]
    rot = _orthonormal(rot)
    return _canonical(rot, *_bounds(points, rot))


def _diagonal(points: np.ndarray) -> np.floating:
    """Length of the points' axis-aligned bounding-box diagonal (metres)."""
    return np.linalg.norm(points.max(axis=0) - points.min(axis=0))


def min_volume_box(points) -> Box:
    """Minimum-volume oriented box of a point set (:func:`mjxgrasp.kernels.boxes.min_volume_box`).

    Args:
      points: (M, 3) metres, M >= 1.

    Returns:
      :class:`Box` (``centre`` (3,), ``rotation`` (3, 3), ``half_extents`` (3,), float32)
      containing every point.
    """
    points = np.asarray(points, F32)
    shift = points.mean(axis=0)
    box = _mvbb(points - shift, F32(EPS_REL) * _diagonal(points))
    return box._replace(centre=box.centre + shift)


# ----------------------------------------------------------------------------- decomposition

class _Split(NamedTuple):
    """The best split of one box: ``gain`` (-inf where no cut is allowed), the index arrays of
    the two sides' points and their boxes (None where no cut is allowed)."""

    gain: float
    members: tuple[np.ndarray, np.ndarray] | None
    boxes: tuple[Box, Box] | None


def _best_cut(local: np.ndarray, min_points: int, grow):
    """Best cut of (M, 3) box-frame points (M >= 2) orthogonal to a box axis, by the summed volumes
    (grown by ``grow``) of the two sides' box-frame boxes: (axis, position, total), the first axis
    with the least total; total inf where no cut leaves ``min_points`` distinct-coordinate points a side."""
    n = len(local)
    left = np.arange(1, n)                                                 # points left of cut k
    best = (0, 0.0, np.inf)
    for a in range(3):
        q = local[np.argsort(local[:, a], kind="stable")]
        lo_l, hi_l = np.minimum.accumulate(q), np.maximum.accumulate(q)
        lo_r, hi_r = np.minimum.accumulate(q[::-1])[::-1], np.maximum.accumulate(q[::-1])[::-1]
        total = (np.prod(hi_l[:-1] - lo_l[:-1] + grow, axis=1) + np.prod(hi_r[1:] - lo_r[1:] + grow, axis=1))
        ok = (left >= min_points) & (n - left >= min_points) & (q[1:, a] > q[:-1, a])
        total = np.where(ok, total, np.inf)
        k = int(total.argmin())
        if total[k] < best[2]:
            best = (a, F32(0.5) * (q[k, a] + q[k + 1, a]), total[k])
    return best


def _grown_volume(box: Box, grow) -> np.floating:
    """Volume of ``box`` grown by ``grow`` (metres) along every axis."""
    return np.prod(F32(2) * box.half_extents + grow)


def _split(points: np.ndarray, members: np.ndarray, box: Box, min_points: int, eps, grow) -> _Split:
    """Best split of the box of ``points[members]`` (``points`` (M, 3) centred, ``members`` (K,) int)."""
    if len(members) < max(2, 2 * min_points):
        return _Split(-np.inf, None, None)
    local = (points[members] - box.centre) @ box.rotation
    axis, position, total = _best_cut(local, min_points, grow)
    if not np.isfinite(total):
        return _Split(-np.inf, None, None)
    side = local[:, axis] > position
    parts = (members[~side], members[side])
    kids = tuple(_mvbb(points[m], eps) for m in parts)
    gain = 1 - (_grown_volume(kids[0], grow) + _grown_volume(kids[1], grow)) / max(_grown_volume(box, grow), 1e-30)
    return _Split(float(gain), parts, kids)


def decompose(points, gain: float = DEFAULT_GAIN, min_points: int = DEFAULT_MIN_POINTS,
              resolution: float = DEFAULT_RESOLUTION, max_boxes: int = DEFAULT_MAX_BOXES):
    """Minimum-volume bounding-box decomposition of one point set (:func:`mjxgrasp.kernels.boxes.decompose`).

    Args:
      points: (M, 3) metres, M >= 2.
      gain: least relative volume gain ``1 - (V1 + V2) / V`` for a split to be made.
      min_points: least number of points on each side of a cut.
      resolution: length (metres) added to every extent in the cut search and the gain.
      max_boxes: most boxes.

    Returns:
      list of ``(centre (3,), rotation (3, 3), half_extents (3,), member_indices (K,) int)``
      in the kernel's box order (a split box keeps its slot for its first side, the second
      side is appended).
    """
    points = np.asarray(points, F32)
    shift = points.mean(axis=0)
    p = points - shift
    grow = F32(resolution)
    eps = max(F32(EPS_REL) * _diagonal(p), grow)                           # the fits minimise grown volumes too
    members = [np.arange(len(p))]
    boxes = [_mvbb(p, eps)]
    splits = [_split(p, members[0], boxes[0], min_points, eps, grow)]
    while len(boxes) < max_boxes:
        b = int(np.argmax([s.gain for s in splits]))
        if splits[b].gain < gain:
            break
        (members[b], second), (boxes[b], box2) = splits[b].members, splits[b].boxes
        members.append(second)
        boxes.append(box2)
        splits[b] = _split(p, members[b], boxes[b], min_points, eps, grow)
        splits.append(_split(p, second, box2, min_points, eps, grow))
    return [(box.centre + shift, box.rotation, box.half_extents, m) for box, m in zip(boxes, members)]
