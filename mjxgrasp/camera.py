"""Pinhole cameras and depth frames."""

from __future__ import annotations

import numbers
import warnings
import reprlib
from dataclasses import dataclass, field

import numpy as np

from ._checks import bool_array, fail, float_array, positive_number

__all__ = ["Camera", "DepthFrame", "transform_points", "transform_directions", "MIN_DEPTH", "MAX_DEPTH",
           "implausible_depth", "unit_hint"]

MIN_DEPTH = 0.05
"""Smallest plausible median depth of a frame, metres (see :func:`implausible_depth`)."""
MAX_DEPTH = 20.0
"""Largest plausible median depth of a frame, metres (see :func:`implausible_depth`)."""
DEPTH_RANGE = f"a median valid depth within {MIN_DEPTH:g}..{MAX_DEPTH:g} m (what depth cameras see)"
_UNITS = {1e-6: "micrometres", 1e-3: "millimetres", 1e3: "kilometres"}


def implausible_depth(depth: np.ndarray) -> tuple[float, float | None] | None:
    """Is this depth image in metres at all? The median of its valid pixels against the sensors' range.

    Depth cameras see from a few centimetres to some tens of metres: Intel RealSense D405
    0.07-0.5 m, D435 about 0.1-10 m, Azure Kinect 0.25-5.5 m, Zivid 2 0.3-1.2 m, Photoneo
    PhoXi up to 3.8 m, Stereolabs ZED 2 0.3-20 m; industrial lidars reach farther, but no
    suction cup is grasped at 20 m (a 2 cm cup would cover under 1 px). The median of the
    valid (finite, > 0) pixels must therefore lie within [``MIN_DEPTH``, ``MAX_DEPTH``] =
    [0.05, 20] m; the median, not every pixel, so that stray far returns and sensor noise
    do not matter. Outside that range the image holds other units: millimetres read as
    metres put a 0.6 m scene at 600 m, a depth scale 1000x too small puts it at 0.6 mm.

    Args:
      depth: (H, W) float, metres as given; 0, NaN and inf are missing.

    Returns:
      ``None`` when plausible (or when no pixel is valid: the caller reports that), else
      ``(median, factor)``: the median valid depth in metres, and the power of 1000 that
      brings it into range (1e-3 for millimetres read as metres), or ``None`` if none does.
    """
    valid = depth[np.isfinite(depth) & (depth > 0)]
    if valid.size == 0:
        return None
    median = float(np.median(valid))
    if MIN_DEPTH <= median <= MAX_DEPTH:
        return None
    fits = [f for f in (1e-3, 1e3, 1e-6, 1e6, 1e-9, 1e9) if MIN_DEPTH <= median * f <= MAX_DEPTH]
    return median, (fits[0] if fits else None)


def unit_hint(median: float, factor: float | None) -> str:
    """Words for the unit mistake that :func:`implausible_depth` found, e.g. "median 600 m (x0.001 = 0.6 m:
    millimetres?)"."""
    if factor is None:
        return f"median {median:.4g} m (no power of 1000 brings it into range)"
    unit = _UNITS.get(factor, f"units of {1 / factor:g} m")
    return f"median {median:.4g} m (x{factor:g} = {median * factor:.3g} m: {unit}?)"


def _array(name: str, value) -> np.ndarray:
    """``np.asarray(value)``; a ragged nested list is a ValueError naming ``name``."""
    try:
        return np.asarray(value)
    except (ValueError, TypeError):
        fail(name, "a rectangular array (rows of equal length)", reprlib.repr(value))


