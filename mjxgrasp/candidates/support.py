"""Support and container removal: find the table (or the floor of a tray or bin) in a depth
frame and mask out everything that is not an object on it.

Without ground-truth segmentation a robot sees its objects, the surface they rest on and, in
a tray or a bin, the container's inner walls and rims. :func:`remove_support` keeps the
objects only:

1. **the support plane** (:func:`fit_support_plane`): the plane holding the most observed
   pixels (RANSAC and a least-squares refit); pixels within ``min_height`` of it or below it
   are the support, or what lies beyond it (a table around a tray);
2. **the container** (``containers=True``): the support's *footprint*, the convex polygon
   of its floor's inlier pixels in the plane's coordinates (the visible floor of a tray or a
   bin, or the visible table), is the region objects can stand on. The floor: the parts of
   the plane's inliers (8-connected image regions) that do not reach the image border,
   where they hold at least :data:`ENCLOSED_FLOOR_FRACTION` of the inliers (a container's
   floor, enclosed by its walls in the view, without the table around it that lies in
   nearly the same plane), else all of them (an open table, or a container filling the
   view, where walls that meet the border are not found). A container's floor gets its own
   least-squares plane (a bin's floor and the table around it, a few millimetres apart, both
   fall within the first fit's threshold, whose plane then lies between them). A container's walls rise from
   the footprint's border, so every point of a wall or a rim projects onto the plane at the
   border or outside it; pixels whose projection lies outside the footprint shrunk by
   ``wall_margin`` (10 mm: the walls' projection under depth noise, and a band no cup could
   use beside a wall anyway) are removed. What stands on the floor, even against a wall,
   projects inside. The model assumes a convex footprint (rectangular trays and bins, round
   bowls); on an open table it removes only a ``wall_margin`` band at the border of the
   visible table;
3. **the approach cone** (applied by the suction heuristic, not here: ``support=`` of
   :func:`mjxgrasp.suction_grasps`): candidates whose normal is tilted more than
   :data:`DEFAULT_MAX_TILT` from the support's normal are side grasps a robot reaching in
   from above cannot take, on a wall the footprint missed or on an object's flank.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from scipy import ndimage

from .._checks import fail, float_array, positive_number
from ..camera import DepthFrame
from ..kernels import depth as kd
from ..kernels import plane as kp
from ..kernels.precision import full_precision

__all__ = ["DEFAULT_MAX_TILT", "SupportPlane", "SupportRemoval", "fit_support_plane", "remove_support",
           "support_removal", "support_plane_array", "world_support"]

#: Largest tilt (radians) of a suction candidate's normal from the support's normal (45 degrees):
#: a top-down picker reaches faces up to about that steepness (the conforming cup seals up to
#: 35 degrees off a face's normal); container walls and the flanks of objects, near 90 degrees,
#: are side grasps.
DEFAULT_MAX_TILT = float(np.radians(45.0))
#: Width (m) of the band inside the support's footprint border that container removal also clears.
DEFAULT_WALL_MARGIN = 0.01


@dataclass(frozen=True)
class SupportPlane:
    """The dominant plane of a depth frame, camera frame: ``normal . x + offset = 0``.

    Attributes:
      normal: (3,) unit normal pointing towards the camera.
      offset: metres (>= 0: the camera centre's height above the plane).
      inliers: (H, W) bool, observed pixels within the fit threshold of the plane.
    """

    normal: np.ndarray
    offset: float
    inliers: np.ndarray

    def height(self, frame: DepthFrame, points: np.ndarray | None = None, missing: float = np.nan) -> np.ndarray:
        """(H, W) height in metres of every pixel above the plane (towards the camera; ``missing``
        where the pixel is); ``points``: the frame's :func:`pixel_points`, where the caller has them."""
        pts = pixel_points(frame) if points is None else points
        return np.where(frame.observed, self.signed_distance(pts), missing)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(...) metres from the plane of (..., 3) camera-frame points, positive towards the camera."""
        return points @ self.normal + self.offset

    def basis(self) -> np.ndarray:
        """(2, 3) two unit vectors spanning the plane (in-plane coordinates ``x @ basis.T``)."""
        helper = np.array([1.0, 0.0, 0.0]) if abs(self.normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(self.normal, helper)
        e1 /= np.linalg.norm(e1)
        return np.stack([e1, np.cross(self.normal, e1)])


def pixel_points(frame: DepthFrame) -> np.ndarray:
    """(H, W, 3) camera-frame points of the frame's pixels, metres (0 at missing pixels: no NaN arithmetic)."""
    pts = np.asarray(kd.backproject(jnp.asarray(frame.depth), jnp.asarray(frame.camera.intrinsics)), np.float64)
    return np.where(frame.observed[..., None], pts, 0.0)


@jax.jit
@full_precision
def _fit(depth, intrinsics, key, threshold):
    observed = kd.observed_mask(depth)
    pts = kd.backproject(jnp.where(observed, depth, 0.0), intrinsics).reshape(-1, 3)   # no NaN in sums
    normal, offset, inliers = kp.fit_plane(pts, observed.reshape(-1), key, threshold)
    return normal, offset, inliers.reshape(depth.shape)


def fit_support_plane(frame: DepthFrame, *, threshold: float = 0.005, seed: int = 0) -> SupportPlane:
    """Fit the plane holding the most observed pixels (RANSAC + least squares, see kernels.plane).

    The dominant plane is the support in the usual table or tray view; a view filled by
    one large flat object would find that object instead (pass a mask then).

    Args:
      frame: the depth frame.
      threshold: inlier distance in metres (about 3-5x the depth noise).
      seed: RANSAC seed (deterministic).
    """
    threshold = positive_number("threshold", threshold)
    normal, offset, inliers = _fit(jnp.asarray(frame.depth), jnp.asarray(frame.camera.intrinsics),
                                   jax.random.PRNGKey(seed), jnp.float32(threshold))
    return SupportPlane(np.asarray(normal), float(offset), np.asarray(inliers))


@dataclass(frozen=True)
class SupportRemoval:
    """What :func:`support_removal` found in a frame.

    Attributes:
      frame: the frame with its mask restricted to the objects (existing mask ``&`` kept).
      plane: the fitted :class:`SupportPlane` (camera frame).
      footprint: (K, 2) the support's footprint, a convex polygon counter-clockwise in the
        plane's coordinates (:meth:`SupportPlane.basis`), metres; None without container
        removal or with too few inliers to span one.
      container_pixels: pixels above the plane that the container model removed (walls, rims,
        what lies outside the footprint).
    """

    frame: DepthFrame
    plane: SupportPlane
    footprint: np.ndarray | None
    container_pixels: int


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """(K, 2) convex hull of (N, 2) points, counter-clockwise, no collinear vertices (Andrew's monotone chain)."""
    pts = np.unique(np.asarray(points, np.float64), axis=0)          # sorted by x, then y
    if len(pts) < 3:
        return pts

    def half(seq):
        chain: list = []
        for x, y in seq:
            while len(chain) >= 2:
                (ax, ay), (bx, by) = chain[-2], chain[-1]
                if (bx - ax) * (y - ay) - (by - ay) * (x - ax) > 0:
                    break
                chain.pop()
            chain.append((x, y))
        return chain[:-1]

    rows = pts.tolist()
    return np.array(half(rows) + half(rows[::-1]))


def _inside(polygon: np.ndarray, points: np.ndarray, margin: float) -> np.ndarray:
    """(N,) bool: each of (N, 2) points lies inside the counter-clockwise convex ``polygon``
    (K, 2) by at least ``margin`` metres from every edge."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    length = np.linalg.norm(edges, axis=1)
    keep = length > 0
    edges, start, length = edges[keep], polygon[keep], length[keep]
    out = np.empty(len(points), bool)
    for i in range(0, len(points), 16_384):                                 # (chunk, K) at a time
        rel = points[i:i + 16_384, None, :] - start[None]
        inward = (edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]) / length
        out[i:i + 16_384] = np.all(inward >= margin, axis=1)
    return out


def _refit(plane: SupportPlane, floor_points: np.ndarray, pts: np.ndarray, observed: np.ndarray,
           threshold: float) -> SupportPlane:
    """The least-squares plane of ``floor_points`` (N, 3), oriented as ``plane`` (towards the
    camera), with its inliers among the frame's points ``pts`` (H, W, 3)."""
    centre = floor_points.mean(axis=0)
    normal = np.linalg.svd(floor_points - centre, full_matrices=False)[2][-1]
    normal = normal if normal @ plane.normal > 0 else -normal
    offset = -float(normal @ centre)
    inliers = observed & (np.abs(pts @ normal + offset) <= threshold)
    return SupportPlane(normal, offset, inliers)


#: Inlier pixels the footprint is computed from, at most (a regular subsample beyond).
_FOOTPRINT_SAMPLES = 20_000
#: Share of the support's inliers that the regions away from the image border must hold to be
#: taken as a container's floor (module docstring); smaller enclosed regions are gaps between objects.
ENCLOSED_FLOOR_FRACTION = 0.25
#: A container floor above the dominant plane (a tray on a table): at most this tilt from it
#: (radians, 5 degrees) and at least this share of the observed pixels.
RAISED_FLOOR_TILT = float(np.radians(5.0))
RAISED_FLOOR_FRACTION = 0.05
#: Regions of the plane smaller than this share of its inliers are no part of a floor (speckle).
MIN_REGION_FRACTION = 0.01


def _raised_floor(frame: DepthFrame, plane: SupportPlane, pts: np.ndarray, above: np.ndarray, threshold: float,
                  min_height: float):
    """A container's floor above the dominant ``plane`` (module docstring, step 2), or ``plane`` as it was.

    Where a tray's floor is mostly covered, the table around the tray holds more pixels than the
    floor, and the dominant plane is the table. The floor is then the most populated level of
    the pixels ``above`` the table, parallel to it (a tray stands flat on its table; height bins
    of ``threshold``, the level +- ``threshold``), taken where that level holds
    :data:`RAISED_FLOOR_FRACTION` of the observed pixels in regions away from the image border
    and carries objects: its largest region encloses pixels higher still (objects standing on
    it are holes in the floor; the flat tops of objects on an open table, each a region of its
    own, enclose nothing).

    Returns:
      ``(plane, floor)``: the support plane and its floor pixels (``plane.inliers`` itself
      where no container floor was found).
    """
    unchanged = (plane, plane.inliers)
    height = plane.signed_distance(pts)
    counts, edges = np.histogram(height[above], bins=max(1, int(np.ceil((height[above].max(initial=0.0) - min_height)
                                                                         / threshold))),
                                 range=(min_height, max(height[above].max(initial=0.0), min_height + threshold)))
    if counts.size == 0 or counts.max() == 0:
        return unchanged
    pairs = counts[:-1] + counts[1:] if counts.size > 1 else counts
    level = edges[int(np.argmax(pairs)) + 1] if counts.size > 1 else 0.5 * (edges[0] + edges[1])
    floor = _floor(above & (np.abs(height - level) <= threshold))
    if np.count_nonzero(floor) < RAISED_FLOOR_FRACTION * np.count_nonzero(frame.observed):
        return unchanged
    raised = _refit(plane, pts[floor], pts, frame.observed, threshold)
    if raised.normal @ plane.normal < np.cos(RAISED_FLOOR_TILT):
        return unchanged
    higher = ndimage.binary_opening(raised.signed_distance(pts) > min_height, np.ones((3, 3), bool))
    labels, _ = ndimage.label(ndimage.binary_closing(floor, np.ones((5, 5), bool)), np.ones((3, 3), int))
    largest = labels == np.argmax(np.bincount(labels.ravel(), weights=floor.ravel()))
    standing = ndimage.binary_fill_holes(largest) & ~largest & higher & frame.observed
    if np.count_nonzero(standing) < MIN_REGION_FRACTION * np.count_nonzero(floor):
        return unchanged
    return raised, raised.inliers & floor


def _floor(inliers: np.ndarray) -> np.ndarray:
    """(H, W) bool: the inlier pixels of the support's floor (module docstring, step 2)."""
    # closing bridges the speckle of a noisy far table, so that it is one region reaching the border
    labels, _ = ndimage.label(ndimage.binary_closing(inliers, np.ones((5, 5), bool), border_value=1),
                              np.ones((3, 3), int))
    border = np.unique(np.r_[labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    sizes = np.bincount(labels.ravel(), weights=inliers.ravel())
    large = sizes >= MIN_REGION_FRACTION * np.count_nonzero(inliers)
    large[border] = False
    enclosed = inliers & large[labels]
    if np.count_nonzero(enclosed) >= ENCLOSED_FLOOR_FRACTION * np.count_nonzero(inliers):
        return enclosed
    return inliers                                      # the same object: no container floor found


def support_removal(frame: DepthFrame, *, threshold: float = 0.005, min_height: float | None = None,
                    containers: bool = True, wall_margin: float = DEFAULT_WALL_MARGIN,
                    seed: int = 0) -> SupportRemoval:
    """Find the support (and the container) in ``frame`` and mask out all but the objects (module docstring).

    A pixel is kept where it is observed, at least ``min_height`` (default: ``threshold``)
    above the fitted plane towards the camera and, with ``containers``, projects onto the
    plane inside the support's footprint by at least ``wall_margin``; the kept pixels are
    then opened with a 3 x 3 square (isolated pixels of the support that its sensor noise
    lifts past ``min_height`` would otherwise be flat, eligible grasp points), and the
    existing mask is combined with ``&``.

    Args:
      frame: the depth frame.
      threshold: the plane fit's inlier distance, metres (:func:`fit_support_plane`).
      min_height: metres above the plane a kept pixel must be (> 0).
      containers: remove a tray's or bin's walls and rims (the footprint model).
      wall_margin: metres (>= 0) inside the footprint's border that are cleared too.
      seed: RANSAC seed.
    """
    plane = fit_support_plane(frame, threshold=threshold, seed=seed)
    min_height = threshold if min_height is None else positive_number("min_height", min_height)
    if isinstance(wall_margin, bool) or not isinstance(wall_margin, (int, float)) or not wall_margin >= 0:
        fail("wall_margin", "a distance in metres >= 0", repr(wall_margin))
    pts = pixel_points(frame)
    height = plane.height(frame, pts, missing=-np.inf)
    above = height > min_height
    footprint = None
    kept = above
    if containers:
        floor = _floor(plane.inliers)
        if floor is plane.inliers:                       # no enclosed floor: a tray standing on the plane?
            plane, floor = _raised_floor(frame, plane, pts, above, threshold, min_height)
        if floor is not plane.inliers:                   # a container's floor: the plane refitted on it alone
            plane = _refit(plane, pts[floor], pts, frame.observed, threshold)
            height = plane.height(frame, pts, missing=-np.inf)
            above = kept = height > min_height
            floor = plane.inliers & floor
        inliers = pts[floor]
        step = max(1, len(inliers) // _FOOTPRINT_SAMPLES)
        flat = inliers[::step] @ plane.basis().T
        footprint = _convex_hull(flat) if len(flat) >= 3 else None
        if footprint is not None and len(footprint) >= 3:
            on = np.zeros(frame.depth.shape, bool)
            on[above] = _inside(footprint, pts[above] @ plane.basis().T, float(wall_margin))
            kept = above & on
        else:
            footprint = None
    container_pixels = int(np.count_nonzero(above & ~kept))
    kept = ndimage.binary_opening(kept, np.ones((3, 3), bool))      # no speckle of the support's noise
    return SupportRemoval(frame.with_mask(frame.allowed & kept), plane, footprint, container_pixels)


def remove_support(frame: DepthFrame, *, threshold: float = 0.005, min_height: float | None = None,
                   containers: bool = True, wall_margin: float = DEFAULT_WALL_MARGIN, seed: int = 0) -> DepthFrame:
    """The frame with its mask restricted to the objects: :func:`support_removal`'s frame (same arguments)."""
    return support_removal(frame, threshold=threshold, min_height=min_height, containers=containers,
                           wall_margin=wall_margin, seed=seed).frame


def support_plane_array(support, frame: str) -> np.ndarray | None:
    """``support`` as (4,) float64 ``(n, d)`` with ``n . x + d = 0`` and ``n`` scaled to unit length.

    The sign is kept as given: ``n`` must point away from the support, towards the objects
    (heights ``n . x + d`` above it are positive); a fitted :class:`SupportPlane` already does.
    Accepts None, a number (the plane ``z = value``, normal +z), a (4,) array, or a
    :class:`SupportPlane` (camera frame: only where ``frame``, the frame of what the plane
    is used with, is "camera").
    """
    if support is None:
        return None
    if isinstance(support, SupportPlane):
        if frame != "camera":
            fail("support", "a SupportPlane only with boxes in the camera frame (it is fitted in it); "
                 "pass (n, d) in the world frame", f"a SupportPlane with boxes in the {frame} frame")
        plane = np.r_[support.normal, support.offset]
    elif np.ndim(support) == 0:
        plane = np.array([0.0, 0.0, 1.0, -float_array("support", np.asarray(support), (), np.float64)])
    else:
        plane = float_array("support", support, (4,), np.float64)
    norm = np.linalg.norm(plane[:3])
    if not norm > 0:
        fail("support", "a plane (n, d) with a non-zero normal n", plane.tolist())
    return plane / norm


def world_support(plane: SupportPlane, camera_pose) -> np.ndarray:
    """A camera-frame :class:`~mjxgrasp.SupportPlane` as a world-frame ``(n, d)`` (see :func:`support_plane_array`)."""
    pose = np.asarray(camera_pose, np.float64)
    normal = pose[:3, :3] @ plane.normal
    return np.r_[normal, plane.offset - normal @ pose[:3, 3]]
