"""Shape templates of grasps from a depth frame or a point cloud (seed 001), on the kernels of
:mod:`mjxgrasp.kernels.templates`.

:func:`extract_templates` takes the grasps of a :class:`~mjxgrasp.GraspSet` and one view of the
scene: a :class:`~mjxgrasp.DepthFrame` with a mask of the object's pixels, or
:func:`extract_from_points` a point cloud with the viewpoint it was seen from (its depth, for the
empty / occluded test, is the cloud splatted into a virtual camera at the viewpoint). Each grasp
gives ``spec.angles`` templates, turned about its heightmap axis. :func:`hull_face_grasps` gives
the paper's candidates: one per face of the object points' convex hull.

The view's points are padded to a power of two (at least 1,024) and the templates to a multiple of
the batch, so a kernel compiles once per size bucket.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .._checks import bool_array, fail, int_at_least, positive_number
from ..camera import Camera, DepthFrame, transform_points
from ..grasps import GraspSet

__all__ = ["TemplateSpec", "Templates", "extract_templates", "extract_from_points", "hull_face_grasps", "pixel_segments",
           "splat_depth", "templates_by_object"]


@dataclass(frozen=True)
class TemplateSpec:
    """How templates are sampled and compared.

    Attributes:
      n: cells per side (the paper's n x n raster).
      cell: cell size, m (20 x 5 mm: a 10 cm square, the size of a gripper's footprint).
      reach: how far along the heightmap axis, either side of the grasp point, the template
        looks, m (points further below are ignored, higher ones are clipped).
      margin: depth tolerance of the empty / occluded test, m (a few sensor noise sigmas).
      angles: templates per grasp, at ``2 pi k / angles`` about the heightmap axis.
      w_surface, w_other: the distance's weights for cell pairs with / without a surface cell.
    """

    n: int = 20
    cell: float = 0.005
    reach: float = 0.05
    margin: float = 0.004
    angles: int = 4
    w_surface: float = 1.0
    w_other: float = 0.25

    def __post_init__(self):
        for name in ("n", "angles"):
            object.__setattr__(self, name, int_at_least(name, getattr(self, name), 1))
        for name in ("cell", "reach", "margin", "w_surface", "w_other"):
            object.__setattr__(self, name, positive_number(name, getattr(self, name)))
        if self.w_surface < self.w_other:
            fail("w_surface", f"a weight >= w_other ({self.w_other}): surface cells count most", repr(self.w_surface))

    def angle_values(self) -> np.ndarray:
        """(angles,) radians."""
        return 2 * np.pi * np.arange(self.angles) / self.angles

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("n", "cell", "reach", "margin", "angles", "w_surface", "w_other")}


@dataclass(frozen=True)
class Templates:
    """T templates (``spec.angles`` per grasp, grasp-major).

    Attributes:
      heights: (T, n, n) float32 metres along the heightmap axis (kernels.templates).
      types: (T, n, n) int8 cell types (``kernels.templates.SURFACE`` ...).
      origin: (T, 3) template frame origins (the grasp points), m.
      rotation: (T, 3, 3) template frames (columns x, y, z = heightmap axis).
      grasp: (T,) int64 row of the GraspSet each template was taken at.
      spec: the :class:`TemplateSpec`.
    """

    heights: np.ndarray
    types: np.ndarray
    origin: np.ndarray
    rotation: np.ndarray
    grasp: np.ndarray
    spec: TemplateSpec = field(default_factory=TemplateSpec)

    def __len__(self) -> int:
        return len(self.heights)

    def take(self, rows) -> "Templates":
        rows = np.asarray(rows, np.int64)
        return Templates(self.heights[rows], self.types[rows], self.origin[rows], self.rotation[rows],
                         self.grasp[rows], self.spec)

    @classmethod
    def concatenate(cls, parts, spec: TemplateSpec) -> "Templates":
        """The templates of ``parts`` (of one spec) in grasp order (stable)."""
        parts = list(parts)
        if not parts:
            n = spec.n
            return cls(np.zeros((0, n, n), np.float32), np.zeros((0, n, n), np.int8), np.zeros((0, 3)),
                       np.zeros((0, 3, 3)), np.zeros(0, np.int64), spec)
        joined = cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                       ("heights", "types", "origin", "rotation", "grasp")), spec)
        return joined.take(np.argsort(joined.grasp, kind="stable"))


def bucket(n: int, minimum: int) -> int:
    """The padded size of ``n`` items: the next power of two, at least ``minimum`` (one compile per bucket)."""
    return max(minimum, 1 << max(0, int(np.ceil(np.log2(max(n, 1))))))


def _pad(a: np.ndarray, n: int, value=0) -> np.ndarray:
    out = np.full((n,) + a.shape[1:], value, a.dtype)
    out[:len(a)] = a
    return out


@lru_cache(maxsize=None)
def _kernel(spec: TemplateSpec):
    """The jitted extraction of ``spec`` (one per spec; JAX compiles it once per shape)."""
    import jax

    from ..kernels import templates as kt

    return jax.jit(lambda *args: kt.extract(*args, n=spec.n, cell=spec.cell, reach=spec.reach, margin=spec.margin))


#: Templates extracted per kernel call batch (kernels.templates.extract's batch_size).
BATCH = 64


def _near_any(points: np.ndarray, centres: np.ndarray, spec: TemplateSpec) -> np.ndarray:
    """(P,) bool: the points within a template's reach of any of the grasp points ``centres`` (the
    raster's half diagonal and the reach), the only ones a template can see."""
    radius = spec.n * spec.cell / np.sqrt(2) + spec.reach
    near = np.zeros(len(points), bool)
    block = max(1024, (1 << 22) // max(1, len(centres)))             # about 100 MB of differences at a time
    for start in range(0, len(points), block):
        chunk = np.asarray(points[start:start + block], np.float64)
        d2 = np.min(np.sum((chunk[:, None, :] - centres[None, :, :]) ** 2, axis=-1), axis=1, initial=np.inf)
        near[start:start + block] = d2 <= radius ** 2
    return near


def _extract(points, is_object, camera: Camera, depth, grasps: GraspSet, spec: TemplateSpec,
             rotations: bool = True) -> Templates:
    """The templates of the valid rows of ``grasps`` from world ``points`` (P, 3) seen by ``camera``
    (at ``spec.angles`` angles each, or at angle 0 only without ``rotations``)."""
    import jax.numpy as jnp

    from ..kernels import templates as kt

    rows = np.flatnonzero(grasps.valid)
    origin, rotation = kt.template_frames(jnp.asarray(grasps.position[rows], jnp.float32),
                                          jnp.asarray(grasps.approach[rows], jnp.float32),
                                          jnp.asarray(grasps.rotation[rows, :, 0], jnp.float32),
                                          jnp.asarray(spec.angle_values() if rotations else [0.0], jnp.float32))
    t = len(origin)
    padded = bucket(t, 8) if t <= BATCH else -(-t // BATCH) * BATCH
    near = _near_any(points, grasps.position[rows], spec)
    points, is_object = np.asarray(points)[near], np.asarray(is_object)[near]
    p = bucket(len(points), 1024)
    world_to_camera = np.linalg.inv(camera.pose) if camera.pose is not None else np.eye(4)
    frames = np.tile(np.eye(3, dtype=np.float32), (padded, 1, 1))           # padding: identity frames
    frames[:t] = np.asarray(rotation)
    heights, types = _kernel(spec)(
        jnp.asarray(_pad(np.asarray(points, np.float32), p)), jnp.asarray(_pad(np.asarray(is_object, bool), p, False)),
        jnp.asarray(_pad(np.ones(len(points), bool), p, False)), jnp.asarray(_pad(np.asarray(origin), padded)),
        jnp.asarray(frames), jnp.asarray(camera.intrinsics, jnp.float32), jnp.asarray(world_to_camera, jnp.float32),
        jnp.asarray(np.nan_to_num(depth, nan=0.0, posinf=0.0), jnp.float32))
    return Templates(np.asarray(heights)[:t], np.asarray(types)[:t], np.asarray(origin, np.float64),
                     np.asarray(rotation, np.float64), np.repeat(rows, spec.angles if rotations else 1), spec)


def extract_templates(frame: DepthFrame, grasps: GraspSet, object_mask, spec: TemplateSpec | None = None,
                      *, rotations: bool = True) -> Templates:
    """Templates of ``grasps``' valid rows from ``frame``: its observed pixels are the points, those of
    ``object_mask`` ((H, W) bool, e.g. ``frame.segmentation == i``) the object's. The grasps are in
    the frame's ``world`` (camera with a pose) or camera frame, as the candidate generators give them.
    ``rotations``: ``spec.angles`` templates per grasp (candidates); False: one, at the grasp's own
    closing axis (a library entry: the executed grasp)."""
    spec = spec or TemplateSpec()
    if not isinstance(frame, DepthFrame):
        fail("frame", "an mjxgrasp.DepthFrame", type(frame).__name__)
    if not isinstance(grasps, GraspSet):
        fail("grasps", "an mjxgrasp.GraspSet", type(grasps).__name__)
    mask = bool_array("object_mask", object_mask, frame.depth.shape)
    observed = frame.observed
    points = transform_points(frame.camera.pose, frame.points())
    return _extract(points, mask[observed], frame.camera, frame.depth, grasps, spec, rotations)


def templates_by_object(frame: DepthFrame, grasps: GraspSet, objects, spec: TemplateSpec | None = None,
                        *, rotations: bool = True) -> Templates:
    """Templates of ``grasps``' valid rows, each typed against its own object: ``objects`` (N,) int, the
    segment of ``frame.segmentation`` the grasp is on, or -1 where unknown (then the object is what
    ``frame.mask`` allows, the points left by support removal, or every observed point)."""
    spec = spec or TemplateSpec()
    objects = np.asarray(objects, np.int64)
    if objects.shape != (len(grasps),):
        fail("objects", f"one segment per grasp ({len(grasps)},)", f"shape {objects.shape}")
    if frame.segmentation is None and np.any(objects >= 0):
        fail("objects", "-1 everywhere for a frame without a segmentation", f"segments {np.unique(objects).tolist()}")
    parts = []
    for segment in np.unique(objects[grasps.valid]):
        mask = frame.segmentation == segment if segment >= 0 else frame.allowed & frame.observed
        parts.append(extract_templates(frame, grasps.masked(objects == segment), mask, spec, rotations=rotations))
    return Templates.concatenate(parts, spec)


def pixel_segments(frame: DepthFrame, grasps: GraspSet) -> np.ndarray:
    """(N,) the segment of ``frame.segmentation`` under each grasp's pixel (``uv``), -1 where the frame
    has none, the grasp has no pixel, or the pixel shows the support."""
    out = np.full(len(grasps), -1, np.int64)
    if frame.segmentation is None:
        return out
    uv = np.round(np.nan_to_num(grasps.uv, nan=-1.0)).astype(np.int64)
    h, w = frame.segmentation.shape
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h) & grasps.valid
    out[inside] = np.maximum(frame.segmentation[uv[inside, 1], uv[inside, 0]], -1)
    return out


def _look_at(viewpoint: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera-to-world pose at ``viewpoint`` looking at ``target`` (camera z forward, y down)."""
    z = target - viewpoint
    z = z / np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    pose[:3, 3] = viewpoint
    return pose


def splat_depth(points: np.ndarray, camera: Camera) -> np.ndarray:
    """(H, W) depth of world ``points`` (P, 3) seen by ``camera``: the nearest point per pixel (0: none)."""
    p = transform_points(np.linalg.inv(camera.pose), points)
    z = p[:, 2]
    ok = z > 0
    u = np.round(camera.fx * p[ok, 0] / z[ok] + camera.cx).astype(np.int64)
    v = np.round(camera.fy * p[ok, 1] / z[ok] + camera.cy).astype(np.int64)
    inside = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    depth = np.full(camera.height * camera.width, np.inf)
    np.minimum.at(depth, v[inside] * camera.width + u[inside], z[ok][inside])
    depth[~np.isfinite(depth)] = 0.0
    return depth.reshape(camera.height, camera.width).astype(np.float32)


def extract_from_points(points, is_object, viewpoint, grasps: GraspSet, spec: TemplateSpec | None = None,
                        *, pixels: int = 256, rotations: bool = True) -> Templates:
    """Templates of ``grasps`` from a world point cloud ``points`` (P, 3) m, ``is_object`` (P,) bool,
    seen from ``viewpoint`` (3,) m: the cloud splatted into a ``pixels`` x ``pixels`` virtual camera
    at the viewpoint, looking at the cloud's centre and just wide enough to hold it, gives the
    depth of the empty / occluded test. Splatting leaves holes where the cloud is sparser than the
    virtual pixels; cells behind a hole count as occluded (unknown), never as empty. ``rotations``
    as :func:`extract_templates`'."""
    spec = spec or TemplateSpec()
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0 or not np.all(np.isfinite(points)):
        fail("points", "a non-empty (P, 3) array of finite metres", f"shape {points.shape}")
    is_object = bool_array("is_object", is_object, (len(points),))
    viewpoint = np.asarray(viewpoint, np.float64)
    if viewpoint.shape != (3,) or not np.all(np.isfinite(viewpoint)):
        fail("viewpoint", "a finite (3,) position in metres", f"{viewpoint!r}")
    centre = points.mean(axis=0)
    pose = _look_at(viewpoint, centre)
    local = transform_points(np.linalg.inv(pose), points)
    if np.any(local[:, 2] <= 0):
        fail("viewpoint", "a point that sees the cloud in front of it", f"{viewpoint.tolist()} (points behind it)")
    half = np.max(np.abs(local[:, :2] / local[:, 2:3])) * 1.05
    f = (pixels / 2) / half
    camera = Camera(f, f, (pixels - 1) / 2, (pixels - 1) / 2, pixels, pixels, pose=pose)
    return _extract(points, is_object, camera, splat_depth(points, camera), grasps, spec, rotations)


def hull_face_grasps(points) -> GraspSet:
    """The paper's candidate grasps: one per face of the convex hull of the object's ``points``
    (P, 3) m, at the face's centroid, approaching along the face's inward normal, the closing axis
    along the face's first edge (templates turn about the axis anyway)."""
    import trimesh

    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 4:
        fail("points", "an (P, 3) array of at least 4 points spanning a volume", f"shape {points.shape}")
    hull = trimesh.convex.convex_hull(points)
    corners = hull.vertices[hull.faces]                                      # (F, 3, 3)
    approach = -hull.face_normals
    edge = corners[:, 1] - corners[:, 0]
    x = edge - np.sum(edge * approach, axis=1, keepdims=True) * approach
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    rotation = np.stack([x, np.cross(approach, x), approach], axis=-1)
    return GraspSet(position=corners.mean(axis=1), rotation=rotation)
