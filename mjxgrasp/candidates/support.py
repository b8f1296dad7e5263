"""Support-plane removal: find the table (or tray floor) in a depth frame and mask it out."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import fail, float_array, positive_number
from ..camera import DepthFrame
from ..kernels import depth as kd
from ..kernels import plane as kp
from ..kernels.precision import full_precision

__all__ = ["SupportPlane", "fit_support_plane", "remove_support", "support_plane_array", "world_support"]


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

    def height(self, frame: DepthFrame) -> np.ndarray:
        """(H, W) height in metres of every pixel above the plane (towards the camera; NaN if missing)."""
        pts = np.asarray(kd.backproject(jnp.asarray(frame.depth), jnp.asarray(frame.camera.intrinsics)))
        pts = np.where(frame.observed[..., None], pts, 0.0)          # missing pixels: no NaN arithmetic
        return np.where(frame.observed, pts @ self.normal + self.offset, np.nan)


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


def remove_support(frame: DepthFrame, *, threshold: float = 0.005, min_height: float | None = None,
                   seed: int = 0) -> DepthFrame:
    """The frame with its mask restricted to pixels above the support plane.

    A pixel is kept where it is observed and at least ``min_height`` (default: ``threshold``)
    above the fitted plane, towards the camera; the existing mask is combined with ``&``.
    """
    plane = fit_support_plane(frame, threshold=threshold, seed=seed)
    min_height = threshold if min_height is None else positive_number("min_height", min_height)
    above = np.nan_to_num(plane.height(frame), nan=-np.inf) > min_height
    return frame.with_mask(frame.allowed & above)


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
