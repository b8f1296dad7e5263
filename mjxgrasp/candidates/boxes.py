"""Box decompositions of object point clouds (records around :mod:`mjxgrasp.kernels.boxes`).

:func:`decompose_boxes` approximates each object's points by a few oriented boxes (the
minimum-volume bounding-box decomposition of seed 000; algorithm and defaults in
:mod:`mjxgrasp.kernels.boxes`), all objects in one vmapped call. Points come from a depth
frame (:func:`object_points`: the pixels of each segment, back-projected) or are sampled
from a mesh surface (``trimesh.sample.sample_surface``).

Degenerate point sets: fewer than 4 finite points, non-finite coordinates, all points
identical or a set larger than an object can be (more than
:data:`mjxgrasp.units.MAX_EXTENT` = 2 m across: points in millimetres) raise a ValueError
naming the object; coplanar points give a **flat box** (zero
half-extent along the plane's normal, the plane's minimum-area rectangle) and collinear
ones a segment (two zero half-extents). Boxes never hold NaN.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .._checks import fail, int_at_least
from ..camera import DepthFrame, transform_points
from ..kernels import boxes as kb
from ..units import check_extent
from .support import support_plane_array

__all__ = ["BoxSet", "decompose_boxes", "object_points", "extrude_to_support"]

#: Point sets are padded to a power of two of at least this many points (few compiles).
_MIN_PAD = 256
#: Most objects per vmapped call (more run as several calls of this size: bounded memory).
OBJECT_CHUNK = 16


@dataclass(frozen=True)
class BoxSet:
    """Boxes of O objects, ``B`` padded slots each, with the points they were fitted to.

    Attributes:
      centres: (O, B, 3) float32 box centres (metres, in ``frame``).
      rotations: (O, B, 3, 3) float32 box frames, columns = box axes, sorted by decreasing
        half-extent, right-handed.
      half_extents: (O, B, 3) float32 half sizes along the columns (metres, >= 0).
      valid: (O, B) bool, False on padding slots (the valid boxes of an object come first).
      points: (O, N, 3) float32 the objects' points (padded with zeros).
      membership: (O, N) int32 box index of each point, -1 on padding points.
      frame: "world" or "camera".
      labels: (O,) int32 the objects' ids (e.g. segment labels or scene object indices);
        default 0 .. O-1.
    """

    centres: np.ndarray
    rotations: np.ndarray
    half_extents: np.ndarray
    valid: np.ndarray
    points: np.ndarray
    membership: np.ndarray
    frame: str = "world"
    labels: np.ndarray | None = None

    def __post_init__(self):
        v = np.asarray(self.valid, bool)
        if v.ndim != 2:
            fail("valid", "an (O, B) bool array", f"shape {v.shape}")
        o, b = v.shape
        want = {"centres": (o, b, 3), "rotations": (o, b, 3, 3), "half_extents": (o, b, 3)}
        for name, shape in want.items():
            arr = np.asarray(getattr(self, name), np.float32)
            if arr.shape != shape:
                fail(name, f"shape {shape}", f"shape {arr.shape}")
            object.__setattr__(self, name, arr)
        pts = np.asarray(self.points, np.float32)
        if pts.ndim != 3 or pts.shape[0] != o or pts.shape[2] != 3:
            fail("points", f"shape ({o}, N, 3)", f"shape {pts.shape}")
        mem = np.asarray(self.membership, np.int32)
        if mem.shape != pts.shape[:2]:
            fail("membership", f"shape {pts.shape[:2]}", f"shape {mem.shape}")
        object.__setattr__(self, "valid", v)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "membership", mem)
        if self.frame not in ("world", "camera"):
            fail("frame", '"world" or "camera"', repr(self.frame))
        labels = np.arange(o) if self.labels is None else np.asarray(self.labels)
        if labels.shape != (o,) or labels.dtype.kind not in "iu":
            fail("labels", f"({o},) integer object ids", f"shape {labels.shape}, dtype {labels.dtype}")
        object.__setattr__(self, "labels", labels.astype(np.int32))

    @property
    def n_objects(self) -> int:
        return int(self.valid.shape[0])

    @property
    def counts(self) -> np.ndarray:
        """(O,) int, boxes per object."""
        return self.valid.sum(axis=1)

    @property
    def volumes(self) -> np.ndarray:
        """(O, B) float32 box volumes (0 on padding), cubic metres."""
        return np.where(self.valid, np.prod(2.0 * self.half_extents, axis=-1), 0.0).astype(np.float32)

    def corners(self) -> np.ndarray:
        """(O, B, 8, 3) float32 box corners (x-major order of the signs -, +)."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float32)
        local = signs[None, None] * self.half_extents[:, :, None, :]
        return self.centres[:, :, None, :] + np.einsum("obij,obkj->obki", self.rotations, local)

    def contains(self, points, tolerance: float = 1e-6) -> np.ndarray:
        """(O, B, M) bool: which of the (M, 3) ``points`` lie inside each box (within ``tolerance`` metres)."""
        p = np.asarray(points, np.float32)
        local = np.einsum("obji,obmj->obmi", self.rotations, p[None, None] - self.centres[:, :, None, :])
        inside = np.all(np.abs(local) <= self.half_extents[:, :, None, :] + tolerance, axis=-1)
        return inside & self.valid[:, :, None]

    def to_records(self) -> list[dict]:
        """The valid boxes as JSON-ready dicts: object (its label), box, centre, rotation (rows),
        half_extents, volume, points (how many are members)."""
        out = []
        for o, b in zip(*np.nonzero(self.valid)):
            out.append(dict(object=int(self.labels[o]), box=int(b), centre=self.centres[o, b].tolist(),
                            rotation=self.rotations[o, b].tolist(), half_extents=self.half_extents[o, b].tolist(),
                            volume=float(self.volumes[o, b]), points=int(np.sum(self.membership[o] == b))))
        return out


