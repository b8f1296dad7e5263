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

from ..kernels import raycast as kr
from ..kernels.suction import tangent_basis

__all__ = ["rim_rays", "seal_gaps", "seals"]


def rim_rays(tcp, approach, radius, lip_tolerance, n_rim: int = 16):
    """Origins (n_rim, 3) and unit directions (n_rim, 3) of the lip's seal rays.

    Args:
      tcp: (3,) lip centre (the TCP), metres; approach: (3,) unit, into the surface.
      radius: lip radius, metres; lip_tolerance: metres.
    """
    approach = approach / jnp.linalg.norm(approach)
    e1, e2 = tangent_basis(approach)
    theta = jnp.linspace(0.0, 2.0 * jnp.pi, n_rim, endpoint=False)
    ring = jnp.cos(theta)[:, None] * e1 + jnp.sin(theta)[:, None] * e2
    origins = tcp + radius * ring - lip_tolerance * approach
    return origins, jnp.broadcast_to(approach, origins.shape)


def seal_gaps(tcp, approach, radius, lip_tolerance, primitives: dict, meshes=None, *, geom_object=None,
              target=None, n_rim: int = 16):
    """Signed distance (n_rim,) from the lip plane to the object surface under each rim point.

    Positive: the surface lies beyond the lip plane (a gap); negative: the surface pushes
    into the lip; ``inf``: no surface within reach (the ray misses).
    ``primitives`` / ``meshes`` are geoms as for :func:`kernels.raycast.cast`. With
    ``geom_object`` ((G,) int: object index of each geom id, -1 for none) and ``target``
    (an object index, traced or not), a ray whose first hit is not on ``target`` also gives
    ``inf``: the lip seals on the object it grasps, not on a neighbour in front of it.
    """
    origins, dirs = rim_rays(tcp, approach, radius, lip_tolerance, n_rim)
    t, gid = jax.vmap(lambda o, d: tuple(x[0] for x in kr.cast(o, d[None], primitives, meshes)))(origins, dirs)
    if geom_object is not None:
        t = jnp.where(jnp.asarray(geom_object)[jnp.maximum(gid, 0)] == target, t, jnp.inf)
    return t - lip_tolerance


def seals(tcp, approach, radius, lip_tolerance, primitives: dict, meshes=None, *, geom_object=None, target=None,
          n_rim: int = 16) -> jax.Array:
    """() bool: every rim point finds the object within ``lip_tolerance`` of the lip plane (see :func:`seal_gaps`)."""
    gaps = seal_gaps(tcp, approach, radius, lip_tolerance, primitives, meshes, geom_object=geom_object,
                     target=target, n_rim=n_rim)
    return jnp.all(jnp.abs(gaps) <= lip_tolerance)


def scene_seal_gaps(arrays, geom_object, object_poses, tcp, approach, radius, lip_tolerance, target,
                    n_rim: int = 16):
    """:func:`seal_gaps` against a scene's render geoms with its objects at ``object_poses`` (n, 7).

    ``arrays`` / ``geom_object`` are a :class:`mjxgrasp.world.render.SceneGeometry`'s; rays whose
    first hit is not on object ``target`` give ``inf``. Traceable: both engines call it.
    """
    from ..world.render import place

    prims, meshes = place(arrays, object_poses)
    return seal_gaps(tcp, approach, radius, lip_tolerance, prims, meshes, geom_object=geom_object, target=target,
                     n_rim=n_rim)
