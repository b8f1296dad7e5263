"""A seeded sensor model of an active-stereo depth camera (Intel RealSense D400 family).

Applied to exact rendered depth (:meth:`mjxgrasp.Scene.render_depth`):

1. **Axial noise** grows with the square of depth, as for any stereo camera:
   ``sigma(z) = z^2 * subpixel / (focal_px * baseline)`` (Intel, "Tuning depth cameras for
   best performance", RMS-error formula). D435 defaults: baseline 50 mm, depth focal length
   ~ 383 px at 640x480 (87 degrees HFOV), subpixel RMS 0.08: sigma = 1.5 mm at 0.6 m.
2. **Quantisation** to the depth unit (1 mm, the D400 default ``depth_units``).
3. **Missing pixels at depth edges**: stereo matching fails next to depth discontinuities
   (occlusion shadows and mixed pixels); pixels within ``edge_width`` px of a jump larger
   than ``edge_jump`` are dropped with probability ``edge_dropout``.
4. **Missing pixels on steep surfaces**: where the surface normal is more than
   ``max_incidence_deg`` from the viewing ray, too little texture reaches the sensor.
5. **Random dropouts** with probability ``dropout`` (specularities, dark spots).

Missing pixels are 0 (the RealSense convention).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from .._checks import fail, nonnegative_int, positive_number
from ..camera import DepthFrame

__all__ = ["DepthNoise"]


@dataclass(frozen=True)
class DepthNoise:
    """Parameters of the sensor model (module docstring); defaults: RealSense D435 at 640x480.

    Attributes:
      baseline: stereo baseline, metres.
      focal_px: focal length of the stereo pair, pixels.
      subpixel: RMS sub-pixel disparity error, pixels.
      depth_unit: quantisation step, metres (0 disables).
      edge_jump: depth difference between neighbours that counts as an edge, metres.
      edge_width: pixels on each side of an edge that may be lost.
      edge_dropout: probability of losing such a pixel.
      max_incidence_deg: largest angle between normal and viewing ray that is still measured.
      dropout: probability that any pixel is missing.
    """

    baseline: float = 0.05
    focal_px: float = 383.0
    subpixel: float = 0.08
    depth_unit: float = 0.001
    edge_jump: float = 0.01
    edge_width: int = 2
    edge_dropout: float = 0.5
    max_incidence_deg: float = 80.0
    dropout: float = 0.002

    def __post_init__(self):
        for name in ("baseline", "focal_px", "subpixel", "edge_jump", "max_incidence_deg"):
            positive_number(name, getattr(self, name))
        for name in ("edge_dropout", "dropout"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0 <= value <= 1:
                fail(name, "a probability in [0, 1]", repr(value))
        if self.depth_unit != 0:
            positive_number("depth_unit", self.depth_unit)
        nonnegative_int("edge_width", self.edge_width)

    def sigma(self, depth: np.ndarray) -> np.ndarray:
        """Axial RMS noise in metres at ``depth`` metres."""
        return depth ** 2 * self.subpixel / (self.focal_px * self.baseline)

    def _edges(self, depth: np.ndarray, observed: np.ndarray) -> np.ndarray:
        z = np.where(observed, depth, 0.0)
        jump = np.zeros(depth.shape, bool)
        jump[:, 1:] |= np.abs(np.diff(z, axis=1)) > self.edge_jump
        jump[1:, :] |= np.abs(np.diff(z, axis=0)) > self.edge_jump
        near = jump.copy()
        for _ in range(int(self.edge_width)):          # grow by one pixel each side per round
            grown = near.copy()
            grown[1:] |= near[:-1]
            grown[:-1] |= near[1:]
            grown[:, 1:] |= near[:, :-1]
            grown[:, :-1] |= near[:, 1:]
            near = grown
        return near

    def _steep(self, frame: DepthFrame) -> np.ndarray:
        c = frame.camera
        z = frame.depth
        v, u = np.mgrid[0:z.shape[0], 0:z.shape[1]]
        pts = np.stack([(u - c.cx) * z / c.fx, (v - c.cy) * z / c.fy, z], -1)
        n = np.cross(np.gradient(pts, axis=1), np.gradient(pts, axis=0))
        cos = np.abs(np.sum(n * pts, -1)) / np.maximum(np.linalg.norm(n, axis=-1) * np.linalg.norm(pts, axis=-1), 1e-12)
        return cos < np.cos(np.radians(self.max_incidence_deg))

    def apply(self, frame: DepthFrame, seed: int = 0) -> DepthFrame:
        """The frame with this sensor's noise and missing pixels (deterministic for ``seed``)."""
        rng = np.random.default_rng(seed)
        observed = frame.observed
        depth = np.where(observed, frame.depth, 0.0).astype(np.float64)
        near_edge = self._edges(depth, observed)
        # the steepness test is left out next to edges, where differences span the jump
        lost = (near_edge & (rng.random(depth.shape) < self.edge_dropout)) \
            | (self._steep(frame) & ~near_edge) | (rng.random(depth.shape) < self.dropout)
        noisy = depth + rng.normal(size=depth.shape) * self.sigma(depth)
        if self.depth_unit > 0:
            noisy = np.round(noisy / self.depth_unit) * self.depth_unit
        noisy = np.where(observed & ~lost & (noisy > 0), noisy, 0.0).astype(np.float32)
        if not np.any(noisy > 0):
            fail("frame", "a view that keeps some valid pixels under the noise model", "every pixel lost")
        return frame.with_depth(noisy)
