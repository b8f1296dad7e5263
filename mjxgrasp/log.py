"""Logging to rerun: depth frames, quality maps and grasp candidates.

This is the only module of mjxgrasp that talks to rerun. ``rerun`` is imported inside
the functions that need it, so ``import mjxgrasp`` and the GPU paths work where the
rerun SDK is not installed; calling a logging function there raises an
:class:`ImportError` that says to ``pip install rerun-sdk``. Written against
rerun-sdk 0.41.

Entity layout (``camera`` = ``"world/camera"`` by default)::

    world                    ViewCoordinates RIGHT_HAND_Z_UP (static, set by recording())
    world/camera             Transform3D: camera-to-world pose (identity without a pose)
    world/camera/points      Points3D: observed pixels, camera frame, metres
    world/camera/image       Pinhole: intrinsics, camera_xyz = RDF (x right, y down, z forward)
    world/camera/image/depth DepthImage: (H, W) float32 metres (meter = 1.0)
    world/camera/image/quality  Image: (H, W, 3) uint8 viridis heat map of the quality map
    world/camera/image/grasps   Points2D: grasp pixels (u, v), coloured and labelled by rank
    world/grasps             Arrows3D: world-frame grasps
    world/camera/grasps      Arrows3D: camera-frame grasps (camera without a pose)

The pinhole sits on its own child entity ``<camera>/image`` because rerun treats the
pinhole entity and everything below it as 2-D image space: 3-D data (the point cloud,
camera-frame grasps) goes beside it, under ``<camera>``, where the camera pose places
it in the world.

Everything is logged at the stream's current time; set it with e.g.
``rec.set_time("frame", sequence=i)`` to put several frames on a timeline.

Colormap: scores and qualities are coloured with viridis (dark purple = low, yellow =
high), evaluated with the degree-6 polynomial fit of matplotlib's viridis by Matt Zucker
(CC0; within 5/255 of matplotlib's table); see :func:`viridis`.
"""

from __future__ import annotations

import numpy as np

from ._checks import fail, positive_number
from .camera import DepthFrame
from .grasps import GraspSet

__all__ = ["viridis", "blueprint", "recording", "log_depth_frame", "log_quality", "log_grasps",
           "log_suction"]

CAMERA = "world/camera"

# Polynomial coefficients c0..c6 (rows) of viridis for (r, g, b) (columns), t in [0, 1].
_VIRIDIS = np.array([
    [0.2777273272234177, 0.005407344544966578, 0.3340998053353061],
    [0.1050930431085774, 1.404613529898575, 1.384590162594685],
    [-0.3308618287255563, 0.214847559468213, 0.09509516302823659],
    [-4.634230498983486, -5.799100973351585, -19.33244095627987],
    [6.228269936347081, 14.17993336680509, 56.69055260068105],
    [4.776384997670288, -13.74514537774601, -65.35303263337234],
    [-5.435455855934631, 4.645852612178535, 26.3124352495832],
])


def _rerun():
    """Import rerun, or raise an ImportError that says how to install it."""
    try:
        import rerun as rr
    except ImportError as e:
        raise ImportError("mjxgrasp.log needs the rerun SDK (written for rerun-sdk 0.41), which could not be "
                          "imported: pip install rerun-sdk") from e
    return rr


def _check_rec(rec):
    rr = _rerun()
    if not isinstance(rec, rr.RecordingStream):
        fail("rec", "a rerun.RecordingStream (from mjxgrasp.log.recording())", type(rec).__name__)
    return rr


def _check_entity(name: str, entity) -> str:
    if not isinstance(entity, str) or not entity.strip("/"):
        fail(name, "a non-empty entity path string such as 'world/camera'", repr(entity))
    return entity.strip("/")


def viridis(values, vmin: float = 0.0, vmax: float = 1.0) -> np.ndarray:
    """Viridis colours of ``values`` scaled linearly from ``[vmin, vmax]`` to [0, 1].

    Values outside the range are clipped; NaN maps to black.

    Args:
      values: array of any shape (...), e.g. an (H, W) quality map or (N,) scores.
      vmin, vmax: the values shown as the darkest (purple) and brightest (yellow) colour;
        ``vmax > vmin``.

    Returns:
      (..., 3) uint8 RGB.
    """
    v = np.asarray(values, np.float64)
    if not (np.isfinite(vmin) and np.isfinite(vmax) and vmax > vmin):
        fail("vmin, vmax", "finite numbers with vmax > vmin", (vmin, vmax))
    nan = np.isnan(v)
    t = np.clip((np.where(nan, vmin, v) - vmin) / (vmax - vmin), 0.0, 1.0)[..., None]
    rgb = np.zeros(t.shape[:-1] + (3,))
    for c in _VIRIDIS[::-1]:  # Horner
        rgb = rgb * t + c
    rgb = np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)
    rgb[nan] = 0
    return rgb


