"""Suction grasp candidates from depth frames (records around :mod:`mjxgrasp.kernels.suction`)."""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Sequence

import jax.numpy as jnp
import numpy as np

from .._checks import fail, int_at_least, nonnegative_int, odd_int
from ..camera import DepthFrame, transform_directions, transform_points
from ..devices import device_memory
from ..grasps import GraspSet, frames_from_approach
from ..grippers import SuctionCup
from ..kernels import suction as ks
from .support import DEFAULT_MAX_TILT, SupportPlane

__all__ = ["SuctionDetection", "scene_suction_grasps", "detect_suction", "detect_suction_batch", "suction_grasps",
           "MAX_A", "kernel_bytes", "memory_budget"]

MAX_A = 31
"""Largest neighbourhood side ``A``, a fixed cap on the cost of compiling the kernel:
:func:`mjxgrasp.kernels.suction.quality_map` unrolls its ``A * A`` window offsets into the
compiled program, so compile time and host memory grow with ``A**2`` whatever the image size. Measured on a 2-core
CPU (160x120 image): A = 5 compiled in 15 s, A = 15 in 69 s (1.0 GB resident), A = 31 (961
offsets) in 6 min (3.1 GB); A = 301 ran for over 400 s and A = 10,001 grew past 12 GB."""

MEMORY_FRACTION = 0.5
"""Share of the device's memory (the host's RAM on CPU) that one suction call may take."""
PIXEL_BYTES = 100
"""Device bytes per pixel of the suction kernel apart from the window terms (see :func:`kernel_bytes`)."""
PAIR_BYTES = 16
"""Device bytes per candidate pair of the pruning step (see :func:`kernel_bytes`)."""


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
    if odd_int("A", A, 3) > MAX_A:
        fail("A", f"an odd integer <= {MAX_A} (the kernel unrolls its A x A window: compile time and memory "
             f"grow with A^2; A = {MAX_A} already compiles for minutes)", repr(A))
    odd_int("normal_window", normal_window, 3)
    if isinstance(c, bool) or not isinstance(c, numbers.Real) or not 0 < c <= 1:
        fail("c", "a cosine threshold in (0, 1]", repr(c))
    nonnegative_int("T", T)
    if isinstance(floor, bool) or not isinstance(floor, numbers.Real) or not 0 <= floor <= 1:
        fail("floor", "a quality in [0, 1]", repr(floor))
    int_at_least("top_k", top_k, 1)
    if nonnegative_int("max_candidates", max_candidates) < top_k:
        fail("max_candidates", f"an integer >= top_k ({top_k})", repr(max_candidates))


def _check_windows(shape: tuple[int, int], A: int, normal_window: int) -> None:
    """The A x A neighbourhood and the normal_window patch must fit in the (H, W) image."""
    side = min(shape)
    for name, size in (("A", A), ("normal_window", normal_window)):
        if size > side:
            fail(name, f"a window that fits in the {shape[1]}x{shape[0]} image, <= min(H, W) = {side} px "
                 "(a larger image or a smaller window)", repr(size))


def _check_cup_fits(frames: Sequence[DepthFrame], cup: SuctionCup) -> None:
    """With ray casting, the cup's rim must fit in the image somewhere, else no grasp can ever seal.

    The rim (diameter ``2 r``) seen at depth ``z`` spans ``2 r f / z`` pixels along its widest
    axis; its smallest possible extent is at the farthest valid depth with ``f = min(fx, fy)``.
    A rim wider than the image's longer side leaves every rim point of every candidate outside
    the image, where it cannot seal (``kernels.suction.ray_check``): 0 grasps, whatever the scene.
    """
    for b, f in enumerate(frames):
        z_far = float(f.depth[f.observed].max())
        span = cup.diameter * min(f.camera.fx, f.camera.fy) / z_far
        if span > max(f.depth.shape):
            fail("cup", f"a cup whose rim fits in the {f.depth.shape[1]}x{f.depth.shape[0]} image for ray_check "
                 f"(its diameter spans {span:.1f} px at the farthest valid depth {z_far:.3g} m of frame {b}, so "
                 "no grasp can seal: a larger image, a smaller cup or ray_check=False)", f"diameter {cup.diameter:g} m")