def _rigid_pose(pose) -> np.ndarray:
    """Check a 4x4 homogeneous rigid transform (orthonormal rotation, det +1)."""
    m = float_array("pose", _array("pose", pose), (4, 4), np.float64)
    r = m[:3, :3]
    if not np.allclose(m[3], [0, 0, 0, 1], atol=1e-6) or not np.allclose(r.T @ r, np.eye(3), atol=1e-4) \
            or np.linalg.det(r) < 0:
        fail("pose", "a 4x4 rigid transform (orthonormal rotation with det +1, last row 0 0 0 1)",
             np.array2string(m, precision=3))
    return m


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole depth camera.

    Attributes:
      fx, fy: focal lengths in pixels (> 0).
      cx, cy: principal point in pixels; pixel (u, v) = (column, row) has its centre at
        integer coordinates. A calibrated camera's principal point sits within a few percent
        of its image's centre; a crop moves it, and a crop that leaves out the optical axis puts
        it off the image (a warning, which also catches intrinsics of another resolution). More
        than one image size off the image (``-width <= cx <= 2 width``, the same for ``cy``) is
        an error: no crop of a sensor's image a quarter of its size or more puts it there, and
        swapped or normalised values and intrinsics of a much larger image do.
      width, height: image size in pixels.
      pose: (4, 4) float64 camera-to-world transform, or ``None`` (grasps then stay in
        the camera frame). Camera frame: x right, y down, z forward (optical axis).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    pose: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self):
        for name in ("fx", "fy"):
            object.__setattr__(self, name, positive_number(name, getattr(self, name)))
        for name in ("width", "height"):
            value = getattr(self, name)
            integral = isinstance(value, numbers.Integral) or (isinstance(value, float) and value.is_integer())
            if isinstance(value, bool) or not integral or value < 1:
                fail(name, "a positive integer number of pixels", repr(value))
            object.__setattr__(self, name, int(value))
        for name, size in (("cx", self.width), ("cy", self.height)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
                fail(name, "a finite number (pixels)", repr(value))
            if not -size <= value <= 2 * size:
                fail(name, f"a principal point near the image, {-size:g} <= {name} <= {2 * size:g} px (about "
                     f"{size / 2:g} for a centred lens; intrinsics of another resolution or normalised?)", repr(value))
            if not -0.5 <= value <= size - 0.5:
                warnings.warn(f"{name}: the principal point {value:g} px lies off the {size}-pixel image (a crop that "
                              "leaves out the optical axis? else intrinsics of another resolution)", stacklevel=3)
            object.__setattr__(self, name, float(value))
        if self.pose is not None:
            object.__setattr__(self, "pose", _rigid_pose(self.pose))

    def _key(self) -> tuple:
        return (self.fx, self.fy, self.cx, self.cy, self.width, self.height)

    def __eq__(self, other) -> bool:
        """Equal intrinsics, image size and pose (both None, or the same 4x4 values)."""
        if not isinstance(other, Camera) or self._key() != other._key():
            return False
        if self.pose is None or other.pose is None:
            return self.pose is None and other.pose is None
        return bool(np.array_equal(self.pose, other.pose))

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def intrinsics(self) -> np.ndarray:
        """(4,) float32 ``(fx, fy, cx, cy)``."""
        return np.array([self.fx, self.fy, self.cx, self.cy], np.float32)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def with_pose(self, pose) -> "Camera":
        """The same intrinsics with another camera-to-world ``pose`` (4, 4)."""
        return Camera(self.fx, self.fy, self.cx, self.cy, self.width, self.height, pose)

    def to_dict(self) -> dict:
        """JSON-ready dict (the format of ``CAMERA.json`` for the CLI)."""
        d = {k: getattr(self, k) for k in ("fx", "fy", "cx", "cy", "width", "height")}
        if self.pose is not None:
            d["pose"] = self.pose.tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Camera":
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        if not isinstance(d, dict):
            fail("camera", "a JSON object with fx, fy, cx, cy, width, height[, pose]", type(d).__name__)
        known = {"fx", "fy", "cx", "cy", "width", "height", "pose"}
        unknown = sorted(set(d) - known)
        if unknown:
            fail("camera", f"only the keys {sorted(known)}", f"unknown keys {unknown}")
        missing = sorted({"fx", "fy", "cx", "cy", "width", "height"} - set(d))
        if missing:
            fail("camera", "the keys fx, fy, cx, cy, width, height", f"missing {missing}")
        return cls(**d)


def transform_points(pose: np.ndarray | None, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (..., 3) points; ``None`` is the identity."""
    if pose is None:
        return points
    return points @ pose[:3, :3].T.astype(points.dtype) + pose[:3, 3].astype(points.dtype)


def transform_directions(pose: np.ndarray | None, vectors: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) direction vectors by a 4x4 transform's rotation; ``None`` is the identity."""
    if pose is None:
        return vectors
    return vectors @ pose[:3, :3].T.astype(vectors.dtype)


@dataclass(frozen=True)
class DepthFrame:
    """A depth image with its camera.

    Attributes:
      depth: (H, W) float32 metres along the optical axis; 0, NaN or +inf = missing.
        Negative depth is rejected, and so is a median valid depth outside
        [``MIN_DEPTH``, ``MAX_DEPTH``] = [0.05, 20] m (other units than metres; see
        :func:`implausible_depth`). Integer images (e.g. 16-bit millimetres) must be
        converted first (``mjxgrasp.io.load_depth`` does this with a depth scale).
      camera: the :class:`Camera` that took it; ``(camera.height, camera.width) == depth.shape``.
      mask: optional (H, W) bool, pixels that may hold grasps (True = allowed).
      segmentation: optional (H, W) int32 ground truth of rendered frames: object index,
        -1 for the support, -2 where no surface was hit.
    """

    depth: np.ndarray
    camera: Camera
    mask: np.ndarray | None = None
    segmentation: np.ndarray | None = None

    def __post_init__(self):
        if not isinstance(self.camera, Camera):
            fail("camera", "an mjxgrasp.Camera", type(self.camera).__name__)
        d = np.asarray(self.depth)
        if d.ndim != 2 or d.dtype.kind != "f":
            fail("depth", "a 2-D floating array of metres (H, W) (convert integer millimetres "
                 "with a depth scale)", f"array of shape {d.shape} and dtype {d.dtype}")
        want = (self.camera.height, self.camera.width)
        if d.shape != want:
            fail("depth", f"shape (height, width) = {want} to match the camera", f"shape {d.shape}")
        d = d.astype(np.float32)
        if np.any(d < 0):
            fail("depth", "non-negative metres (0 or NaN mark missing pixels)",
                 f"{int(np.sum(d < 0))} negative pixels")
        if not np.any(np.isfinite(d) & (d > 0)):
            fail("depth", "at least one valid (finite, > 0) pixel", "an image with all pixels missing")
        bad = implausible_depth(d)
        if bad:
            fix = "check its units" if bad[1] is None else f"multiply it by {bad[1]:g}"
            fail("depth", f"metres, {DEPTH_RANGE}", f"{unit_hint(*bad)}; {fix} (files: "
                 "mjxgrasp.io.load_depth(path, depth_scale=...))")
        object.__setattr__(self, "depth", d)
        if self.mask is not None:
            object.__setattr__(self, "mask", bool_array("mask", self.mask, want))
        if self.segmentation is not None:
            seg = np.asarray(self.segmentation)
            if seg.shape != want or seg.dtype.kind not in "iu":
                fail("segmentation", f"an integer array of shape {want}", f"shape {seg.shape}, dtype {seg.dtype}")
            object.__setattr__(self, "segmentation", seg.astype(np.int32))

    @property
    def observed(self) -> np.ndarray:
        """(H, W) bool, pixels with a finite, positive depth."""
        return np.isfinite(self.depth) & (self.depth > 0)

    @property
    def allowed(self) -> np.ndarray:
        """(H, W) bool, ``mask`` or all True."""
        return np.ones(self.depth.shape, bool) if self.mask is None else self.mask

    def with_mask(self, mask) -> "DepthFrame":
        """The same frame with another mask (combine masks with ``&`` before calling)."""
        return DepthFrame(self.depth, self.camera, mask, self.segmentation)

    def with_depth(self, depth) -> "DepthFrame":
        """The same frame (camera, mask, segmentation) with another depth image."""
        return DepthFrame(depth, self.camera, self.mask, self.segmentation)

    def points(self) -> np.ndarray:
        """(M, 3) float32 camera-frame points of the observed pixels (row-major order)."""
        v, u = np.nonzero(self.observed)
        z = self.depth[v, u]
        c = self.camera
        return np.stack([(u - c.cx) * z / c.fx, (v - c.cy) * z / c.fy, z], axis=-1).astype(np.float32)
