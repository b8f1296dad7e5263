"""Suction grasp candidates from depth frames (records around :mod:`mjxgrasp.kernels.suction`)."""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Sequence

import jax.numpy as jnp
import numpy as np

from .._checks import fail, int_at_least, nonnegative_int, odd_int
from ..camera import DepthFrame, transform_directions, transform_points
from ..grasps import GraspSet, frames_from_approach
from ..grippers import SuctionCup
from ..kernels import suction as ks

__all__ = ["SuctionDetection", "scene_suction_grasps", "detect_suction", "detect_suction_batch", "suction_grasps"]


@dataclass(frozen=True)
class SuctionDetection:
    """Result of the suction heuristic on one frame.

    Attributes:
      grasps: ranked :class:`GraspSet` (``top_k`` rows, padding invalid).
      quality: (H, W) float32 heuristic quality ``Q`` in [0, 1].
      score: (H, W) float32 ranking score ``S`` (``Q`` plus the centring term) in [0, 1].
    """

    grasps: GraspSet
    quality: np.ndarray
    score: np.ndarray


def _check_settings(cup, A, c, T, floor, top_k, max_candidates, normal_window):
    if not isinstance(cup, SuctionCup):
        fail("cup", "an mjxgrasp.SuctionCup", type(cup).__name__)
    odd_int("A", A, 3)
    odd_int("normal_window", normal_window, 3)
    if isinstance(c, bool) or not isinstance(c, numbers.Real) or not 0 < c <= 1:
        fail("c", "a cosine threshold in (0, 1]", repr(c))
    nonnegative_int("T", T)
    if isinstance(floor, bool) or not isinstance(floor, numbers.Real) or not 0 <= floor <= 1:
        fail("floor", "a quality in [0, 1]", repr(floor))
    int_at_least("top_k", top_k, 1)
    if nonnegative_int("max_candidates", max_candidates) < top_k:
        fail("max_candidates", f"an integer >= top_k ({top_k})", repr(max_candidates))


def _to_grasps(res, frame: DepthFrame, b: int | None) -> GraspSet:
    pick = (lambda x: np.asarray(x)) if b is None else (lambda x: np.asarray(x[b]))
    pose = frame.camera.pose
    position = transform_points(pose, pick(res.position))
    approach = transform_directions(pose, -pick(res.normal))
    valid = pick(res.valid)
    return GraspSet(position=position, approach=approach,
                    rotation=frames_from_approach(np.where(valid[:, None], approach, [0, 0, 1.0])),
                    score=pick(res.score), uv=np.where(valid[:, None], pick(res.uv), np.nan), valid=valid,
                    frame="camera" if pose is None else "world")


def detect_suction_batch(frames: Sequence[DepthFrame], cup: SuctionCup = SuctionCup(), *, A: int = 5,
                         c: float = 0.9, T: int = 5, ray_check: bool = True, prune: bool = True,
                         top_k: int = 32, floor: float = 0.5, normal_window: int = 7,
                         max_candidates: int = 256, with_maps: bool = True) -> list[SuctionDetection]:
    """Run the suction heuristic on frames of one image size in a single vmapped call.

    Arguments as in :func:`suction_grasps`. Frames may have different cameras (intrinsics
    and poses) but must share (H, W). Each distinct set of static settings and image
    shape compiles once; ``c``, ``floor`` and the cup's dimensions are traced.
    Without ``with_maps`` the returned maps are empty (0, 0) arrays (less transfer).
    """
    frames = list(frames)
    if not frames or not all(isinstance(f, DepthFrame) for f in frames):
        fail("frames", "a non-empty sequence of mjxgrasp.DepthFrame", [type(f).__name__ for f in frames])
    shapes = {f.depth.shape for f in frames}
    if len(shapes) != 1:
        fail("frames", "frames of one image shape (batch them by shape)", f"shapes {sorted(shapes)}")
    _check_settings(cup, A, c, T, floor, top_k, max_candidates, normal_window)
    params = ks.SuctionParams(c=jnp.float32(c), floor=jnp.float32(floor), cup_radius=jnp.float32(cup.radius),
                              lip_tolerance=jnp.float32(cup.lip_tolerance),
                              column_height=jnp.float32(cup.column_height))
    res = ks.suction_batch(
        jnp.asarray(np.stack([f.depth for f in frames])),
        jnp.asarray(np.stack([f.camera.intrinsics for f in frames])),
        jnp.asarray(np.stack([f.allowed for f in frames])), params,
        A=A, T=T, normal_window=normal_window, max_candidates=max_candidates, top_k=top_k,
        ray_check_enabled=bool(ray_check), prune=bool(prune), with_maps=bool(with_maps))
    return [SuctionDetection(_to_grasps(res, f, b), np.asarray(res.quality_map[b]), np.asarray(res.score_map[b]))
            for b, f in enumerate(frames)]


