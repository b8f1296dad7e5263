"""The suction cup's seal, checked against an object's geometry by ray casting (pure JAX).

MuJoCo's adhesion actuators are not supported by MJX, so suction is modelled explicitly,
identically in both engines. This module holds the geometric half: **does the lip seal?**
At contact, ``n_rim`` rays are cast from points on the lip circle (radius ``r`` around the
TCP, in the plane orthogonal to the approach) along the approach direction, starting
``lip_tolerance`` before the lip plane, against the object's geoms
(:mod:`mjxgrasp.kernels.raycast`). The lip seals when every ray meets the object within
``lip_tolerance`` of the lip plane (the lip's compliance) — the same criterion as the
depth-image ray check of the candidate generator (:func:`mjxgrasp.kernels.suction.ray_check`),
now on the true geometry: a cup across an edge (rays that miss) or on a sphere much smaller
than the cup (rim sag ``R - sqrt(R^2 - r^2)`` above the tolerance) does not seal.

The force half (vacuum pull ``vacuum * area`` while sealed, breaking when the load exceeds
it) lives in the rollout engines.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .kernels import raycast as kr

__all__ = ["rim_rays", "seal_gaps", "seals"]


def rim_rays(tcp, approach, radius, lip_tolerance, n_rim: int = 16):
    """Origins (n_rim, 3) and unit directions (n_rim, 3) of the lip's seal rays.

    Args:
      tcp: (3,) lip centre (the TCP), metres; approach: (3,) unit, into the surface.
      radius: lip radius, metres; lip_tolerance: metres.
    """
    approach = approach / jnp.linalg.norm(approach)
    helper = jnp.where(jnp.abs(approach[0]) < 0.9, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0]))
    e1 = jnp.cross(approach, helper)
    e1 = e1 / jnp.linalg.norm(e1)
    e2 = jnp.cross(approach, e1)
    theta = jnp.linspace(0.0, 2.0 * jnp.pi, n_rim, endpoint=False)
    ring = jnp.cos(theta)[:, None] * e1 + jnp.sin(theta)[:, None] * e2
    origins = tcp + radius * ring - lip_tolerance * approach
    return origins, jnp.broadcast_to(approach, origins.shape)


def seal_gaps(tcp, approach, radius, lip_tolerance, primitives: dict, meshes=None, n_rim: int = 16):
    """Signed distance (n_rim,) from the lip plane to the object surface under each rim point.

    Positive: the surface lies beyond the lip plane (a gap); negative: the surface pushes
    into the lip; ``inf``: no surface within reach (the ray misses the object).
    ``primitives`` / ``meshes`` are the object's geoms as for :func:`kernels.raycast.cast`.
    """
    origins, dirs = rim_rays(tcp, approach, radius, lip_tolerance, n_rim)
    t = jax.vmap(lambda o, d: kr.cast(o, d[None], primitives, meshes)[0][0])(origins, dirs)
    return t - lip_tolerance


def seals(tcp, approach, radius, lip_tolerance, primitives: dict, meshes=None, n_rim: int = 16) -> jax.Array:
    """() bool: every rim point finds the object within ``lip_tolerance`` of the lip plane."""
    gaps = seal_gaps(tcp, approach, radius, lip_tolerance, primitives, meshes, n_rim)
    return jnp.all(jnp.abs(gaps) <= lip_tolerance)
