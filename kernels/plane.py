"""Dominant-plane fitting (a table, a tray floor) by RANSAC with a least-squares refit.

Pure JAX with static shapes: a fixed number of hypotheses, each scored on a fixed random
subset of the valid points; the best one is refitted by total least squares (PCA) on its
inliers. Planes are ``n . x + d = 0`` with unit ``n`` and ``d >= 0``, i.e. the origin
(the camera centre, for camera-frame points) lies on the side the normal points to, so
``n . x + d`` is the height of ``x`` above the plane towards the camera.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["fit_plane", "plane_height"]


def plane_height(points: jax.Array, normal: jax.Array, offset) -> jax.Array:
    """Signed distance (metres) of (..., 3) points from the plane, positive on the normal's side."""
    return points @ normal + offset


def _plane_through(p: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Plane through three points (3, 3) -> unit normal (3,), offset (); degenerate -> zero normal."""
    n = jnp.cross(p[1] - p[0], p[2] - p[0])
    norm = jnp.linalg.norm(n)
    n = jnp.where(norm > 1e-12, n / jnp.maximum(norm, 1e-12), 0.0)
    return n, -jnp.dot(n, p[0])


def _oriented(normal: jax.Array, offset) -> tuple[jax.Array, jax.Array]:
    """Flip the plane so that the offset is non-negative (origin on the normal's side)."""
    sign = jnp.where(offset < 0, -1.0, 1.0)
    return normal * sign, offset * sign


def fit_plane(points: jax.Array, valid: jax.Array, key: jax.Array, threshold,
              n_hypotheses: int = 256, n_scoring: int = 4096):
    """Fit the plane with the most inliers among ``points[valid]``.

    Args:
      points: (N, 3) metres.
      valid: (N,) bool; at least 3 non-collinear valid points are expected.
      key: a ``jax.random`` key (the fit is deterministic for a given key).
      threshold: inlier distance in metres (traced).
      n_hypotheses: static number of 3-point hypotheses.
      n_scoring: static number of valid points (drawn with replacement) that score them.

    Returns:
      ``(normal (3,), offset (), inliers (N,) bool)`` after a least-squares refit on the
      inliers of the best hypothesis.
    """
    p = valid.astype(jnp.float32)
    p = p / jnp.maximum(p.sum(), 1.0)
    k_hyp, k_score = jax.random.split(key)
    n = points.shape[0]
    triples = jax.random.choice(k_hyp, n, (n_hypotheses, 3), p=p)
    sample = points[jax.random.choice(k_score, n, (n_scoring,), p=p)]
    normals, offsets = jax.vmap(_plane_through)(points[triples])
    counts = jnp.sum(jnp.abs(sample @ normals.T + offsets) < threshold, axis=0)
    counts = jnp.where(jnp.linalg.norm(normals, axis=-1) > 0, counts, -1)
    best = jnp.argmax(counts)
    inliers = valid & (jnp.abs(plane_height(points, normals[best], offsets[best])) < threshold)

    w = inliers.astype(jnp.float32)
    centroid = (w[:, None] * points).sum(0) / jnp.maximum(w.sum(), 1.0)
    centred = (points - centroid) * w[:, None]
    _, vecs = jnp.linalg.eigh(centred.T @ centred)
    normal, offset = _oriented(vecs[:, 0], -jnp.dot(vecs[:, 0], centroid))
    inliers = valid & (jnp.abs(plane_height(points, normal, offset)) < threshold)
    return normal, offset, inliers