def detect_suction(frame: DepthFrame, cup: SuctionCup = SuctionCup(), **settings) -> SuctionDetection:
    """:func:`detect_suction_batch` on one frame; returns grasps and the quality / score maps."""
    return detect_suction_batch([frame], cup, **settings)[0]


def suction_grasps(frame: DepthFrame, cup: SuctionCup = SuctionCup(), *, A: int = 5, c: float = 0.9,
                   T: int = 5, ray_check: bool = True, prune: bool = True, top_k: int = 32,
                   floor: float = 0.5, normal_window: int = 7, max_candidates: int = 256) -> GraspSet:
    """Ranked suction grasps on a depth frame (the heuristic of seed 002).

    The formulas are documented in :mod:`mjxgrasp.kernels.suction`.

    Args:
      frame: the depth frame; ``frame.mask`` (if any) restricts where grasps may lie
        (see :func:`mjxgrasp.remove_support` to mask out a table).
      cup: the suction cup (diameter, lip tolerance, approach column).
      A: odd neighbourhood side >= 3 (pixels) of the normal-consistency heuristic.
      c: cosine threshold in (0, 1] for two normals to count as consistent.
      T: number of refinement iterations >= 0.
      ray_check: reject candidates whose cup would not seal or whose approach is blocked.
      prune: drop candidates closer than one cup diameter to a better one.
      top_k: number of rows of the returned set (padded with invalid rows).
      floor: minimum heuristic quality in [0, 1] of a candidate.
      normal_window: odd side (pixels) of the local plane fit that gives the normals.
      max_candidates: local maxima examined before ray casting and pruning (>= top_k).

    Returns:
      :class:`GraspSet` with ``top_k`` rows, best first, in the world frame when the
      camera has a pose, else in the camera frame.
    """
    return detect_suction(frame, cup, A=A, c=c, T=T, ray_check=ray_check, prune=prune, top_k=top_k,
                          floor=floor, normal_window=normal_window, max_candidates=max_candidates,
                          with_maps=False).grasps


def scene_suction_grasps(scene, cup: SuctionCup = SuctionCup(), n: int = 32, *, seed: int = 0, prune: bool = True,
                         noise: bool = True, profile: str = "d435") -> GraspSet:
    """Suction candidates on a simulated scene: the heuristic on its overhead camera's depth.

    The depth is rendered (with the D435 noise model of :class:`mjxgrasp.DepthNoise`, seeded
    by ``seed``, unless ``noise=False``), restricted to the objects by the camera's
    segmentation, and the ``n`` best candidates are returned in the world frame, compacted
    (no padding), best first. With ``prune`` (the seed's rule: one candidate per cup
    diameter) a scene gives a few per object; without it, up to ``n`` neighbouring local
    maxima (a dense set for labelling datasets).
    """
    from ..world.noise import DepthNoise

    int_at_least("n", n, 1)
    frame = scene.render_depth(scene.default_camera(profile), noise=DepthNoise() if noise else None, seed=seed)
    frame = frame.with_mask(frame.segmentation >= 0)
    return suction_grasps(frame, cup, top_k=n, prune=prune, max_candidates=max(256, 2 * n)).compact()
