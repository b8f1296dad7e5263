"""Support-plane removal: find the table (or tray floor) in a depth frame and mask it out."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ._checks import positive_number
from .camera import DepthFrame
from .kernels import depth as kd
from .kernels import plane as kp

__all__ = ["SupportPlane", "fit_support_plane", "remove_support"]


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
        return np.where(frame.observed, pts @ self.normal + self.offset, np.nan)


@jax.jit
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