def _checked_sets(points, mask) -> list[np.ndarray]:
    """The caller's point sets as a list of (N_i, 3) float32 arrays of the counted points."""
    if isinstance(points, (list, tuple)) and points and all(np.ndim(p) == 1 for p in points):
        points = np.asarray(points)                            # one set given as a list of points
    if isinstance(points, (list, tuple)):
        if mask is not None:
            fail("mask", "None when points is a list of arrays (each array holds only its points)", "a mask")
        sets = [np.asarray(p) for p in points]
        if not sets:
            fail("points", "a non-empty list of (N, 3) arrays", "an empty list")
        masks = [None] * len(sets)
    else:
        arr = np.asarray(points)
        if arr.ndim == 2:
            sets, masks = [arr], [None if mask is None else np.asarray(mask)]
        elif arr.ndim == 3:
            m = None if mask is None else np.asarray(mask)
            if m is not None and m.shape != arr.shape[:2]:
                fail("mask", f"a bool array of shape {arr.shape[:2]}", f"shape {m.shape}")
            sets, masks = list(arr), [None] * len(arr) if m is None else list(m)
        else:
            fail("points", "an (N, 3) array, an (O, N, 3) array or a list of (N_i, 3) arrays", f"shape {arr.shape}")
    out = []
    for i, (p, m) in enumerate(zip(sets, masks)):
        name = "points" if len(sets) == 1 else f"points[{i}]"
        if p.ndim != 2 or p.shape[-1] != 3 or p.dtype.kind not in "fiu":
            fail(name, "an (N, 3) array of real coordinates (metres)", f"shape {p.shape}, dtype {p.dtype}")
        if m is not None:
            if m.shape != p.shape[:1] or m.dtype != bool:
                fail("mask", f"a bool array of shape {p.shape[:1]}", f"shape {m.shape}, dtype {m.dtype}")
            p = p[m]
        bad = int(np.sum(~np.all(np.isfinite(p), axis=1)))
        if bad:
            fail(name, "finite coordinates (drop missing points first)", f"{bad} points with NaN or inf")
        if len(p) < 4:
            fail(name, "at least 4 points", f"{len(p)} points")
        extent = np.ptp(p, axis=0)
        if np.all(extent == 0):
            fail(name, "points that are not all identical", f"{len(p)} copies of {p[0].tolist()}")
        check_extent(name, float(extent.max()), "the points of one object", "points in millimetres? multiply by 0.001",
                     "points ")
        out.append(p.astype(np.float32))
    return out