def kernel_bytes(shape: tuple[int, int], A: int, max_candidates: int) -> dict[str, int]:
    """Estimated device memory of one frame in :func:`mjxgrasp.kernels.suction.suction_batch`, by cause.

    From the kernel's arrays, calibrated against XLA's memory analysis of the compiled kernel
    on CPU (arguments, outputs and temporaries: 108 bytes per pixel for A = 5 on 640x480, one
    more byte per pixel for each window offset, about 6 bytes per candidate pair, and linear in
    the batch); the constants leave room for backends that keep more intermediates:

    * ``"frames"``: ``PIXEL_BYTES`` per pixel (depth, mask, inpainting pyramid, normals,
      points, quality / score / density maps, the distance transform's grid);
    * ``"A"``: per pixel and window offset one consistency flag (1 byte) and its packed
      copy (1/32 of a uint32), ``A**2 * 9 / 8`` bytes per pixel;
    * ``"max_candidates"``: the ``K x K`` pruning matrices (distances, their 3-vector
      differences, blocking mask), ``PAIR_BYTES`` per pair.

    Args:
      shape: (H, W) image size in pixels.
      A: neighbourhood side; max_candidates: ``K``.

    Returns:
      bytes per frame under each argument's name; the batch needs ``B`` times their sum.
    """
    pixels = shape[0] * shape[1]
    return {"frames": PIXEL_BYTES * pixels, "A": (A * A * 9 // 8) * pixels,
            "max_candidates": PAIR_BYTES * max_candidates ** 2}


def _gib(n: float) -> str:
    """Bytes as GiB text, e.g. "1.5 GiB"."""
    return f"{n / 2 ** 30:.3g} GiB"


def memory_budget() -> tuple[int, str]:
    """(bytes, description) one suction call may use: ``MEMORY_FRACTION`` of the memory of JAX's
    default device (its allocator's limit on GPUs), or of the host's RAM where the device reports
    none (CPU)."""
    limit, where = device_memory()
    return int(MEMORY_FRACTION * limit), f"{MEMORY_FRACTION:g} of the {_gib(limit)} of {where}"


def _check_memory(n: int, shape: tuple[int, int], A: int, max_candidates: int) -> None:
    """Refuse a call whose kernel would need more than :func:`memory_budget`, naming the cause."""
    parts = kernel_bytes(shape, A, max_candidates)
    per_frame = sum(parts.values())
    budget, where = memory_budget()
    if n * per_frame <= budget:
        return
    if per_frame <= budget:
        fail("frames", f"at most {budget // per_frame} frames of {shape[1]}x{shape[0]} per call ({_gib(per_frame)} "
             f"each; budget {_gib(budget)}, {where}): split the batch", f"{n} frames ({_gib(n * per_frame)})")
    name = max(parts, key=parts.get)
    given = {"frames": f"a {shape[1]}x{shape[0]} image", "A": f"A = {A}",
             "max_candidates": f"max_candidates = {max_candidates}"}
    fail(name, f"settings whose suction kernel fits in {_gib(budget)} ({where}) per frame",
         f"{given[name]}: an estimated {_gib(per_frame)} per frame")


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


def _approach_cones(supports, n: int, max_tilt) -> np.ndarray | None:
    """(n, 4) float32 approach cones ``(normal, cos(max_tilt))`` of the frames' support planes
    (``(0, 0, 0, -1)``, no cone, for a frame without one), or None where no frame has one."""
    if supports is None:
        return None
    supports = list(supports)
    if len(supports) != n or not all(p is None or isinstance(p, SupportPlane) for p in supports):
        fail("supports", f"{n} SupportPlane or None, one per frame", [type(p).__name__ for p in supports])
    if isinstance(max_tilt, bool) or not isinstance(max_tilt, numbers.Real) or not 0 < max_tilt <= np.pi / 2:
        fail("max_tilt", "an angle in radians in (0, pi/2]", repr(max_tilt))
    if all(p is None for p in supports):
        return None
    return np.array([(0.0, 0.0, 0.0, -1.0) if p is None else (*p.normal, np.cos(max_tilt)) for p in supports],
                    np.float32)


def detect_suction_batch(frames: Sequence[DepthFrame], cup: SuctionCup = SuctionCup(), *, A: int = 5,
                         c: float = 0.9, T: int = 5, ray_check: bool = True, prune: bool = True,
                         top_k: int = 32, floor: float = 0.5, normal_window: int = 7,
                         max_candidates: int = 256, with_maps: bool = True, supports=None,
                         max_tilt: float = DEFAULT_MAX_TILT) -> list[SuctionDetection]:
    """Run the suction heuristic on frames of one image size in a single vmapped call.

    Arguments as in :func:`suction_grasps`; ``supports``: None, or one
    :class:`~mjxgrasp.SupportPlane` (or None) per frame, each frame's approach cone.
    Frames may have different cameras (intrinsics
    and poses) but must share (H, W). Each distinct set of static settings and image
    shape compiles once; ``c``, ``floor``, the cup's dimensions and the cones are traced.
    Without ``with_maps`` the returned maps are empty (0, 0) arrays (less transfer).

    Before anything is compiled or allocated, the call is refused (ValueError naming the
    argument) when ``A`` or ``normal_window`` exceeds ``min(H, W)``, when ``A > MAX_A``,
    when with ``ray_check`` the cup's rim cannot fit in the image, or when the estimated
    device memory (:func:`kernel_bytes`) of the batch exceeds :func:`memory_budget`.
    """
    frames = list(frames)
    if not frames or not all(isinstance(f, DepthFrame) for f in frames):
        fail("frames", "a non-empty sequence of mjxgrasp.DepthFrame", [type(f).__name__ for f in frames])
    shapes = {f.depth.shape for f in frames}
    if len(shapes) != 1:
        fail("frames", "frames of one image shape (batch them by shape)", f"shapes {sorted(shapes)}")
    _check_settings(cup, A, c, T, floor, top_k, max_candidates, normal_window)
    _check_windows(frames[0].depth.shape, A, normal_window)
    _check_memory(len(frames), frames[0].depth.shape, A, max_candidates)
    cones = _approach_cones(supports, len(frames), max_tilt)
    if ray_check:
        _check_cup_fits(frames, cup)
    params = ks.SuctionParams(c=jnp.float32(c), floor=jnp.float32(floor), cup_radius=jnp.float32(cup.radius),
                              lip_tolerance=jnp.float32(cup.lip_tolerance),
                              column_height=jnp.float32(cup.column_height))
    res = ks.suction_batch(
        jnp.asarray(np.stack([f.depth for f in frames])),
        jnp.asarray(np.stack([f.camera.intrinsics for f in frames])),
        jnp.asarray(np.stack([f.allowed for f in frames])), params, None if cones is None else jnp.asarray(cones),
        A=A, T=T, normal_window=normal_window, max_candidates=max_candidates, top_k=top_k,
        ray_check_enabled=bool(ray_check), prune=bool(prune), with_maps=bool(with_maps))
    return [SuctionDetection(_to_grasps(res, f, b), np.asarray(res.quality_map[b]), np.asarray(res.score_map[b]))
            for b, f in enumerate(frames)]


def detect_suction(frame: DepthFrame, cup: SuctionCup = SuctionCup(), *, support: SupportPlane | None = None,
                   **settings) -> SuctionDetection:
    """:func:`detect_suction_batch` on one frame (``support``: its approach cone's plane, as in
    :func:`suction_grasps`); returns grasps and the quality / score maps."""
    return detect_suction_batch([frame], cup, supports=None if support is None else [support], **settings)[0]


def suction_grasps(frame: DepthFrame, cup: SuctionCup = SuctionCup(), *, A: int = 5, c: float = 0.9,
                   T: int = 5, ray_check: bool = True, prune: bool = True, top_k: int = 32,
                   floor: float = 0.5, normal_window: int = 7, max_candidates: int = 256,
                   support: SupportPlane | None = None, max_tilt: float = DEFAULT_MAX_TILT) -> GraspSet:
    """Ranked suction grasps on a depth frame (the heuristic of seed 002).

    The formulas are documented in :mod:`mjxgrasp.kernels.suction`.

    Args:
      frame: the depth frame; ``frame.mask`` (if any) restricts where grasps may lie
        (see :func:`mjxgrasp.remove_support` to mask out a table, a tray's or a bin's walls).
      cup: the suction cup (diameter, lip tolerance, approach column).
      A: odd neighbourhood side (pixels) of the normal-consistency heuristic, 3 <= A <=
        min(``MAX_A`` = 31, H, W).
      c: cosine threshold in (0, 1] for two normals to count as consistent.
      T: number of refinement iterations >= 0.
      ray_check: reject candidates whose cup would not seal or whose approach is blocked.
      prune: drop candidates closer than one cup diameter to a better one.
      top_k: number of rows of the returned set (padded with invalid rows).
      floor: minimum heuristic quality in [0, 1] of a candidate.
      normal_window: odd side (pixels) of the local plane fit that gives the normals,
        3 <= normal_window <= min(H, W).
      max_candidates: local maxima examined before ray casting and pruning (>= top_k).
      support: the support's :class:`~mjxgrasp.SupportPlane` (camera frame,
        :func:`mjxgrasp.support_removal`); with it, candidates whose normal is tilted more
        than ``max_tilt`` from the support's normal are dropped before ray casting and
        pruning (the approach cone: no side grasps on walls and flanks). None: no cone.
      max_tilt: the cone's half-angle in radians, in (0, pi/2] (default
        :data:`~mjxgrasp.candidates.support.DEFAULT_MAX_TILT`, 45 degrees).

    Returns:
      :class:`GraspSet` with ``top_k`` rows, best first, in the world frame when the
      camera has a pose, else in the camera frame.
    """
    return detect_suction(frame, cup, A=A, c=c, T=T, ray_check=ray_check, prune=prune, top_k=top_k,
                          floor=floor, normal_window=normal_window, max_candidates=max_candidates,
                          with_maps=False, support=support, max_tilt=max_tilt).grasps


def scene_suction_grasps(scene, cup: SuctionCup = SuctionCup(), n: int = 32, *, seed: int = 0, prune: bool = True,
                         noise: bool = True, profile: str = "d435", segmentation: bool = True,
                         **heuristic) -> GraspSet:
    """Suction candidates on a simulated scene: the heuristic on its overhead camera's depth.

    The depth is rendered (with the D435 noise model of :class:`mjxgrasp.DepthNoise`, seeded
    by ``seed``, unless ``noise=False``) and restricted to the objects: by the camera's
    segmentation (``segmentation=True``), or without it as a robot with no object detector
    sees them, by :func:`~mjxgrasp.support_removal` (support plane, container walls and rims)
    with the support's approach cone (``max_tilt``, 45 degrees by default). The ``n`` best
    candidates are returned in the world frame, compacted
    (no padding), best first. With ``prune`` (the seed's rule: one candidate per cup
    diameter) a scene gives a few per object; without it, up to ``n`` neighbouring local
    maxima (a dense set for labelling datasets). ``heuristic``: :func:`suction_grasps`' other
    settings (``A``, ``c``, ``T``, ``ray_check``, ``max_tilt``, ...).
    """
    from ..world.noise import DepthNoise
    from .support import support_removal

    int_at_least("n", n, 1)
    frame = scene.render_depth(scene.default_camera(profile), noise=DepthNoise() if noise else None, seed=seed)
    support = None
    if segmentation:
        frame = frame.with_mask(frame.segmentation >= 0)
    else:
        removal = support_removal(DepthFrame(frame.depth, frame.camera), seed=seed)
        frame, support = removal.frame, removal.plane
    return suction_grasps(frame, cup, top_k=n, prune=prune, max_candidates=max(256, 2 * n), support=support,
                          **heuristic).compact()
