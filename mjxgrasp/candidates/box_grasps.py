"""Grasp hypotheses from box faces (seed 000, steps C to E), for the jaw and the suction cup.

Every face of every valid box of a :class:`~mjxgrasp.candidates.boxes.BoxSet` is a hypothesis
source. Faces are numbered ``2 i + s`` for box axis ``i`` (the BoxSet's column order) and
``s`` = 0 for the face on the axis' positive side, 1 for the negative one; the outward
normal is ``n = +-rotation[:, i]`` and the face centre ``f = centre + n h_i``.

**Hypotheses.** Approach ``a = -n`` (the inward normal).

* Jaw: the seed's 4 orientations per face, the closing direction ``x`` along the face's edge
  directions ``+e_j, +e_k, -e_j, -e_k`` (the other two box axes; the seed's "4 clockwise
  facet edge vectors"), ``y = a x x``, less the duplicates: a :class:`mjxgrasp.ParallelJaw`
  is the same after a half turn about its approach (two identical fingers, coupled to stay
  symmetric about the TCP), so closing along ``-e`` is the grasp of closing along ``+e``; a face
  gets the 2 orientations ``+e_j, +e_k`` and no trial is run twice. The opening the grasp needs (``width``) is the box's
  extent along ``x``. The TCP (midway between the pads) sits ``depth = min(pad length / 2,
  h_i)`` inside the face: the pads cover the box side from the face down, and never go past
  the box centre.
* Suction: one hypothesis per face, the cup centre on the face centre, ``x`` as
  :func:`mjxgrasp.grasps.frames_from_approach`; ``width`` is the face's shorter side. The
  box contains every point, so with sensor noise its faces lie on the noise's outliers,
  millimetres off the surface: the cup centre is moved along the normal onto the median
  surface under the cup (the box's points within the cup radius of the face centre and
  within :data:`SNAP_DEPTH` of the face); a face with no such points keeps its centre.

**Filters** (``rejected`` codes of :class:`BoxHypotheses`, the first failing one counts):

1. ``padding``: the box slot is padding;
2. ``not visible``: ``viewpoint`` given and the face turned away from it,
   ``(viewpoint - f) . n <= 0``. A viewpoint inside a box (or on its surface) sees none of
   its faces, and a camera cannot be there: it is a ValueError naming ``viewpoint`` (most
   likely a position in another frame than the boxes', or the objects' centre);
3. ``occluded``: the point ``f + n d`` (``d`` = :data:`OCCLUSION_TOLERANCE`) lies in
   another box of the same object (grown by ``d``): the face touches or is covered by an
   adjacent part;
4. ``on support``: ``support`` given, the face turned down (``n . up < -cos 30 deg``) and its
   centre less than :data:`SUPPORT_TOLERANCE` above the support (or below it);
5. ``too wide`` / ``too small``: jaw ``width`` larger than the stroke; suction face's
   shorter side smaller than the cup diameter;
6. ``blocked`` (jaw, with a support and a ``finger_clearance``; off by default, so that
   the filters are the seed's geometric ones): the fingertips (the pads' box: half-extents
   ``stroke/2 + pad thickness + finger thickness``, ``pad width / 2``, ``pad length / 2`` in
   the gripper frame, centred on the TCP) would reach lower than ``finger_clearance`` above
   the support (:data:`FINGER_CLEARANCE` in the scene pipeline); the TCP is first moved back along the approach as far as the face
   (depth 0) to clear it; a hypothesis that still does not clear is blocked.

**Baseline ranking** (``score`` in [0, 1], higher first; the mean of these terms):

* face area over the largest face area of the object's boxes (large faces first);
* ``1 / (1 + |f - c| / s)``: closeness of the face centre to the object's centroid ``c``
  (the mean of its points), ``s`` the half-diagonal of the points' bounding box;
* alignment with gravity ``(1 + a . down) / 2`` (top-down 1, sideways 0.5, from below 0),
  ``down`` = minus the support's normal, else -z in the world frame (the term is 0.5 in
  the camera frame without a support);
* jaw only: ``1 - width / stroke`` (room to close around the part).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import fail, float_array
from .boxes import BoxSet, decompose_boxes, extrude_to_support, object_points
from ..grasps import GraspSet, frames_from_approach
from ..grippers import ParallelJaw, SuctionCup, check_gripper
from ..world.noise import DepthNoise
from .support import fit_support_plane, support_plane_array, world_support

__all__ = ["BoxHypotheses", "REJECT_REASONS", "box_hypotheses", "box_grasps", "frame_box_grasps", "scene_box_grasps", "OCCLUSION_TOLERANCE", "SNAP_DEPTH", "SUPPORT_TOLERANCE", "FINGER_CLEARANCE"]

#: Names of the ``rejected`` codes (0 = kept).
REJECT_REASONS = ("kept", "padding", "not visible", "occluded", "on support", "too wide", "too small", "blocked")
_CODE = {name: np.int8(k) for k, name in enumerate(REJECT_REASONS)}
#: Metres: how far outside a face an adjacent box still occludes it.
OCCLUSION_TOLERANCE = 0.005
#: Metres: how deep under a face points count as its surface when a cup centre is placed.
SNAP_DEPTH = 0.01
#: Metres: a downward face this close to the support rests on it.
SUPPORT_TOLERANCE = 0.02
#: Metres the fingertips stay above the support in the scene pipeline (``finger_clearance``).
FINGER_CLEARANCE = 0.002
_COS_DOWN = np.cos(np.deg2rad(30.0))


@dataclass(frozen=True)
class BoxHypotheses:
    """All face hypotheses of a BoxSet, kept or not.

    Attributes:
      grasps: M hypotheses, rejected ones included (``valid`` is False only on rows of
        padding box slots; ``score`` the baseline ranking).
      object, box, face: (M,) int32 source of each row (face numbering in the module docstring).
      width: (M,) float32 metres: jaw opening the grasp needs, or the face's shorter side (suction).
      rejected: (M,) int8 index into :data:`REJECT_REASONS` (0 = kept).
    """

    grasps: GraspSet
    object: np.ndarray
    box: np.ndarray
    face: np.ndarray
    width: np.ndarray
    rejected: np.ndarray

    @property
    def kept(self) -> np.ndarray:
        """(M,) bool, the hypotheses that passed every filter."""
        return self.rejected == 0

    def counts(self) -> dict[str, int]:
        """Hypotheses per outcome (padding slots left out)."""
        return {name: int(np.sum(self.rejected == k)) for name, k in _CODE.items() if name != "padding"}


def _faces(boxes: BoxSet):
    """Per (object, box, face): outward normal n, centre f, half-extent along n, the two edge axes and their half-extents."""
    rot, half = boxes.rotations, boxes.half_extents                       # (O, B, 3, 3), (O, B, 3)
    axis = np.repeat(np.arange(3), 2)                                     # face -> box axis
    sign = np.tile([1.0, -1.0], 3)
    normal = np.moveaxis(rot[..., axis], -1, -2) * sign[:, None]            # (O, B, 6, 3)
    h = half[..., axis]                                                   # (O, B, 6)
    centre = boxes.centres[:, :, None, :] + normal * h[..., None]
    others = np.array([[1, 2], [0, 2], [0, 1]])[axis]                     # (6, 2)
    edges = np.moveaxis(rot[..., others], -3, -1)                         # (O, B, 6, 2, 3)
    edge_half = half[..., others]                                         # (O, B, 6, 2)
    return normal, centre, h, edges, edge_half


def _occluded(boxes: BoxSet, probe: np.ndarray) -> np.ndarray:
    """(O, B, 6) bool: the probe point of each face is inside another box of the same object."""
    b = boxes.valid.shape[1]
    local = np.einsum("oqji,obfqj->obfqi", boxes.rotations,
                      probe[:, :, :, None, :] - boxes.centres[:, None, None, :, :])    # (O, B, 6, Bq, 3)
    inside = np.all(np.abs(local) <= boxes.half_extents[:, None, None] + OCCLUSION_TOLERANCE, axis=-1)
    inside &= boxes.valid[:, None, None, :]
    inside &= ~np.eye(b, dtype=bool)[None, :, None, :]                    # not the face's own box
    return inside.any(axis=-1)


def _ranking_terms(boxes: BoxSet, centre, area, approach, down):
    """(O, B, 6, ...) area, centring and gravity terms of the baseline ranking."""
    member = boxes.membership >= 0
    n = np.maximum(member.sum(axis=1), 1)[:, None]
    centroid = np.sum(np.where(member[..., None], boxes.points, 0.0), axis=1) / n           # (O, 3)
    lo = np.where(member[..., None], boxes.points, np.inf).min(axis=1)
    hi = np.where(member[..., None], boxes.points, -np.inf).max(axis=1)
    size = np.maximum(0.5 * np.linalg.norm(hi - lo, axis=-1), 1e-9)                        # (O,)
    largest = np.maximum(np.where(boxes.valid[..., None], area, 0.0).max(axis=(1, 2)), 1e-12)
    area_term = area / largest[:, None, None]
    dist = np.linalg.norm(centre - centroid[:, None, None, :], axis=-1)
    centre_term = 1.0 / (1.0 + dist / size[:, None, None])
    gravity = np.full(area.shape, 0.5) if down is None else 0.5 * (1.0 + approach @ down)
    return area_term, centre_term, gravity


def _check_args(boxes, gripper, viewpoint):
    """The checked viewpoint (3,) float64 (None if not given): finite and outside every valid box."""
    if not isinstance(boxes, BoxSet):
        fail("boxes", "an mjxgrasp.BoxSet (from mg.decompose_boxes)", type(boxes).__name__)
    check_gripper(gripper)
    if viewpoint is None:
        return None
    view = float_array("viewpoint", viewpoint, (3,), np.float64)
    inside = np.argwhere(boxes.contains(view[None])[..., 0])
    if len(inside):
        o, b = inside[0]
        fail("viewpoint", f"a camera position outside every box, in the boxes' frame ({boxes.frame!r}, metres)",
             f"{view.tolist()} inside box {int(b)} of object {int(boxes.labels[o])}")
    return view


def box_hypotheses(boxes: BoxSet, gripper, *, viewpoint=None, support=None,
                   finger_clearance: float | None = None) -> BoxHypotheses:
    """Every face hypothesis of ``boxes`` for ``gripper``, with its filter outcome and baseline score.

    Args:
      boxes: the boxes (any frame; the grasps come out in it).
      gripper: :class:`mjxgrasp.ParallelJaw` or :class:`mjxgrasp.SuctionCup`.
      viewpoint: optional (3,) metres, the camera position in the boxes' frame (removes faces
        turned away from it), outside every box.
      support: optional support plane (see :func:`mjxgrasp.candidates.support.support_plane_array`): removes faces resting
        on it and sets "down" for the ranking.
      finger_clearance: optional metres (>= 0, needs ``support``): jaw TCPs are raised
        where needed and hypotheses whose open fingertips still reach lower than this above
        the support are "blocked". Default None (no such check).

    Returns:
      :class:`BoxHypotheses` of ``O * B * 6 * 2`` (jaw) or ``O * B * 6`` (suction) rows,
      ordered object, box, face, orientation.
    """
    view = _check_args(boxes, gripper, viewpoint)
    plane = support_plane_array(support, boxes.frame)
    if finger_clearance is not None:
        if plane is None:
            fail("finger_clearance", "None unless a support is given", repr(finger_clearance))
        finger_clearance = float(float_array("finger_clearance", np.asarray(finger_clearance), (), np.float64))
        if finger_clearance < 0:
            fail("finger_clearance", "metres >= 0", finger_clearance)
    o, b = boxes.valid.shape
    normal, centre, h, edges, edge_half = _faces(boxes)
    reason = np.where(boxes.valid[..., None], _CODE["kept"], _CODE["padding"]).repeat(6, axis=-1)   # (O, B, 6)

    def reject(mask, name):
        reason[(reason == 0) & mask] = _CODE[name]

    if view is not None:
        reject(np.einsum("obfi,obfi->obf", view - centre, normal) <= 0, "not visible")
    reject(_occluded(boxes, centre + normal * OCCLUSION_TOLERANCE), "occluded")
    up = None if plane is None else plane[:3]
    if plane is not None:
        height = centre @ up + plane[3]
        reject((normal @ up < -_COS_DOWN) & (height < SUPPORT_TOLERANCE), "on support")
    down = -up if up is not None else (np.array([0.0, 0.0, -1.0]) if boxes.frame == "world" else None)
    approach = -normal
    area = 4.0 * edge_half[..., 0] * edge_half[..., 1]
    terms = _ranking_terms(boxes, centre, area, approach, down)
    source = np.stack(np.meshgrid(np.arange(o), np.arange(b), np.arange(6), indexing="ij"), -1)   # (O, B, 6, 3)
    if isinstance(gripper, SuctionCup):
        width = 2.0 * edge_half.min(axis=-1)
        reject(width < 2.0 * gripper.radius, "too small")
        position = _snapped(boxes, centre, normal, reason, gripper.radius).reshape(-1, 3)
        approach_rows = approach.reshape(-1, 3)
        rotation = frames_from_approach(np.where((reason == _CODE["padding"]).reshape(-1, 1), [0.0, 0.0, 1.0],
                                                 approach_rows))
        score = np.mean(terms, axis=0).reshape(-1)
        rows_reason, rows_width, rows_source = reason.reshape(-1), width.reshape(-1), source.reshape(-1, 3)
    else:
        position, rotation, rows_width, rows_reason, score, rows_source = _jaw_rows(
            gripper, plane if finger_clearance is not None else None, finger_clearance, centre, approach, h, edges,
            edge_half, reason, terms, source)
        approach_rows = rotation[:, :, 2]
    grasps = GraspSet(position, approach_rows, rotation, score, np.full((len(position), 2), np.nan),
                      rows_reason != _CODE["padding"], boxes.frame)
    return BoxHypotheses(grasps, rows_source[:, 0].astype(np.int32), rows_source[:, 1].astype(np.int32),
                         rows_source[:, 2].astype(np.int32), rows_width.astype(np.float32), rows_reason)


def _snapped(boxes: BoxSet, centre, normal, reason, radius: float) -> np.ndarray:
    """(O, B, 6, 3) face centres of kept faces moved onto the median surface under a cup of ``radius``."""
    out = centre.copy()
    for o, b, f in zip(*np.nonzero(reason == 0)):
        d = boxes.points[o][boxes.membership[o] == b] - centre[o, b, f]
        w = d @ normal[o, b, f]                                            # <= 0: under the face
        lateral = np.linalg.norm(d - w[:, None] * normal[o, b, f], axis=1)
        near = (lateral <= radius) & (w >= -SNAP_DEPTH)
        if near.any():
            out[o, b, f] += np.median(w[near]) * normal[o, b, f]
    return out


def _jaw_rows(gripper: ParallelJaw, plane, clearance, centre, approach, h, edges, edge_half, reason, terms, source):
    """Rows of the 2 jaw orientations per face (module docstring): positions, rotations, widths,
    reasons, scores, sources (``plane``: the support for the fingertip check, or None)."""
    x = edges                                                             # (O, B, 6, 2, 3)
    width = 2.0 * edge_half                                               # (O, B, 6, 2)
    z = np.broadcast_to(approach[..., None, :], x.shape)
    rot = np.stack([x, np.cross(z, x), z], axis=-1)                       # columns x, y, z
    depth = np.broadcast_to(np.minimum(0.5 * gripper.pad[0], h)[..., None], width.shape).copy()
    reason = np.broadcast_to(reason[..., None], width.shape).copy()
    reason[(reason == 0) & (width > gripper.stroke)] = _CODE["too wide"]
    if plane is not None:
        up = plane[:3]
        half = np.array([0.5 * gripper.stroke + gripper.pad[2] + gripper.finger_thickness,
                         0.5 * gripper.pad[1], 0.5 * gripper.pad[0]])
        reach = np.abs(np.einsum("...ij,i->...j", rot, up)) @ half          # how far the fingertips reach down
        face_height = centre @ up + plane[3]
        descent = -(approach @ up)                                         # height lost per metre of depth
        lowest = face_height[..., None] - descent[..., None] * depth - reach
        deficit = clearance - lowest
        rate = np.broadcast_to(descent[..., None], depth.shape)
        fix = np.where(rate > 1e-6, deficit / np.maximum(rate, 1e-6), np.inf)
        need = deficit > 0
        depth = np.where(need, depth - fix, depth)
        reason[(reason == 0) & need & (depth < 0)] = _CODE["blocked"]
        depth = np.maximum(depth, 0.0)
    position = centre[..., None, :] + approach[..., None, :] * depth[..., None]
    score = np.concatenate([np.broadcast_to(t[..., None], width.shape)[None] for t in terms]
                           + [(1.0 - width / gripper.stroke)[None]]).mean(axis=0)
    rows_source = np.broadcast_to(source[..., None, :], width.shape + (3,))
    return (position.reshape(-1, 3), rot.reshape(-1, 3, 3), width.reshape(-1), reason.reshape(-1),
            score.reshape(-1), rows_source.reshape(-1, 3))


def box_grasps(boxes: BoxSet, gripper, *, viewpoint=None, support=None,
               finger_clearance: float | None = None) -> GraspSet:
    """Grasp hypotheses from box faces for ``gripper``, filtered and ranked (module docstring).

    Args: as :func:`box_hypotheses`.

    Returns:
      The kept hypotheses as a compact :class:`GraspSet` in the boxes' frame, best first
      (baseline ranking), ready for :func:`mjxgrasp.trials.evaluate`.
    """
    hyp = box_hypotheses(boxes, gripper, viewpoint=viewpoint, support=support, finger_clearance=finger_clearance)
    return hyp.grasps.take(hyp.kept).compact()


def scene_box_grasps(scene, gripper, *, seed: int = 0, noise: bool = True, profile: str = "d435",
                     max_points: int = 2048, **decompose) -> tuple[BoxSet, BoxHypotheses]:
    """Box-derived candidates of a simulated scene, as a robot would get them from its camera:
    :func:`frame_box_grasps` on the overhead camera's depth, rendered with the D435 noise model
    (unless ``noise=False``, seeded by ``seed``) and its segmentation."""
    frame = scene.render_depth(scene.default_camera(profile), noise=DepthNoise() if noise else None, seed=seed)
    return frame_box_grasps(frame, gripper, seed=seed, max_points=max_points, **decompose)


def frame_box_grasps(frame, gripper, *, seed: int = 0, max_points: int = 2048,
                     **decompose) -> tuple[BoxSet, BoxHypotheses]:
    """Box-derived candidates of a segmented depth frame whose camera has a world pose.

    Each object's pixels (``frame.segmentation``) are back-projected to world points
    (:func:`mjxgrasp.candidates.boxes.object_points`, at most ``max_points`` each, drawn with
    ``seed``), completed down to the support (:func:`mjxgrasp.candidates.boxes.extrude_to_support`;
    the support is the plane fitted to the depth, :func:`mjxgrasp.fit_support_plane`) and
    decomposed into boxes (``decompose``: keywords of :func:`mjxgrasp.decompose_boxes`). The
    viewpoint is the camera's position; jaw fingertips keep :data:`FINGER_CLEARANCE` above the support.

    Returns:
      ``(boxes, hypotheses)``: the :class:`~mjxgrasp.candidates.boxes.BoxSet` (``labels`` = scene object
      indices) and every :class:`BoxHypotheses` row; ``hypotheses.grasps.take(hypotheses.kept)``
      are the kept grasps (world frame; ``.compact()`` orders them best first).
    """
    points = object_points(frame, max_points=max_points, seed=seed)
    if not points:
        fail("frame", "a frame with object pixels in its segmentation (a camera that sees the objects)",
             "no object pixels")
    pose = frame.camera.pose
    support = world_support(fit_support_plane(frame, seed=seed), pose)
    completed = [extrude_to_support(p, support) for p in points.values()]
    boxes = decompose_boxes(completed, labels=list(points), **decompose)
    hypotheses = box_hypotheses(boxes, gripper, viewpoint=pose[:3, 3], support=support,
                                finger_clearance=FINGER_CLEARANCE)
    return boxes, hypotheses
