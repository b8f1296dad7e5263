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
    world/camera/image/segmentation  SegmentationImage: (H, W) uint16 class ids = segmentation
                             + 2 (0 nothing, 1 support, 2 + i object i), with its AnnotationContext
    world/grasps             Arrows3D: world-frame grasps
    world/camera/grasps      Arrows3D: camera-frame grasps (camera without a pose)
    world/scene/objects/<i>_<name>  Transform3D: body pose of object i (the only thing a
                             trajectory needs to update); Boxes3D / Ellipsoids3D / Cylinders3D /
                             Capsules3D / Mesh3D: its visible geoms in the body frame
    world/scene/support      the same archetypes: the support's geoms (table, tray, bin), world frame
    world/trials/<i>/...     trial i (GraspSet row) of log_trials, on its own timeline trial_<i>:
                             objects/<j>_<name>, support (as world/scene), gripper/<body>, tcp,
                             contacts, forces, phase, label (see log_trials)

The pinhole sits on its own child entity ``<camera>/image`` because rerun treats the
pinhole entity and everything below it as 2-D image space: 3-D data (the point cloud,
camera-frame grasps) goes beside it, under ``<camera>``, where the camera pose places
it in the world.

Everything is logged at the stream's current time; set it with e.g.
``rec.set_time("frame", sequence=i)`` to put several frames on a timeline. The one
exception is the scene geometry of :func:`log_scene`, static by default (it never
changes; its body transforms are logged at the current time). :func:`log_trials` puts
each trial on a timeline of its own (simulated time).

Colormap: scores and qualities are coloured with viridis (dark purple = low, yellow =
high), evaluated with the degree-6 polynomial fit of matplotlib's viridis by Matt Zucker
(CC0; within 5/255 of matplotlib's table); see :func:`viridis`.
"""

from __future__ import annotations

import numpy as np

from ._checks import fail, positive_number
from .camera import DepthFrame
from .grasps import GraspSet
from .outcomes import LABELS

__all__ = ["viridis", "blueprint", "recording", "log_depth_frame", "log_quality", "log_grasps",
           "log_suction", "log_scene", "log_segmentation", "log_trials", "log_outcomes", "log_boxes",
           "log_box_grasps", "object_entity", "SEGMENTATION_OFFSET", "VISIBLE_GEOM_GROUPS", "FORCE_SCALE"]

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

    cam = _check_entity("camera_entity", camera_entity)
    return rrb.Blueprint(
        rrb.Horizontal(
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
    from .candidates.suction import SuctionDetection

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

_DEFAULT_GEOM_RGBA = np.array([0.5, 0.5, 0.5, 1.0], np.float32)   # MuJoCo's default: a material's colour shows
PLANE_HALF_SIZE = 1.0    # m: half extent drawn for an infinite MuJoCo plane (size 0)


def _geom_rgba(model, g: int) -> np.ndarray:
    """The colour MuJoCo draws geom ``g`` with: its rgba, or its material's where rgba is the default."""
    rgba = np.asarray(model.geom_rgba[g], np.float32)
    mat = int(model.geom_matid[g])
    if mat >= 0 and np.array_equal(rgba, _DEFAULT_GEOM_RGBA):
        rgba = np.asarray(model.mat_rgba[mat], np.float32)
    return rgba


def _quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(rotation, np.float64).reshape(-1))
    return q


def _quat_matrix(q_wxyz) -> np.ndarray:
    import mujoco

    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q_wxyz, np.float64))
    return m.reshape(3, 3)


def _xyzw(q_wxyz) -> np.ndarray:
    q = np.asarray(q_wxyz, np.float64).reshape(-1, 4)
    return q[:, [1, 2, 3, 0]].astype(np.float32)


