"""Shape templates of grasps (the template-learning paper, seed 001), batched in pure JAX.

A template is an n x n raster of heights sampled along a grasp's *heightmap axis* from the points
around the grasp, each cell typed. Its frame (:func:`template_frames`): origin at the grasp point
(m), z the heightmap axis (against the approach: out of the surface, towards the gripper), x the
grasp's closing axis turned by the template's angle about z, y = z x x. Cell ``[i, j]`` (row i,
column j) of cell size ``s`` covers ``x`` in ``[(j - n/2) s, (j - n/2 + 1) s)`` and ``y`` in
``[(i - n/2) s, (i - n/2 + 1) s)``.

Cell types (:data:`SURFACE`, :data:`BACKGROUND`, :data:`EMPTY`, :data:`OCCLUDED`):

- **surface**: the cell's highest point within reach (``z >= -reach``) belongs to the object;
- **background**: it belongs to something else (the support, another object);
- **empty**: no point within reach, and the camera sees past the reach's floor there (the point
  ``z = -reach`` at the cell's centre is no nearer the camera than what the camera saw along
  that ray, within ``margin``): nothing for the gripper to meet;
- **occluded**: no point within reach, and something nearer the camera hides the reach's floor
  there, or the camera has no depth there (outside the image, a missing pixel): unknown.

Heights: the highest point's ``z`` clipped to ``[-reach, reach]``; empty and occluded cells hold
``-reach`` (the floor of the reach). Points above the reach are clipped to it (an obstacle right
at the gripper); points below the floor are ignored.

Distance (:func:`distance`): the weighted L1 distance between heights, with one weight for the
cell pairs of the 16 type pairs that include a surface cell (``w_surface``, the higher: shape
differences on the object count most) and one for the others (``w_other``), divided by the number
of cells that are surface in either template (at least 1): the mean weighted height difference
per surface cell, so that a template with few surface cells (a grasp at a thin rim) and one with
many (a grasp on a large face) are compared on the same scale. It is zero for a template and
itself and symmetric. Units: metres.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .depth import project

__all__ = ["SURFACE", "BACKGROUND", "EMPTY", "OCCLUDED", "TYPE_NAMES", "template_frames", "extract", "distance",
           "pairwise_distances"]

SURFACE, BACKGROUND, EMPTY, OCCLUDED = 0, 1, 2, 3
TYPE_NAMES = ("surface", "background", "empty", "occluded")


def template_frames(position: jax.Array, approach: jax.Array, closing: jax.Array, angles: jax.Array):
    """Template frames of M grasps at K angles about their heightmap axes.

    Args:
      position: (M, 3) grasp points, m.
      approach: (M, 3) unit approach directions (into the surface).
      closing: (M, 3) unit closing axes, perpendicular to the approach (a cup: any such axis).
      angles: (K,) radians about the heightmap axis.

    Returns:
      ``(origin (M * K, 3), rotation (M * K, 3, 3))``: the frames, grasp-major (template
      ``m * K + k`` is grasp m at angle k); rotation columns are the frame's x, y, z in world.
    """
    z = -approach
    x0 = closing - jnp.sum(closing * z, axis=-1, keepdims=True) * z
    x0 = x0 / jnp.linalg.norm(x0, axis=-1, keepdims=True)
    y0 = jnp.cross(z, x0)
    c, s = jnp.cos(angles)[None, :, None], jnp.sin(angles)[None, :, None]
    x = c * x0[:, None] + s * y0[:, None]                                  # (M, K, 3)
    y = jnp.cross(jnp.broadcast_to(z[:, None], x.shape), x)
    rot = jnp.stack([x, y, jnp.broadcast_to(z[:, None], x.shape)], axis=-1)  # (M, K, 3, 3)
    origin = jnp.broadcast_to(position[:, None], x.shape)
    return origin.reshape(-1, 3), rot.reshape(-1, 3, 3)


def _one(points, is_object, valid, origin, rotation, k, world_to_camera, depth, n, cell, reach, margin):
    """The (n, n) heights and types of one template (module docstring)."""
    local = (points - origin) @ rotation                                   # (P, 3) template frame
    j = jnp.floor(local[:, 0] / cell + n / 2).astype(jnp.int32)
    i = jnp.floor(local[:, 1] / cell + n / 2).astype(jnp.int32)
    inside = valid & (i >= 0) & (i < n) & (j >= 0) & (j < n) & (local[:, 2] >= -reach)
    key = jnp.where(inside, i * n + j, n * n)                              # n * n: the points left out
    height = jnp.minimum(local[:, 2], reach)
    top = jax.ops.segment_max(jnp.where(inside, height, -jnp.inf), key, num_segments=n * n + 1)[:-1]
    top_object = jax.ops.segment_max(jnp.where(inside & is_object, height, -jnp.inf), key,
                                     num_segments=n * n + 1)[:-1]
    hit = jnp.isfinite(top)
    centres = (jnp.arange(n, dtype=points.dtype) + 0.5 - n / 2) * cell
    cy, cx = jnp.meshgrid(centres, centres, indexing="ij")
    floor = origin + jnp.stack([cx, cy, jnp.full_like(cx, -reach)], axis=-1).reshape(-1, 3) @ rotation.T
    uv, z = project(floor @ world_to_camera[:3, :3].T + world_to_camera[:3, 3], k)
    h, w = depth.shape
    ui, vi = jnp.round(uv[:, 0]).astype(jnp.int32), jnp.round(uv[:, 1]).astype(jnp.int32)
    in_image = (z > 0) & (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
    seen = depth[jnp.clip(vi, 0, h - 1), jnp.clip(ui, 0, w - 1)]
    seen_ok = in_image & jnp.isfinite(seen) & (seen > 0)
    empty = seen_ok & (seen >= z - margin)
    types = jnp.where(hit, jnp.where(top_object >= top, SURFACE, BACKGROUND), jnp.where(empty, EMPTY, OCCLUDED))
    heights = jnp.where(hit, top, -reach)
    return heights.reshape(n, n), types.astype(jnp.int8).reshape(n, n)


def extract(points: jax.Array, is_object: jax.Array, valid: jax.Array, origin: jax.Array, rotation: jax.Array,
            intrinsics: jax.Array, world_to_camera: jax.Array, depth: jax.Array, *, n: int, cell: float,
            reach: float, margin: float, batch_size: int = 64):
    """Templates of T frames from one view's points.

    Args:
      points: (P, 3) world points, m (padded: see ``valid``).
      is_object: (P,) bool, the point belongs to the object the grasps are on.
      valid: (P,) bool, real points (False: padding).
      origin, rotation: (T, 3), (T, 3, 3) template frames (:func:`template_frames`).
      intrinsics: (4,) fx, fy, cx, cy of the camera that saw the points (pixels).
      world_to_camera: (4, 4) world-to-camera transform (camera frame x right, y down, z forward).
      depth: (H, W) the camera's depth along its axis, m (0 or non-finite: missing).
      n: cells per side (static); cell: cell size, m; reach: the gripper's reach along the axis, m;
      margin: depth tolerance of the empty / occluded test, m.
      batch_size: templates computed at once (memory: batch_size x P).

    Returns:
      ``(heights (T, n, n) float, types (T, n, n) int8)`` (module docstring).
    """
    def one(frame):
        return _one(points, is_object, valid, frame[0], frame[1], intrinsics, world_to_camera, depth, n, cell,
                    reach, margin)

    return jax.lax.map(one, (origin, rotation), batch_size=batch_size)


def distance(heights_a, types_a, heights_b, types_b, w_surface: float, w_other: float):
    """The template distance (module docstring) of templates ``a`` and ``b`` (..., n, n) each; (...,)."""
    surface = (types_a == SURFACE) | (types_b == SURFACE)
    weighted = jnp.where(surface, w_surface, w_other) * jnp.abs(heights_a - heights_b)
    cells = jnp.maximum(jnp.sum(surface, axis=(-2, -1)), 1)
    return jnp.sum(weighted, axis=(-2, -1)) / cells


def pairwise_distances(heights_a, types_a, heights_b, types_b, w_surface: float, w_other: float,
                       *, batch_size: int = 16):
    """(N, L) distances between N templates ``a`` (N, n, n) and L templates ``b`` (L, n, n), computed
    ``batch_size`` rows of ``a`` at a time (memory: batch_size x L x n x n)."""
    def row(a):
        return distance(a[0][None], a[1][None], heights_b, types_b, w_surface, w_other)

    return jax.lax.map(row, (heights_a, types_a), batch_size=batch_size)