def decompose_boxes(points, *, mask=None, gain: float = kb.DEFAULT_GAIN, min_points: int = kb.DEFAULT_MIN_POINTS,
                    max_boxes: int = kb.DEFAULT_MAX_BOXES, resolution: float = kb.DEFAULT_RESOLUTION,
                    frame: str = "world", labels=None) -> BoxSet:
    """Decompose each object's points into oriented boxes (vmapped over objects, in calls of at
    most :data:`OBJECT_CHUNK` objects, padded to a power of two).

    The volume criterion sees surfaces, not solids: points of one camera that see two faces
    of a box give two flat boxes (one per face), three faces the whole box, and thin parts seen
    from one side come out as their visible faces (a one-camera view of an L made of 40 mm
    bars gave 2-3 boxes in 10 of 16 views, up to 6 flat strips in the others). For boxes of
    the solid, fill a view down to its support first (:func:`extrude_to_support`, as
    :func:`mjxgrasp.candidates.box_grasps.scene_box_grasps` does).

    Args:
      points: one object's (N, 3) points (an array, or a list of N points), O objects'
        (O, N, 3) points (with ``mask``), or a list of O arrays (N_i, 3) (metres).
      mask: optional (N,) or (O, N) bool, the points that count (e.g. False on padding).
      gain: least relative volume gain ``1 - (V1 + V2) / V`` of a split, in [0, 1)
        (default 0.1; lower gives more, smaller boxes).
      min_points: least points on each side of a cut (>= 1; default 32).
      max_boxes: most boxes per object (>= 1; default 8).
      resolution: metres (>= 0) added to every box extent when splits are compared: the
        points' noise or spacing (default 3 mm; see :mod:`mjxgrasp.kernels.boxes`).
      frame: the points' frame, "world" or "camera" (kept on the BoxSet and its grasps).
      labels: optional (O,) integer object ids kept on the BoxSet (default 0 .. O-1).

    Returns:
      :class:`BoxSet` with O objects and ``max_boxes`` slots each.
    """
    if isinstance(gain, bool) or not isinstance(gain, numbers.Real) or not 0 <= gain < 1:
        fail("gain", "a relative volume gain in [0, 1)", repr(gain))
    int_at_least("min_points", min_points, 1)
    int_at_least("max_boxes", max_boxes, 1)
    if isinstance(resolution, bool) or not isinstance(resolution, numbers.Real) or not 0 <= resolution < np.inf:
        fail("resolution", "a length in metres >= 0", repr(resolution))
    if frame not in ("world", "camera"):
        fail("frame", '"world" or "camera"', repr(frame))
    sets = _checked_sets(points, mask)
    if labels is not None and np.shape(labels) != (len(sets),):
        fail("labels", f"({len(sets)},) integer object ids, one per point set", f"shape {np.shape(labels)}")
    n = max(_MIN_PAD, 1 << int(np.ceil(np.log2(max(len(p) for p in sets)))))
    padded = np.zeros((len(sets), n, 3), np.float32)
    valid = np.zeros((len(sets), n), bool)
    for i, p in enumerate(sets):
        padded[i, :len(p)], valid[i, :len(p)] = p, True
    o = len(sets)
    chunk = min(OBJECT_CHUNK, 1 << int(np.ceil(np.log2(o))))
    parts = []
    for start in range(0, o, chunk):              # chunks of one static size: one compile, bounded memory
        pts, ok = padded[start:start + chunk], valid[start:start + chunk]
        extra = chunk - len(pts)
        pts = np.concatenate([pts, np.zeros((extra, n, 3), np.float32)])
        ok = np.concatenate([ok, np.zeros((extra, n), bool)])
        res = kb.decompose_batch(jnp.asarray(pts), jnp.asarray(ok), jnp.float32(gain),
                                 jnp.int32(min(min_points, np.iinfo(np.int32).max)),       # more than any set: no cut
                                 jnp.float32(resolution), max_boxes=int(max_boxes))
        parts.append([np.asarray(x)[:chunk - extra] for x in (*res.boxes[:3], res.valid, res.membership)])
    centre, rotation, half, box_valid, membership = (np.concatenate(x) for x in zip(*parts))
    return BoxSet(centre, rotation, half, box_valid, padded, membership, frame, labels)


