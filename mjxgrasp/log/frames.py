"""Depth frames, quality maps, grasp candidates and segmentation images."""

from __future__ import annotations

import numpy as np

from .._checks import fail, positive_number
from ..camera import DepthFrame
from ..grasps import GraspSet

from .boxes import _frame_entity
from .common import CAMERA, IMAGE_PLANE_DISTANCE, SEGMENTATION_OFFSET, _check_entity, _check_rec, viridis


def log_depth_frame(rec, frame: DepthFrame, entity: str = CAMERA, *, points: bool = True,
                    image_plane_distance: float = IMAGE_PLANE_DISTANCE) -> None:
    """Log a depth frame with its camera.

    Logs (``<entity>`` = ``entity``):

    - ``<entity>``: ``Transform3D`` with the camera-to-world pose (translation in metres,
      rotation as 3x3 matrix); the identity when ``frame.camera.pose`` is None, so the
      camera frame is then the world frame.
    - ``<entity>/image``: ``Pinhole`` with ``image_from_camera`` = K (pixels),
      ``resolution`` = (W, H), ``camera_xyz`` = RDF (x right, y down, z forward: the
      mjxgrasp camera frame) and ``image_plane_distance``; rerun draws the camera frustum
      from it in 3-D, with the image plane (and the images under ``<entity>/image``) that
      far in front of the camera.
    - ``<entity>/image/depth``: ``DepthImage`` (H, W) float32 metres, ``meter`` = 1.0;
      missing pixels (0, NaN, inf) are written as 0 (rerun's "no depth").
    - ``<entity>/points`` (with ``points``): ``Points3D`` (M, 3) float32 camera-frame
      metres of the observed pixels (:meth:`DepthFrame.points`); white where
      ``frame.allowed``, grey where the mask excludes them (e.g. the support plane).

    Args:
      rec: a ``rerun.RecordingStream`` (see :func:`recording`).
      frame: the :class:`DepthFrame`.
      entity: camera entity path.
      points: also log the point cloud.
      image_plane_distance: metres (> 0) from the camera to the frustum's image plane;
        the default 0.1 m suits table-top scenes seen from 0.4-1 m.
    """
    rr = _check_rec(rec)
    if not isinstance(frame, DepthFrame):
        fail("frame", "an mjxgrasp.DepthFrame", type(frame).__name__)
    entity = _check_entity("entity", entity)
    image_plane_distance = positive_number("image_plane_distance", image_plane_distance)
    cam = frame.camera
    pose = np.eye(4) if cam.pose is None else cam.pose
    rec.log(entity, rr.Transform3D(translation=pose[:3, 3].astype(np.float32),
                                   mat3x3=pose[:3, :3].astype(np.float32)))
    rec.log(f"{entity}/image", rr.Pinhole(image_from_camera=cam.K.astype(np.float32),
                                          resolution=[cam.width, cam.height],
                                          camera_xyz=rr.ViewCoordinates.RDF,
                                          image_plane_distance=image_plane_distance))
    observed = frame.observed
    rec.log(f"{entity}/image/depth", rr.DepthImage(np.where(observed, frame.depth, 0).astype(np.float32),
                                                   meter=1.0))
    if points:
        allowed = frame.allowed[observed]  # row-major, the order of frame.points()
        colors = np.where(allowed[:, None], np.uint8(230), np.uint8(110)).astype(np.uint8)
        rec.log(f"{entity}/points", rr.Points3D(frame.points(), colors=np.repeat(colors, 3, axis=1)))


def log_quality(rec, detection_or_map, entity: str = f"{CAMERA}/image/quality", *, vmin: float = 0.0,
                vmax: float = 1.0) -> None:
    """Log a quality (or score) map as a viridis heat map image.

    Logs ``entity``: ``Image`` (H, W, 3) uint8 RGB, :func:`viridis` of the map scaled
    from ``[vmin, vmax]`` (default [0, 1], the range of the suction quality ``Q`` and
    score ``S``); NaN is black. Put it under the pinhole entity (``<camera>/image/...``)
    so it lines up with the depth image and shows on the camera's image plane in 3-D.

    Args:
      rec: a ``rerun.RecordingStream``.
      detection_or_map: a :class:`~mjxgrasp.SuctionDetection` (its ``quality`` is logged)
        or an (H, W) array.
      entity: entity path of the image.
      vmin, vmax: values mapped to the ends of the colormap.
    """
    rr = _check_rec(rec)
    entity = _check_entity("entity", entity)
    q = getattr(detection_or_map, "quality", detection_or_map)
    q = np.asarray(q)
    if q.ndim != 2 or q.size == 0 or q.dtype.kind not in "fiu":
        fail("detection_or_map", "a SuctionDetection with maps or a non-empty (H, W) numeric array "
             "(detect_suction(..., with_maps=True))", f"array of shape {q.shape} and dtype {q.dtype}")
    rec.log(entity, rr.Image(viridis(q, vmin, vmax)))