def _mesh_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (V, 3) of a triangle mesh (rerun shades meshes with them)."""
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 0, normals / np.maximum(length, 1e-30), [0.0, 0.0, 1.0])


def _log_geoms(rr, rec, path: str, model, geoms, static: bool) -> list[str]:
    """Log geoms ``[(geom id, position (3,), rotation quat wxyz (4,))]`` (poses in the entity's
    frame) at ``path``, one batch per archetype; returns the names of the archetypes logged."""
    import mujoco

    T = mujoco.mjtGeom
    solid = rr.components.FillMode.Solid
    batches = {k: {"size": [], "pos": [], "quat": [], "rgba": []}
               for k in ("box", "ellipsoid", "cylinder", "capsule")}
    mesh_v, mesh_f, mesh_n, mesh_c, n_vert = [], [], [], [], 0
    for g, pos, quat in geoms:
        kind, size = int(model.geom_type[g]), np.asarray(model.geom_size[g], np.float64)
        rgba = np.clip(np.round(_geom_rgba(model, g) * 255), 0, 255).astype(np.uint8)
        if kind in (T.mjGEOM_BOX, T.mjGEOM_PLANE):
            half = size.copy() if kind == T.mjGEOM_BOX else np.array(
                [size[0] or PLANE_HALF_SIZE, size[1] or PLANE_HALF_SIZE, 0.0])
            key, size = "box", half
        elif kind in (T.mjGEOM_SPHERE, T.mjGEOM_ELLIPSOID):
            key, size = "ellipsoid", (np.full(3, size[0]) if kind == T.mjGEOM_SPHERE else size)
        elif kind == T.mjGEOM_CYLINDER:
            key, size = "cylinder", size[:2]
        elif kind == T.mjGEOM_CAPSULE:
            key, size = "capsule", size[:2]
            # rerun's capsule starts at its origin and runs along +z: move it back by half its length.
            pos = pos - _quat_matrix(quat)[:, 2] * size[1]
        elif kind == T.mjGEOM_MESH:
            mid = int(model.geom_dataid[g])
            va, vn = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
            fa, fn = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
            local = np.asarray(model.mesh_vert[va:va + vn], np.float64)
            faces = np.asarray(model.mesh_face[fa:fa + fn], np.int64)
            verts = local @ _quat_matrix(quat).T + pos
            mesh_v.append(verts)
            mesh_f.append(faces + n_vert)
            mesh_n.append(_mesh_normals(verts, faces))
            mesh_c.append(np.repeat(rgba[None], vn, axis=0))
            n_vert += vn
            continue
        else:
            import warnings

            warnings.warn(f"mjxgrasp.log.log_scene: geom {model.geom(g).name or g!r} of type "
                          f"{T(kind).name} is not drawn (only primitives and meshes are)", stacklevel=3)
            continue
        b = batches[key]
        b["size"].append(size)
        b["pos"].append(pos)
        b["quat"].append(quat)
        b["rgba"].append(rgba)
    logged = []
    for key, b in batches.items():
        if not b["size"]:
            continue
        size = np.array(b["size"], np.float32)
        pose = dict(quaternions=_xyzw(b["quat"]), colors=np.array(b["rgba"]), fill_mode=solid)
        centres = np.array(b["pos"], np.float32)
        if key == "box":
            arch = rr.Boxes3D(half_sizes=size, centers=centres, **pose)
        elif key == "ellipsoid":
            arch = rr.Ellipsoids3D(half_sizes=size, centers=centres, **pose)
        elif key == "cylinder":
            arch = rr.Cylinders3D(radii=size[:, 0], lengths=2 * size[:, 1], centers=centres, **pose)
        else:
            arch = rr.Capsules3D(radii=size[:, 0], lengths=2 * size[:, 1], translations=centres, **pose)
        rec.log(path, arch, static=static)
        logged.append(type(arch).__name__)
    if mesh_v:
        rec.log(path, rr.Mesh3D(vertex_positions=np.concatenate(mesh_v).astype(np.float32),
                                triangle_indices=np.concatenate(mesh_f).astype(np.uint32),
                                vertex_normals=np.concatenate(mesh_n).astype(np.float32),
                                vertex_colors=np.concatenate(mesh_c)), static=static)
        logged.append("Mesh3D")
    return logged


def object_entity(scene, i: int, entity: str = SCENE) -> str:
    """The entity path of object ``i`` of ``scene`` in :func:`log_scene`'s layout:
    ``<entity>/objects/<i>_<name>`` (the name escaped for rerun)."""
    rr = _rerun()
    entity = _check_entity("entity", entity)
    return f"{entity}/objects/{i}_{rr.escape_entity_path_part(scene.objects[i].name)}"


def log_scene(rec, scene, entity: str = SCENE, *, static: bool = True) -> dict[str, list[str]]:
    """Log a scene's geometry as rerun 3-D primitives with their poses.

    The source is the compiled MuJoCo model at rest (``scene.render_model``),
    so what is drawn is exactly what is simulated and rendered: every geom of a visible
    group (:data:`VISIBLE_GEOM_GROUPS` = 0 primitives and support, 2 visual meshes; not 3,
    the collision hulls of mesh objects) whose colour is not fully transparent, in its
    MuJoCo colour (geom rgba, or its material's).

    Logs (``<entity>`` = ``entity``):

    - ``<entity>/objects/<i>_<name>`` for object ``i`` (see :func:`object_entity`):
      ``Transform3D`` of the body pose in the world (translation m, quaternion), logged at
      the stream's current time, so that a trajectory moves the object by logging only a
      new ``Transform3D`` here (e.g. ``rr.Transform3D(translation=p, quaternion=q)`` on
      a rollout timeline). Its geoms are logged on the same entity, in the body frame.
    - ``<entity>/support``: the geoms of every other body (the table, tray or bin: what
      :attr:`DepthFrame.segmentation` calls -1), in the world frame, no transform.

    Geoms are grouped by archetype, one batch per entity, each instance with its own
    centre and rotation (rerun quaternions are x, y, z, w; MuJoCo's are w, x, y, z):

    ===========================  ====================================================
    MuJoCo geom                  rerun archetype
    ===========================  ====================================================
    box (size = half extents)    ``Boxes3D`` half_sizes = size, solid
    plane                        ``Boxes3D`` half sizes (sx, sy, 0); an infinite plane
                                 (size 0) is drawn 2 m wide
    sphere, ellipsoid            ``Ellipsoids3D`` half_sizes = (r, r, r) or size
    cylinder (radius, half h.)   ``Cylinders3D`` radii = r, lengths = 2 h, centred
    capsule (radius, half l.)    ``Capsules3D`` radii = r, lengths = 2 l (the
                                 translation is the centre of the -z cap: rerun's
                                 capsule starts at its origin)
    mesh                         ``Mesh3D`` of ``model.mesh_vert`` / ``mesh_face``
                                 placed in the entity frame (MuJoCo re-centres meshes
                                 and offsets the geom), vertex colours and normals
    ===========================  ====================================================

    Height fields and SDF geoms are not drawn (a warning says so).

    Args:
      rec: a ``rerun.RecordingStream``.
      scene: a :class:`mjxgrasp.world.scene.Scene`.
      entity: the scene's root entity (default ``"world/scene"``).
      static: log the geometry (not the transforms) as static data, shown on every
        timeline; pass False to log it at the current time, e.g. to put several scenes
        on one timeline.

    Returns:
      {entity path: [archetype names]} of what was logged (objects without a visible geom
      get their transform and an empty list).
    """
    rr = _check_rec(rec)
    from .world.scene import Scene

    if not isinstance(scene, Scene):
        fail("scene", "an mjxgrasp.world.scene.Scene", type(scene).__name__)
    entity = _check_entity("entity", entity)
    model, data = scene.render_model
    body_object = {model.body(f"object{i}_{o.name}").id: i for i, o in enumerate(scene.objects)}
    per_object: dict[int, list] = {i: [] for i in range(len(scene.objects))}
    support = []
    for g in range(model.ngeom):
        if int(model.geom_group[g]) not in VISIBLE_GEOM_GROUPS or _geom_rgba(model, g)[3] <= 0:
            continue
        body = int(model.geom_bodyid[g])
        if body in body_object:   # body frame: MuJoCo's compiled geom pose relative to its body
            per_object[body_object[body]].append((g, np.asarray(model.geom_pos[g], np.float64),
                                                  np.asarray(model.geom_quat[g], np.float64)))
        else:                     # world frame
            support.append((g, np.asarray(data.geom_xpos[g], np.float64), _quat_wxyz(data.geom_xmat[g])))
    out = {}
    for body, i in body_object.items():
        path = object_entity(scene, i, entity)
        rec.log(path, rr.Transform3D(translation=data.xpos[body].astype(np.float32),
                                     quaternion=rr.Quaternion(xyzw=_xyzw(data.xquat[body])[0])))
        out[path] = _log_geoms(rr, rec, path, model, per_object[i], static)
    out[f"{entity}/support"] = _log_geoms(rr, rec, f"{entity}/support", model, support, static)
    return out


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

TRIALS = "world/trials"
FORCE_SCALE = 0.001      # m of arrow per N of contact force drawn by log_trials (the Franka's 70 N: 7 cm)
TCP_AXIS_LENGTH = 0.03   # m: the TCP's axes drawn by log_trials
_LABEL_COLORS = {"held": (40, 170, 70), "dropped": (255, 140, 0), "invalid": (150, 150, 150)}
_CONTACT_COLOR = np.array([255, 220, 0], np.uint8)
_FORCE_COLOR = np.array([230, 40, 40], np.uint8)


def _send_poses(rr, rec, path: str, index, poses: np.ndarray) -> None:
    """Send world poses (n, 7) (position m, quaternion w, x, y, z) as Transform3D columns at ``index``."""
    rec.send_columns(path, indexes=[index], columns=rr.Transform3D.columns(
        translation=poses[:, :3].astype(np.float32), quaternion=_xyzw(poses[:, 3:])))


def _log_gripper_geoms(rr, rec, base: str, model, bodies) -> list[str]:
    """Log the visible geoms of each gripper body at ``<base>/gripper/<body name>`` (body frame, at the
    current time); returns the body entity paths."""
    paths = []
    for b in bodies:
        path = f"{base}/gripper/{rr.escape_entity_path_part(model.body(int(b)).name)}"
        geoms = [(g, np.asarray(model.geom_pos[g], np.float64), np.asarray(model.geom_quat[g], np.float64))
                 for g in np.flatnonzero(model.geom_bodyid == b)
                 if int(model.geom_group[g]) in VISIBLE_GEOM_GROUPS and _geom_rgba(model, g)[3] > 0]
        _log_geoms(rr, rec, path, model, geoms, False)
        paths.append(path)
    return paths


def log_trials(rec, scene, traces, entity: str = TRIALS, *, gripper=None, every: int = 5,
               force_scale: float = FORCE_SCALE) -> None:
    """Log recorded trials (:func:`mjxgrasp.trials.trace.record_trials`), each on its own timeline.

    Trial ``i`` (its GraspSet row, ``TrialTrace.index``) goes on the timeline ``trial_<i>``
    (simulated time: durations in seconds from the trial's start) under ``<entity>/<i>``
    (``<base>``); nothing of it is static, so timeline ``trial_<i>`` shows trial ``i`` only:

    - ``<base>/objects/<j>_<name>``, ``<base>/support``: the scene's geometry as in
      :func:`log_scene` (at t = 0), then a ``Transform3D`` of object ``j`` per logged step;
    - ``<base>/gripper/<body name>`` (only with ``gripper``): the visible geoms of each
      gripper body in its body frame (at t = 0), then its ``Transform3D`` per logged step;
    - ``<base>/tcp``: ``TransformAxes3D`` (:data:`TCP_AXIS_LENGTH`, x closing, z approach)
      and the TCP's ``Transform3D`` per logged step;
    - ``<base>/contacts``: ``Points3D``, the gripper-object contact points (world, m) per
      logged step (an empty batch where there are none);
    - ``<base>/forces``: ``Arrows3D`` from each contact point, the force the gripper exerts
      on the object there (normal and friction), ``force_scale`` metres per newton;
    - ``<base>/phase``: ``TextDocument``, the phase name (``trials.protocol.Phase.NAMES``) at each
      phase change (not subsampled);
    - ``<base>/label``: ``TextLog``, the final label at the trace's last time; green held,
      orange dropped, grey invalid.

    Logged steps are every ``every``-th snapshot and the last one. The geometry is logged
    with ``rec.log`` at t = 0 of the trial's timeline, so it also lands at the stream's
    current time on the other timelines in use (``log_time``, any set with
    ``rec.set_time``, which are left as they are); everything else is sent with
    ``rec.send_columns`` on the trial's timeline only.

    Args:
      rec: a ``rerun.RecordingStream``.
      scene: the :class:`mjxgrasp.Scene` the traces were recorded in.
      traces: :class:`~mjxgrasp.trials.trace.TrialTrace` of distinct rows.
      entity: root entity of the trials (default ``"world/trials"``, inside the 3-D view
        of :func:`blueprint`).
      gripper: the gripper the traces were recorded with, to draw it; None draws the TCP only.
      every: log every ``every``-th step (>= 1; 5 = every 10 ms at the 2 ms timestep).
      force_scale: arrow length per newton in metres (> 0).
    """
    rr = _check_rec(rec)
    from .world.scene import Scene
    from .trials.trace import TrialTrace
    from .trials.protocol import Phase

    if not isinstance(scene, Scene):
        fail("scene", "an mjxgrasp.world.scene.Scene", type(scene).__name__)
    entity = _check_entity("entity", entity)
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        fail("every", "an integer >= 1", repr(every))
    force_scale = positive_number("force_scale", force_scale)
    traces = list(traces)
    if not all(isinstance(t, TrialTrace) and t.object_poses.shape[1] == len(scene.objects) for t in traces):
        fail("traces", f"mjxgrasp.trials.trace.TrialTrace objects of a scene with {len(scene.objects)} objects",
             [type(t).__name__ for t in traces])
    rows = [t.index for t in traces]
    if len(set(rows)) != len(rows):
        fail("traces", "traces of distinct rows (one timeline each)", f"rows {rows}")
    if gripper is not None:
        from .trials.model import trial_model

        model, names = trial_model(scene, gripper)
        wrist = model.body(names["wrist"]).id
    for trace in traces:
        base, timeline = f"{entity}/{trace.index}", f"trial_{trace.index}"
        if gripper is not None and not (np.all(trace.gripper_body < model.nbody)
                                        and np.all(model.body_rootid[trace.gripper_body] == wrist)):
            fail("gripper", "the gripper the traces were recorded with", f"bodies {trace.gripper_body.tolist()}")
        rec.set_time(timeline, duration=0.0)
        log_scene(rec, scene, base, static=False)
        rec.log(f"{base}/tcp", rr.TransformAxes3D(TCP_AXIS_LENGTH))
        bodies = _log_gripper_geoms(rr, rec, base, model, trace.gripper_body) if gripper is not None else []
        rec.disable_timeline(timeline)
        n = len(trace)
        end = trace.time[-1] if n else 0.0
        rec.send_columns(f"{base}/label", indexes=[rr.TimeColumn(timeline, duration=[end])],
                         columns=rr.TextLog.columns(text=[trace.label],
                                                    color=[_LABEL_COLORS[trace.label.split(":")[0]]]))
        if n == 0:
            continue
        steps = np.arange(0, n, every)
        if steps[-1] != n - 1:
            steps = np.append(steps, n - 1)
        at = rr.TimeColumn(timeline, duration=trace.time[steps])
        _send_poses(rr, rec, f"{base}/tcp", at, trace.tcp_pose[steps])
        for j in range(len(scene.objects)):
            _send_poses(rr, rec, object_entity(scene, j, base), at, trace.object_poses[steps, j])
        for k, path in enumerate(bodies):
            _send_poses(rr, rec, path, at, trace.gripper_poses[steps, k])
        offsets = trace.contact_offsets
        contact = np.concatenate([np.arange(offsets[k], offsets[k + 1]) for k in steps])
        counts = np.diff(offsets)[steps]
        points = trace.contact_pos[contact].astype(np.float32)
        rec.send_columns(f"{base}/contacts", indexes=[at], columns=rr.Points3D.columns(
            positions=points, colors=np.tile(_CONTACT_COLOR, (len(points), 1))).partition(counts))
        rec.send_columns(f"{base}/forces", indexes=[at], columns=rr.Arrows3D.columns(
            origins=points, vectors=(force_scale * trace.contact_force[contact]).astype(np.float32),
            colors=np.tile(_FORCE_COLOR, (len(points), 1))).partition(counts))
        change = np.flatnonzero(np.diff(trace.phase, prepend=-1))
        rec.send_columns(f"{base}/phase", indexes=[rr.TimeColumn(timeline, duration=trace.time[change])],
                         columns=rr.TextDocument.columns(text=[Phase.NAMES[p] for p in trace.phase[change]]))


def log_outcomes(rec, grasps: GraspSet, outcomes, entity: str = "world/outcomes", *, length: float = 0.05) -> None:
    """Log labelled grasps: ``entity`` gets ``Arrows3D``, one per valid grasp, as in
    :func:`log_grasps` (tip at the contact point, along the approach, ``length`` metres),
    coloured by label (green held, orange dropped, grey invalid) and labelled
    ``"row i: <label>"`` (with the robustness where computed)."""
    rr = _check_rec(rec)
    if not isinstance(grasps, GraspSet):
        fail("grasps", "an mjxgrasp.GraspSet", type(grasps).__name__)
    if len(outcomes) != len(grasps):
        fail("outcomes", f"one outcome per grasp ({len(grasps)})", f"{len(outcomes)} outcomes")
    length = positive_number("length", length)
    rows = np.flatnonzero(grasps.valid)
    names = outcomes.names
    colors = np.array([_LABEL_COLORS[LABELS[outcomes.label[i]]] for i in rows], np.uint8).reshape(-1, 3)
    robust = outcomes.robustness
    labels = [f"row {i}: {names[i]}" + (f" (robust {robust[i]:.2f})" if robust is not None else "") for i in rows]
    vectors = (length * grasps.approach[rows]).astype(np.float32).reshape(-1, 3)
    rec.log(_check_entity("entity", entity), rr.Arrows3D(vectors=vectors, origins=grasps.position[rows] - vectors,
                                                         colors=colors, labels=labels))


def _box_colors(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours for box indices (golden-ratio hues)."""
    import colorsys

    return np.array([[round(255 * c) for c in colorsys.hsv_to_rgb((0.61803 * i) % 1.0, 0.65, 0.95)]
                     for i in range(n)], np.uint8).reshape(-1, 3)


def _frame_entity(entity: str | None, frame: str, name: str, camera_entity: str) -> str:
    """``entity``, or by default ``world/<name>`` for world-frame data and ``<camera>/<name>``
    for camera-frame data (drawn in the camera's frame)."""
    if entity is None:
        entity = f"world/{name}" if frame == "world" else f"{_check_entity('camera_entity', camera_entity)}/{name}"
    return _check_entity("entity", entity)


def log_boxes(rec, boxes, entity: str | None = None, *, camera_entity: str = CAMERA) -> None:
    """Log a :class:`mjxgrasp.BoxSet`: each object's boxes and its points coloured by box.

    Logs, for every object (``<entity>/object_<label>``; default entity ``world/boxes``, or
    ``<camera_entity>/boxes`` for a BoxSet in the camera frame):

    - ``.../boxes``: ``Boxes3D`` of its valid boxes (centres, half-sizes, orientations as
      quaternions; metres in the BoxSet's frame), labelled ``"box j"``, colour of box j;
    - ``.../points``: ``Points3D`` of its points, each in the colour of its box.
    """
    from .candidates.boxes import BoxSet

    rr = _check_rec(rec)
    if not isinstance(boxes, BoxSet):
        fail("boxes", "an mjxgrasp.BoxSet", type(boxes).__name__)
    base = _frame_entity(entity, boxes.frame, "boxes", camera_entity)
    colors = _box_colors(boxes.valid.shape[1])
    for o in range(boxes.n_objects):
        path = f"{base}/object_{boxes.labels[o]}"
        rows = np.flatnonzero(boxes.valid[o])
        quats = np.concatenate([_xyzw(_quat_wxyz(boxes.rotations[o, b])) for b in rows]) if len(rows) else np.zeros((0, 4))
        rec.log(f"{path}/boxes", rr.Boxes3D(centers=boxes.centres[o, rows], half_sizes=boxes.half_extents[o, rows],
                                            quaternions=quats, colors=colors[rows], labels=[f"box {b}" for b in rows]))
        member = boxes.membership[o]
        kept = member >= 0
        rec.log(f"{path}/points", rr.Points3D(boxes.points[o, kept], colors=colors[member[kept]], radii=0.001))


def log_box_grasps(rec, grasps: GraspSet, entity: str | None = None, *, length: float = 0.04,
                   camera_entity: str = CAMERA) -> None:
    """Log ranked grasp hypotheses as gripper frames coloured by rank (viridis: best yellow, last purple).

    Default entity: ``world/box_grasps``, or ``<camera_entity>/box_grasps`` for camera-frame grasps.

    ``<entity>/approach``: ``Arrows3D`` along each valid grasp's approach ending at its TCP
    (``length`` metres), labelled ``"rank i"``; ``<entity>/closing``: ``LineStrips3D`` of
    ``length`` metres through the TCP along the closing direction (the frame's x), same colour.
    Ranks follow the score (best first).
    """
    rr = _check_rec(rec)
    if not isinstance(grasps, GraspSet):
        fail("grasps", "an mjxgrasp.GraspSet", type(grasps).__name__)
    length = positive_number("length", length)
    base = _frame_entity(entity, grasps.frame, "box_grasps", camera_entity)
    g = grasps.compact()
    n = len(g)
    colors = viridis(1.0 - np.arange(n) / max(n - 1, 1)).reshape(-1, 3)
    vectors = (length * g.approach).astype(np.float32).reshape(-1, 3)
    rec.log(f"{base}/approach", rr.Arrows3D(vectors=vectors, origins=(g.position - vectors).reshape(-1, 3),
                                            colors=colors, labels=[f"rank {i}" for i in range(n)]))
    half = 0.5 * length * g.rotation[:, :, 0]
    strips = np.stack([g.position - half, g.position + half], axis=1).astype(np.float32)
    rec.log(f"{base}/closing", rr.LineStrips3D(list(strips), colors=colors))