def object_points(frame: DepthFrame, labels=None, *, max_points: int = 4096, seed: int = 0) -> dict[int, np.ndarray]:
    """Each object's observed points of a depth frame, back-projected (world frame when the camera has a pose).

    Args:
      frame: the depth frame.
      labels: (H, W) integer object labels (>= 0 objects, < 0 background); default the
        frame's ``segmentation``. Only observed pixels inside the frame's mask count.
      max_points: at most this many points per object (a seeded random subset beyond it).
      seed: the subset's seed.

    Returns:
      ``{label: (N_i, 3) float32 points}`` in increasing label order, for the labels with at
      least 4 counted pixels.
    """
    labels = frame.segmentation if labels is None else np.asarray(labels)
    if labels is None:
        fail("labels", "an (H, W) integer label image (the frame has no segmentation)", None)
    if labels.shape != frame.depth.shape or labels.dtype.kind not in "iu":
        fail("labels", f"an integer array of shape {frame.depth.shape}", f"shape {labels.shape}, dtype {labels.dtype}")
    int_at_least("max_points", max_points, 4)
    pts = transform_points(frame.camera.pose, frame.points())      # observed pixels, row-major
    lab = labels[frame.observed]
    counted = frame.allowed[frame.observed]
    rng = np.random.default_rng(seed)
    out = {}
    for value in np.unique(lab[counted & (lab >= 0)]):
        p = pts[counted & (lab == value)]
        if len(p) > max_points:
            p = p[np.sort(rng.choice(len(p), max_points, replace=False))]
        if len(p) >= 4:
            out[int(value)] = p
    return out


def extrude_to_support(points: np.ndarray, support, levels: int = 4) -> np.ndarray:
    """The points plus copies moved towards their shadows on the support plane: one
    camera's view of an object resting on a support, completed by the hidden volume below
    what it sees.

    A depth camera sees an object's top and the sides turned towards it; the rest is
    hidden, and boxes of the seen points alone would be as thin as the visible shell. For
    objects standing on the support (the tabletop assumption), the volume between the seen
    surface and its shadow on the plane is the object's (or what holds it up). The copies
    fill that volume without gaps (which the decomposition would split off as empty
    space): copy ``k < levels - 1`` of point ``i`` moves the fraction ``(k + t_i) / (levels -
    1)`` of the way to the plane, ``t_i`` = the fractional part of ``i`` times the golden
    ratio (a deterministic, evenly spread offset); the last copy is the shadow itself.

    Args:
      points: (N, 3) metres.
      support: the plane in the points' frame: ``(n, d)`` with ``n . x + d = 0``, ``n``
        pointing up, or a height (see :func:`mjxgrasp.candidates.support.support_plane_array`).
      levels: copies per point (>= 2).

    Returns:
      ((levels + 1) N, 3) float32: the points, then the copies level by level (points below
      the plane are moved up onto it, so a point set never reaches below the support).
    """
    int_at_least("levels", levels, 2)
    p = np.asarray(points, np.float64)
    plane = support_plane_array(support, "world")
    n = plane[:3]
    height = p @ n + plane[3]
    offset = np.modf(np.arange(len(p)) * 0.6180339887498949)[0]
    steps = np.concatenate([(np.arange(levels - 1)[:, None] + offset[None]) / (levels - 1), np.ones((1, len(p)))])
    copies = p[None] - steps[:, :, None] * height[None, :, None] * n
    return np.concatenate([p, copies.reshape(-1, 3)]).astype(np.float32)