def log_grasps(rec, grasps: GraspSet, entity: str | None = None, *, length: float = 0.05,
               camera_entity: str = CAMERA, score_range: tuple[float, float] | None = (0.0, 1.0)) -> None:
    """Log the valid grasps as arrows that end at their contact points.

    Logs:

    - ``entity`` (default ``"world/grasps"`` for world-frame grasps, ``<camera>/grasps``
      for camera-frame ones, so that they land where the camera's transform puts them):
      ``Arrows3D``, one per valid grasp, best first; origin = ``position - length *
      approach``, vector = ``length * approach`` (metres, in the grasps' frame), so each
      arrow points along the approach and its tip is the contact point. Colour =
      :func:`viridis` of the score over ``score_range``; label ``"rank i: score"``.
    - ``<camera>/image/grasps``: ``Points2D`` at the pixels ``uv`` (column, row) of the
      grasps that have one, with the same colours and labels (drawn over the 2-D views).

    An empty set logs empty batches, which clears earlier grasps at this time.

    Args:
      rec: a ``rerun.RecordingStream``.
      grasps: a :class:`GraspSet` (padding rows are skipped).
      entity: entity path of the arrows, or None for the default above.
      length: arrow length in metres (> 0).
      camera_entity: the camera entity (see :func:`log_depth_frame`).
      score_range: (low, high) scores mapped to the ends of the colormap; None = the
        range of the valid scores.
    """
    rr = _check_rec(rec)
    if not isinstance(grasps, GraspSet):
        fail("grasps", "an mjxgrasp.GraspSet", type(grasps).__name__)
    length = positive_number("length", length)
    cam = _check_entity("camera_entity", camera_entity)
    entity = _frame_entity(entity, grasps.frame, "grasps", cam)
    g = grasps.compact()
    score = g.score.astype(np.float64)
    if score_range is None:
        lo, hi = (float(score.min()), float(score.max())) if len(g) else (0.0, 1.0)
        if hi <= lo:
            lo, hi = lo - 0.5, lo + 0.5
    else:
        try:
            lo, hi = (float(s) for s in score_range)
        except (TypeError, ValueError):
            fail("score_range", "None or a pair (low, high)", repr(score_range))
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            fail("score_range", "finite (low, high) with high > low", repr(score_range))
    finite = np.isfinite(score)
    colors = viridis(np.where(finite, score, np.where(score > 0, hi, lo)), lo, hi)
    labels = [f"rank {i}: {s:.3f}" for i, s in enumerate(score)]
    vectors = (length * g.approach).astype(np.float32)
    origins = (g.position - vectors).astype(np.float32)
    rec.log(entity, rr.Arrows3D(vectors=vectors.reshape(-1, 3), origins=origins.reshape(-1, 3),
                                colors=colors.reshape(-1, 3), labels=labels))
    has_px = np.all(np.isfinite(g.uv), axis=1)
    rec.log(f"{cam}/image/grasps", rr.Points2D(g.uv[has_px].reshape(-1, 2), colors=colors[has_px].reshape(-1, 3),
                                               labels=[labels[i] for i in np.flatnonzero(has_px)]))


def log_suction(rec, frame: DepthFrame, detection, *, camera_entity: str = CAMERA, length: float = 0.05) -> None:
    """Log one suction detection: depth frame, quality heat map and grasp arrows.

    :func:`log_depth_frame` at ``camera_entity``, :func:`log_quality` of
    ``detection.quality`` at ``<camera>/image/quality`` and :func:`log_grasps` of
    ``detection.grasps`` (``world/grasps`` or ``<camera>/grasps``).

    Args:
      rec: a ``rerun.RecordingStream``.
      frame: the :class:`DepthFrame` the detection ran on.
      detection: its :class:`~mjxgrasp.SuctionDetection`, with maps (the default of
        :func:`~mjxgrasp.detect_suction`).
      camera_entity: camera entity path.
      length: grasp arrow length in metres.
    """
    _check_rec(rec)
    if not isinstance(frame, DepthFrame):
        fail("frame", "an mjxgrasp.DepthFrame", type(frame).__name__)
    from ..candidates.suction import SuctionDetection

    if not isinstance(detection, SuctionDetection):
        fail("detection", "an mjxgrasp.SuctionDetection", type(detection).__name__)
    if np.shape(detection.quality) != frame.depth.shape:
        fail("detection", f"quality map of the frame's shape {frame.depth.shape} (run detect_suction with "
             "with_maps=True on this frame)", f"quality map of shape {np.shape(detection.quality)}")
    cam = _check_entity("camera_entity", camera_entity)
    log_depth_frame(rec, frame, cam)
    log_quality(rec, detection, f"{cam}/image/quality")
    log_grasps(rec, detection.grasps, length=length, camera_entity=cam)


