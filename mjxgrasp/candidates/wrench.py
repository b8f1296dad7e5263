"""Whether a suction cup can carry what it grasps: the gravity wrench of an object seen in depth.

The paper's heuristic (seed 002) ranks a point by how flat and sealable its neighbourhood is;
it knows nothing of what hangs from the cup. A heavy bottle's flat flank ranks first and the cup
drops it at the lift. This module adds the check a suction picker makes before it commits, in
the spirit of Dex-Net 3.0's suction contact model (Mahler et al., ICRA 2018: a sealed ring
resists a wrench within the limits set by its vacuum pull, its friction and the torque its lip
can bear), from the depth frame alone:

1. **Objects** (:func:`estimate_objects`): the frame's grasp region (its mask, e.g. what
   :func:`mjxgrasp.support_removal` leaves) is cut into depth-connected regions: pixels on the
   low side of a step of more than ``max_step`` to a neighbour are boundaries, the rest is
   labelled by 4-connectivity. Each region is a column from its visible surface down to the
   support plane: volume ``sum_i h_i a_i`` (height ``h_i`` above the plane, footprint
   ``a_i = z_i^2 / (fx fy)`` of the pixel at depth ``z_i``), mass ``density * volume``, centre of
   mass the columns' volume-weighted midpoint. Hollows under a lying bottle, touching objects of
   one height and objects stacked on others all make the column larger than the object, so the
   estimate errs heavy: the check rejects too much rather than too little.
2. **Margin** (:func:`wrench_margin`): the load at the grasp is the estimated weight times
   ``load_factor`` (the trial's lift and shake accelerate the object: the default shake peaks
   at 1.4 g, :data:`mjxgrasp.trials.protocol.DEFAULT_SHAKE`), pointing down (against the
   support's normal), acting at the centre of mass. In the cup's frame (normal ``n``, out of the
   surface towards the cup) it pulls the object off with ``P = -F . n``, shears the lip with
   ``S = |F - (F . n) n|`` and peels it with the moment about the contact ``M`` (the in-plane
   part ``M_t`` of ``(c - p) x F``, levered about the lip's rim at radius ``r``). The seal holds
   while the vacuum pull ``V`` (:attr:`mjxgrasp.SuctionCup.max_pull`) covers the pull and the peel,
   ``P + M_t / r <= V``, and the lip's friction holds the shear, ``S <= friction (V - P)``. The
   margin is the part of ``V`` left over by both, ``(V - P - max(M_t / r, S / friction)) / V``:
   >= 0 resists, < 0 does not.
3. **Ranking** (:func:`rank_by_wrench`): candidates that resist keep the heuristic's order and
   come first; the rest follow, least overloaded first.

Defaults: ``density`` 1000 kg/m^3 (water: packaged liquids are the densest groceries; cartons,
cans of dry goods and fruit are lighter), ``friction`` 0.5 (rubber on cardboard or plastic film,
0.5 to 1: the low end), ``max_step`` 10 mm (above the D435 noise model's few millimetres at 0.6 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .._checks import fail, positive_number
from ..camera import DepthFrame, transform_directions, transform_points
from ..grasps import GraspSet
from ..grippers import SuctionCup
from .support import SupportPlane, pixel_points

__all__ = ["ObjectEstimates", "estimate_objects", "wrench_margin", "rank_by_wrench", "GRAVITY", "DEFAULT_DENSITY",
           "DEFAULT_LOAD_FACTOR", "DEFAULT_FRICTION", "DEFAULT_MAX_STEP"]

GRAVITY = 9.81                 #: m/s^2
DEFAULT_DENSITY = 1000.0       #: kg/m^3 (module docstring)
DEFAULT_LOAD_FACTOR = 1.4      #: the default trial's lift and shake: up to 1.4 g
DEFAULT_FRICTION = 0.5         #: lip on packaging
DEFAULT_MAX_STEP = 0.01        #: metres of depth step that separate two regions


@dataclass(frozen=True)
class ObjectEstimates:
    """The objects of a depth frame as columns above its support (module docstring, step 1).

    Attributes:
      labels: (H, W) int32 region of every pixel, -1 outside every region.
      mass: (K,) kg, ``density`` times each region's column volume.
      center: (K, 3) metres, each region's centre of mass, camera frame.
      up: (3,) the support's unit normal (towards the camera), camera frame.
    """

    labels: np.ndarray
    mass: np.ndarray
    center: np.ndarray
    up: np.ndarray


def estimate_objects(frame: DepthFrame, support: SupportPlane, *, density: float = DEFAULT_DENSITY,
                     max_step: float = DEFAULT_MAX_STEP) -> ObjectEstimates:
    """The depth-connected regions of ``frame``'s grasp region, their masses and centres of mass.

    Args:
      frame: the depth frame; its ``mask`` (if any) bounds the regions, else every observed
        pixel above the support by more than ``max_step``.
      support: the support plane (camera frame, :func:`mjxgrasp.fit_support_plane`).
      density: kg/m^3 (> 0) of every object.
      max_step: metres (> 0) of depth between neighbouring pixels that separates two regions.
    """
    if not isinstance(support, SupportPlane):
        fail("support", "an mjxgrasp.SupportPlane (mjxgrasp.fit_support_plane or support_removal)",
             type(support).__name__)
    density = positive_number("density", density)
    max_step = positive_number("max_step", max_step)
    depth = np.where(frame.observed, frame.depth, np.nan).astype(np.float64)
    points = pixel_points(frame)                             # once: the heights and the centres
    height = support.height(frame, points)
    region = frame.observed & (height > 0) & (frame.allowed if frame.mask is not None else height > max_step)
    low_side = np.zeros_like(region)
    for axis in (0, 1):
        step = np.diff(depth, axis=axis)                     # next - this along the axis
        far_next, far_this = step > max_step, -step > max_step
        pad = [(0, 0), (0, 0)]
        pad[axis] = (1, 0)
        low_side |= np.pad(far_next, pad)                    # the next pixel is the far one
        pad[axis] = (0, 1)
        low_side |= np.pad(far_this, pad)
    labels, k = ndimage.label(region & ~low_side)
    labels = labels.astype(np.int32) - 1
    inside = labels >= 0
    cam = frame.camera
    column = np.where(inside, height * depth ** 2 / (cam.fx * cam.fy), 0.0)   # m^3 per pixel
    middle = points[inside] - 0.5 * height[inside, None] * support.normal
    idx, weight = labels[inside], column[inside]
    volume = np.bincount(idx, weight, minlength=k)
    center = np.stack([np.bincount(idx, weight * middle[:, j], minlength=k) for j in range(3)], -1)
    center = center / np.maximum(volume, 1e-12)[:, None]
    return ObjectEstimates(labels, density * volume, center, np.asarray(support.normal, np.float64))


def _region_of(grasps: GraspSet, labels: np.ndarray, search: int) -> np.ndarray:
    """(N,) the region under each grasp's pixel (``uv``), else the nearest labelled pixel within
    ``search`` pixels; -1 where there is none or the grasp has no pixel."""
    out = np.full(len(grasps), -1, np.int64)
    for row, (u, v) in enumerate(grasps.uv):
        if not np.isfinite(u + v):
            continue
        u0, v0 = int(round(u)), int(round(v))
        top, left = max(v0 - search, 0), max(u0 - search, 0)
        win = labels[top:v0 + search + 1, left:u0 + search + 1]
        vv, uu = np.nonzero(win >= 0)
        if len(vv):
            near = np.argmin((vv + top - v0) ** 2 + (uu + left - u0) ** 2)
            out[row] = win[vv[near], uu[near]]
    return out


def wrench_margin(grasps: GraspSet, objects: ObjectEstimates, cup: SuctionCup, pose=None, *,
                  load_factor: float = DEFAULT_LOAD_FACTOR, friction: float = DEFAULT_FRICTION,
                  search: int = 3) -> np.ndarray:
    """(N,) each grasp's wrench margin (module docstring, step 2): the slack of the cup's pull
    as a fraction of :attr:`SuctionCup.max_pull`; >= 0 the cup carries the estimated object
    through the load, < 0 it does not. NaN where the grasp's pixel lies in no region (or on
    padding rows).

    Args:
      grasps: suction grasps with their pixels (``uv``), in ``grasps.frame``.
      objects: :func:`estimate_objects` of the frame the grasps came from.
      cup: the suction cup.
      pose: the camera's (4, 4) camera-to-world pose when ``grasps.frame`` is "world".
      load_factor: the load as a multiple (> 0) of the weight.
      friction: the lip's friction coefficient (> 0).
      search: pixels around a grasp's pixel searched for a region (its pixel may be a boundary).
    """
    if not isinstance(cup, SuctionCup):
        fail("cup", "an mjxgrasp.SuctionCup", type(cup).__name__)
    load_factor = positive_number("load_factor", load_factor)
    friction = positive_number("friction", friction)
    if grasps.frame == "world" and pose is None:
        fail("pose", "the camera's (4, 4) pose for grasps in the world frame", "None")
    world = grasps.frame == "world"
    center = transform_points(pose, objects.center) if world else objects.center
    up = transform_directions(pose, objects.up) if world else objects.up
    region = _region_of(grasps, objects.labels, search)
    found = (region >= 0) & grasps.valid
    k = np.where(found, region, 0)
    mass = np.where(found, objects.mass[k] if len(objects.mass) else 0.0, np.nan)
    force = -(mass * load_factor * GRAVITY)[:, None] * up                  # (N, 3) on the object
    normal = -np.asarray(grasps.approach, np.float64)                     # out of the surface
    lever = (center[k] if len(objects.mass) else np.zeros((len(grasps), 3))) - grasps.position
    moment = np.cross(lever, force)
    pull = -np.sum(force * normal, 1)
    shear = np.linalg.norm(force + pull[:, None] * normal, axis=1)
    peel = np.linalg.norm(moment - np.sum(moment * normal, 1)[:, None] * normal, axis=1)
    v = cup.max_pull
    slack = v - pull - np.maximum(peel / cup.radius, shear / friction)
    return np.where(found, slack / v, np.nan)


def rank_by_wrench(grasps: GraspSet, margin: np.ndarray) -> GraspSet:
    """``grasps`` reordered (module docstring, step 3): valid rows whose ``margin`` >= 0 in their
    order, then the other valid rows by decreasing margin (NaN, no estimate, last), padding last.

    Args:
      grasps: a ranked GraspSet (best first).
      margin: (N,) :func:`wrench_margin` of its rows.
    """
    margin = np.asarray(margin, np.float64)
    if margin.shape != (len(grasps),):
        fail("margin", f"an array of shape ({len(grasps)},), one margin per grasp", f"shape {margin.shape}")
    order = np.arange(len(grasps))
    resists = grasps.valid & (margin >= 0)
    overloaded = grasps.valid & ~resists
    key = np.where(np.isnan(margin), -np.inf, margin)
    rest = order[overloaded][np.argsort(-key[overloaded], kind="stable")]
    return grasps.take(np.concatenate([order[resists], rest, order[~grasps.valid]]))
