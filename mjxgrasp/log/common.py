"""Shared pieces of the rerun logging: the rerun import, argument checks, the viridis colormap,
the blueprint and recordings."""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from .._checks import fail
from ..files import atomic_path


CAMERA = "world/camera"
SCENE = "world/scene"
SEGMENTATION_OFFSET = 2          # class id = DepthFrame.segmentation + 2: 0 nothing, 1 support, 2 + i object i
VISIBLE_GEOM_GROUPS = (0, 2)     # MuJoCo geom groups drawn by log_scene (3 = collision hulls, not drawn)
IMAGE_PLANE_DISTANCE = 0.1       # m: where rerun draws the camera frustum's image plane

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
    """The default layout: a 3-D view of ``world`` beside 2-D views of depth, quality and segmentation.

    The 3-D view shows everything under ``world`` (scene geometry, camera frustum, point
    cloud, grasps, the quality heat map on the image plane) except the depth image (its
    point cloud is already there as ``<camera>/points``) and the segmentation (it would
    cover the quality map on the image plane). The 2-D views, rooted at the pinhole entity
    ``<camera>/image``, show the depth image, the quality heat map or the segmentation,
    each with the grasp pixels on top.

    Returns:
      a ``rerun.blueprint.Blueprint`` (pass it to ``rec.spawn(default_blueprint=...)`` or
      ``rec.send_blueprint(...)``; :func:`recording` sends it already).
    """
    _rerun()
    import rerun.blueprint as rrb

    return rrb.Blueprint(scene_views(camera_entity), collapse_panels=False)


def scene_views(camera_entity: str = CAMERA):
    """The container of :func:`blueprint`'s views (to place among other views or tabs)."""
    import rerun.blueprint as rrb

    cam = _check_entity("camera_entity", camera_entity)
    return rrb.Horizontal(
        rrb.Spatial3DView(name="3D", origin="/world", contents=["+ /world/**", f"- /{cam}/image/depth",
                                                                  f"- /{cam}/image/segmentation"]),
        rrb.Vertical(
            rrb.Spatial2DView(name="depth", origin=f"/{cam}/image",
                              contents=["+ $origin/depth", "+ $origin/grasps"]),
            rrb.Spatial2DView(name="quality", origin=f"/{cam}/image",
                              contents=["+ $origin/quality", "+ $origin/grasps"]),
            rrb.Spatial2DView(name="segmentation", origin=f"/{cam}/image",
                              contents=["+ $origin/segmentation", "+ $origin/grasps"]),
        ),
        column_shares=[2, 1],
        name="scene",
    )


def recording(application_id: str = "mjxgrasp", path=None, *, recording_id: str | None = None,
              camera_entity: str = CAMERA, layout=None):
    """A new rerun recording stream with mjxgrasp's layout.

    The stream is a fresh ``rerun.RecordingStream`` (never rerun's global one). With a
    ``path`` it writes to that ``.rrd`` file as it goes: ``rec.flush()`` writes what is pending,
    ``rec.disconnect()`` (or the end of the process) finishes the file with its footer,
    which ``rerun.chunk.RrdReader(path).store()`` needs; a process killed before that leaves a
    partial file, so to replace a file only once the recording is whole use
    :func:`saved_recording`. Without
    one it buffers until a sink is attached (``rec.spawn()``, ``rec.connect_grpc()``,
    ``rec.save(...)``); the buffered data is forwarded to the sink.

    Sends the :func:`blueprint` layout and logs ``world`` as a right-handed, z-up frame
    (static).

    Args:
      application_id: rerun application id (groups recordings in the viewer).
      path: optional ``.rrd`` output path (str or ``os.PathLike``).
      recording_id: optional recording id (shared ids merge recordings in the viewer).
      camera_entity: the camera entity the layout's 2-D views follow.
      layout: another ``rerun.blueprint.Blueprint`` to send instead of :func:`blueprint`'s.

    Returns:
      ``rerun.RecordingStream``.
    """
    rr = _rerun()
    if not isinstance(application_id, str) or not application_id:
        fail("application_id", "a non-empty string", repr(application_id))
    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    bp = blueprint(camera_entity) if layout is None else layout
    if path is not None:
        rec.save(path, default_blueprint=bp)
    else:
        rec.send_blueprint(bp)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    return rec


@contextmanager
def saved_recording(path, application_id: str = "mjxgrasp", **options):
    """``with saved_recording(path) as rec:`` a :func:`recording` that is written to a temporary
    file beside ``path`` and replaces ``path`` only when the block ends without an error (a killed
    or failed run leaves the previous file as it was: :func:`mjxgrasp.files.atomic_path`);
    ``options`` as :func:`recording`'s."""
    with atomic_path(path) as tmp:
        rec = recording(application_id, tmp, **options)
        try:
            yield rec
        finally:
            rec.disconnect()