# ---- scenes ---------------------------------------------------------------------------------------


def log_segmentation(rec, frame: DepthFrame, entity: str = f"{CAMERA}/image/segmentation", *,
                     names=None, colors=None) -> None:
    """Log a rendered frame's segmentation as a rerun ``SegmentationImage``.

    Class ids are ``frame.segmentation + SEGMENTATION_OFFSET`` (offset 2; rerun class ids
    are unsigned): 0 = "nothing" (-2, no geometry hit; drawn transparent), 1 = "support"
    (-1), ``2 + i`` = object ``i``.

    Logs ``entity``: ``SegmentationImage`` (H, W) uint16 class ids, and an
    ``AnnotationContext`` that labels them ("nothing", "support", then ``names[i]`` or
    ``"object i"``) and colours them (``colors[i]`` for objects when given, else rerun's
    automatic colours per class id). Put it under the pinhole entity
    (``<camera>/image/...``) so it lines up with the depth image.

    Args:
      rec: a ``rerun.RecordingStream``.
      frame: a :class:`DepthFrame` with ``segmentation`` (from ``Scene.render_depth``).
      entity: entity path of the image.
      names: optional object names in index order, e.g. ``[o.name for o in scene.objects]``;
        at least as many as the segmentation's largest object index + 1.
      colors: optional (n, 3) or (n, 4) object colours, floats in [0, 1] (e.g.
        ``[o.rgba for o in scene.objects]``) or uint8.
    """
    rr = _check_rec(rec)
    if not isinstance(frame, DepthFrame):
        fail("frame", "an mjxgrasp.DepthFrame", type(frame).__name__)
    if frame.segmentation is None:
        fail("frame", "a DepthFrame with a segmentation (Scene.render_depth)", "segmentation=None")
    entity = _check_entity("entity", entity)
    seg = np.asarray(frame.segmentation, np.int64)
    if seg.size and (seg.min() < -SEGMENTATION_OFFSET or seg.max() > np.iinfo(np.uint16).max - SEGMENTATION_OFFSET):
        fail("frame", f"segmentation values in [-2, {np.iinfo(np.uint16).max - SEGMENTATION_OFFSET}]",
             f"values in [{seg.min()}, {seg.max()}]")
    n = int(seg.max()) + 1 if seg.size else 0
    if names is not None:
        if isinstance(names, str) or not all(isinstance(x, str) for x in names):
            fail("names", "a sequence of object names (str)", repr(names))
        names = list(names)
        if len(names) < n:
            fail("names", f"at least {n} names (the segmentation has object index {n - 1})", f"{len(names)}")
        n = len(names)
    if colors is not None:
        c = np.asarray(colors)
        if c.ndim != 2 or c.shape[1] not in (3, 4) or len(c) < n or c.dtype.kind not in "fiu":
            fail("colors", f"an (n >= {n}, 3 or 4) array of colours", f"array of shape {c.shape}")
        c = np.clip(np.round(c * 255), 0, 255) if c.dtype.kind == "f" else np.clip(c, 0, 255)
        colors = c.astype(np.uint8)
        n = max(n, len(colors))
    infos = [rr.AnnotationInfo(id=0, label="nothing", color=(0, 0, 0, 0)),
             rr.AnnotationInfo(id=1, label="support", color=(128, 128, 128))]
    for i in range(n):
        label = names[i] if names is not None and i < len(names) else f"object {i}"
        color = tuple(int(x) for x in colors[i]) if colors is not None else None
        infos.append(rr.AnnotationInfo(id=i + SEGMENTATION_OFFSET, label=label, color=color))
    rec.log(entity, rr.AnnotationContext(infos))
    rec.log(entity, rr.SegmentationImage((seg + SEGMENTATION_OFFSET).astype(np.uint16)))


# ---- trials ---------------------------------------------------------------------------------------