def blueprint(camera_entity: str = CAMERA):
    """The default layout: a 3-D view of ``world`` beside 2-D views of depth and quality.

    The 3-D view shows everything under ``world`` except the depth image (its point cloud
    is already there as ``<camera>/points``). The 2-D views, rooted at the pinhole entity
    ``<camera>/image``, show the depth image or the quality heat map, each with the grasp
    pixels on top.

    Returns:
      a ``rerun.blueprint.Blueprint`` (pass it to ``rec.spawn(default_blueprint=...)`` or
      ``rec.send_blueprint(...)``; :func:`recording` sends it already).
    """
    _rerun()
    import rerun.blueprint as rrb

    cam = _check_entity("camera_entity", camera_entity)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="3D", origin="/world", contents=["+ /world/**", f"- /{cam}/image/depth"]),
            rrb.Vertical(
                rrb.Spatial2DView(name="depth", origin=f"/{cam}/image",
                                  contents=["+ $origin/depth", "+ $origin/grasps"]),
                rrb.Spatial2DView(name="quality", origin=f"/{cam}/image",
                                  contents=["+ $origin/quality", "+ $origin/grasps"]),
            ),
            column_shares=[2, 1],
        ),
        collapse_panels=False,
    )


def recording(application_id: str = "mjxgrasp", path=None, *, recording_id: str | None = None,
              camera_entity: str = CAMERA):
    """A new rerun recording stream with mjxgrasp's layout.

    The stream is a fresh ``rerun.RecordingStream`` (never rerun's global one). With a
    ``path`` it writes to that ``.rrd`` file: ``rec.flush()`` writes what is pending,
    ``rec.disconnect()`` (or the end of the process) finishes the file with its footer,
    which ``rerun.chunk.RrdReader(path).store()`` needs. Without
    one it buffers until a sink is attached (``rec.spawn()``, ``rec.connect_grpc()``,
    ``rec.save(...)``); the buffered data is forwarded to the sink.

    Sends the :func:`blueprint` layout and logs ``world`` as a right-handed, z-up frame
    (static).

    Args:
      application_id: rerun application id (groups recordings in the viewer).
      path: optional ``.rrd`` output path (str or ``os.PathLike``).
      recording_id: optional recording id (shared ids merge recordings in the viewer).
      camera_entity: the camera entity the layout's 2-D views follow.

    Returns:
      ``rerun.RecordingStream``.
    """
    rr = _rerun()
    if not isinstance(application_id, str) or not application_id:
        fail("application_id", "a non-empty string", repr(application_id))
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    bp = blueprint(camera_entity)
    if path is not None:
        rec.save(path, default_blueprint=bp)
    else:
        rec.send_blueprint(bp)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    return rec


def log_depth_frame(rec, frame: DepthFrame, entity: str = CAMERA, *, points: bool = True) -> None:
    """Log a depth frame with its camera.

    Logs (``<entity>`` = ``entity``):

    - ``<entity>``: ``Transform3D`` with the camera-to-world pose (translation in metres,
      rotation as 3x3 matrix); the identity when ``frame.camera.pose`` is None, so the
      camera frame is then the world frame.
    - ``<entity>/image``: ``Pinhole`` with ``image_from_camera`` = K (pixels),
      ``resolution`` = (W, H) and ``camera_xyz`` = RDF (x right, y down, z forward: the
      mjxgrasp camera frame).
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
    """
    rr = _check_rec(rec)
    if not isinstance(frame, DepthFrame):
        fail("frame", "an mjxgrasp.DepthFrame", type(frame).__name__)
    entity = _check_entity("entity", entity)
    cam = frame.camera
    pose = np.eye(4) if cam.pose is None else cam.pose
    rec.log(entity, rr.Transform3D(translation=pose[:3, 3].astype(np.float32),
                                   mat3x3=pose[:3, :3].astype(np.float32)))
    rec.log(f"{entity}/image", rr.Pinhole(image_from_camera=cam.K.astype(np.float32),
                                          resolution=[cam.width, cam.height],
                                          camera_xyz=rr.ViewCoordinates.RDF))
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
    if entity is None:
        entity = "world/grasps" if grasps.frame == "world" else f"{cam}/grasps"
    entity = _check_entity("entity", entity)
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
    from .suction import SuctionDetection

    if not isinstance(detection, SuctionDetection):
        fail("detection", "an mjxgrasp.SuctionDetection", type(detection).__name__)
    if np.shape(detection.quality) != frame.depth.shape:
        fail("detection", f"quality map of the frame's shape {frame.depth.shape} (run detect_suction with "
             "with_maps=True on this frame)", f"quality map of shape {np.shape(detection.quality)}")
    cam = _check_entity("camera_entity", camera_entity)
    log_depth_frame(rec, frame, cam)
    log_quality(rec, detection, f"{cam}/image/quality")
    log_grasps(rec, detection.grasps, length=length, camera_entity=cam)
