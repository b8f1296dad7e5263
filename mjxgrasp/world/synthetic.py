"""Depth images of known geometry: analytic ray casting of boxes, cylinders and spheres.

Used for tests (the answer is known from geometry) and as the fixed image set of the
suction benchmark (``packaged_food_depth_scene``); the physics scenes of ``mjxgrasp demo`` are
:class:`mjxgrasp.Scene`. World frame: z up, metres.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources

import numpy as np

from .._checks import fail
from ..camera import Camera, DepthFrame

__all__ = ["Primitive", "render", "add_noise", "overhead_camera", "look_at", "packaged_food_depth_scene",
           "load_primitives"]

KINDS = ("box", "cylinder", "sphere")


def _rotation(yaw_deg: float, roll_deg: float) -> np.ndarray:
    """Rz(yaw) @ Rx(roll): roll first (90 degrees lays a cylinder's axis along -y), then yaw."""
    y, r = np.radians(yaw_deg), np.radians(roll_deg)
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    return rz @ rx


@dataclass(frozen=True)
class Primitive:
    """A solid of known geometry.

    Attributes:
      kind: "box" (size = 3 half extents), "cylinder" (size = radius, half height; axis
        along the local z) or "sphere" (size = radius). Metres.
      center: (3,) world position of the centre, metres.
      size: see ``kind``.
      yaw_deg, roll_deg: orientation, ``Rz(yaw) @ Rx(roll)``.
      support: True for the table / tray (segmentation -1).
    """

    kind: str
    center: tuple
    size: tuple
    yaw_deg: float = 0.0
    roll_deg: float = 0.0
    support: bool = False

    def __post_init__(self):
        if self.kind not in KINDS:
            fail("kind", f"one of {KINDS}", repr(self.kind))
        n = {"box": 3, "cylinder": 2, "sphere": 1}[self.kind]
        if len(self.size) != n or min(self.size) <= 0:
            fail("size", f"{n} positive dimensions (metres) for a {self.kind}", repr(self.size))

    @property
    def rotation(self) -> np.ndarray:
        return _rotation(self.yaw_deg, self.roll_deg)

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Ray parameters t (N,) of the first hit for rays ``origin + t * dirs`` (inf if none)."""
        r = self.rotation
        o = (np.asarray(origin) - np.asarray(self.center)) @ r
        d = dirs @ r
        with np.errstate(divide="ignore", invalid="ignore"):
            return getattr(self, "_" + self.kind)(o, d)

    def _box(self, o, d):
        h = np.asarray(self.size)
        t1, t2 = (-h - o) / d, (h - o) / d
        near = np.max(np.minimum(t1, t2), axis=-1)
        far = np.min(np.maximum(t1, t2), axis=-1)
        return np.where((far >= near) & (near > 0), near, np.inf)

    def _sphere(self, o, d):
        return _quadratic_near(np.sum(d * d, -1), 2 * np.sum(o * d, -1), np.sum(o * o, -1) - self.size[0] ** 2)

    def _cylinder(self, o, d):
        radius, hh = self.size
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        t_side = _quadratic_near(a, 2 * (o[..., 0] * d[:, 0] + o[..., 1] * d[:, 1]),
                                 o[..., 0] ** 2 + o[..., 1] ** 2 - radius ** 2)
        t_side = np.where(np.abs(o[..., 2] + t_side * d[:, 2]) <= hh, t_side, np.inf)
        best = t_side
        for cap in (-hh, hh):
            t = (cap - o[..., 2]) / d[:, 2]
            x, y = o[..., 0] + t * d[:, 0], o[..., 1] + t * d[:, 1]
            best = np.minimum(best, np.where((t > 0) & (x * x + y * y <= radius ** 2), t, np.inf))
        return best


def _quadratic_near(a, b, c):
    """Smallest positive root of a t^2 + b t + c = 0 (inf if none)."""
    disc = b * b - 4 * a * c
    s = np.sqrt(np.where(disc >= 0, disc, np.nan))
    t0, t1 = (-b - s) / (2 * a), (-b + s) / (2 * a)
    t = np.where(t0 > 0, t0, np.where(t1 > 0, t1, np.inf))
    return np.where(np.isfinite(t), t, np.inf)


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """4x4 camera-to-world pose of a camera at ``eye`` looking at ``target`` (x right, y down, z forward).

    ``up`` is the world direction that appears upwards in the image (default world +y).
    """
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(-np.asarray(up, float), z)
    if np.linalg.norm(x) < 1e-9:
        fail("up", "a direction not parallel to the viewing direction", repr(up))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = eye
    return pose


def overhead_camera(height: float = 0.6, width_px: int = 640, height_px: int = 480, f: float = 615.0,
                    target=(0.0, 0.0, 0.0)) -> Camera:
    """A camera ``height`` metres above ``target`` looking straight down.

    Defaults: 640x480 with f = 615 px, the intrinsics of a RealSense D435 depth stream
    aligned to its colour camera (about 55 x 43 degrees field of view).
    """
    t = np.asarray(target, float)
    pose = look_at(t + [0, 0, height], t)
    return Camera(f, f, (width_px - 1) / 2, (height_px - 1) / 2, width_px, height_px, pose)


def render(camera: Camera, primitives: list[Primitive]) -> tuple[DepthFrame, np.ndarray]:
    """Exact depth and segmentation of ``primitives`` seen by ``camera`` (which needs a pose).

    Returns:
      ``(frame, segmentation)``: depth in metres along the optical axis (0 where no
      surface is hit) and (H, W) int32 segmentation: index into the non-support
      primitives, -1 for support, -2 for nothing.
    """
    if camera.pose is None:
        fail("camera", "a camera with a pose (world geometry is rendered)", "pose=None")
    v, u = np.mgrid[0:camera.height, 0:camera.width].astype(np.float64)
    rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], -1)
    dirs = rays.reshape(-1, 3) @ camera.pose[:3, :3].T
    best = np.full(dirs.shape[0], np.inf)
    seg = np.full(dirs.shape[0], -2, np.int32)
    obj = 0
    for p in primitives:
        t = p.intersect(camera.pose[:3, 3], dirs)
        closer = t < best
        best = np.where(closer, t, best)
        seg = np.where(closer, -1 if p.support else obj, seg)
        obj += 0 if p.support else 1
    depth = np.where(np.isfinite(best), best, 0.0).reshape(camera.height, camera.width)
    return DepthFrame(depth.astype(np.float32), camera), seg.reshape(camera.height, camera.width)


def add_noise(frame: DepthFrame, sigma: float = 0.001, missing_fraction: float = 0.0, seed: int = 0) -> DepthFrame:
    """Gaussian axial noise (``sigma`` metres) and uniformly dropped pixels (set to 0), seeded."""
    rng = np.random.default_rng(seed)
    d = frame.depth + rng.normal(0.0, sigma, frame.depth.shape).astype(np.float32)
    d = np.where(frame.observed, np.maximum(d, 1e-6), 0.0)
    d[rng.random(d.shape) < missing_fraction] = 0.0
    return frame.with_depth(d.astype(np.float32))


def load_primitives(spec: dict) -> tuple[Camera, list[Primitive]]:
    """Camera and primitives from a scene dict (the format of ``scenes/*_depth.json``)."""
    cam = spec["camera"]
    camera = overhead_camera(cam["height"], cam["width_px"], cam["height_px"], cam["f"])
    return camera, [Primitive(**p) for p in spec["primitives"]]


def packaged_food_depth_scene(noise: bool = True, seed: int = 0) -> tuple[DepthFrame, np.ndarray]:
    """A fixed packaged-food tray of primitives (``scenes/packaged_food_depth.json``) seen from overhead.

    Objects with sizes of real products (yogurt and dessert cups, butter and jam portions,
    a milk carton, a sandwich box, a bottle, a flat pouch) on a tray. With ``noise``, 1 mm
    axial noise and 1% missing pixels (seeded). Returns ``(frame, segmentation)``.
    """
    spec = json.loads(resources.files("mjxgrasp.scenes").joinpath("packaged_food_depth.json").read_text())
    camera, prims = load_primitives(spec)
    frame, seg = render(camera, prims)
    if noise:
        frame = add_noise(frame, 0.001, 0.01, seed)
    return frame, seg
