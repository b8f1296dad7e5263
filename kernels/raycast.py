"""Batched ray casting against MuJoCo-style geoms: depth images in pure JAX.

Geoms follow MuJoCo's size conventions (metres) and are given in world poses: position
(3,) and rotation matrix (3, 3), the geom's local frame being MuJoCo's (cylinders and
capsules along local z, planes the local z = 0 plane facing +z). Meshes are triangle
soups in their local frame, padded to a common triangle count.

Rays are ``origin + t * direction``; directions need not be unit, and ``t`` is returned in
units of the direction's length (so camera rays ``R @ ((u - cx)/fx, (v - cy)/fy, 1)`` give
depth along the optical axis). ``t = inf`` where nothing is hit. MJX's own ``mjx.ray`` does
not intersect cylinders, which packaged food is full of; this module does, and vmaps over
pixels and over scenes. Meshes are tested triangle by triangle (no acceleration structure),
so their cost grows with rays x triangles: right for accelerators and simple meshes; for
scanned meshes of 10^5 triangles on a CPU, MuJoCo's BVH-accelerated rays are far faster.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

__all__ = ["PRIMITIVE_TYPES", "GeomGroup", "MeshGroup", "ray_local", "cast", "camera_rays", "quat_to_mat", "mat_to_quat"]

PRIMITIVE_TYPES = ("plane", "sphere", "capsule", "ellipsoid", "cylinder", "box")
EPS = 1e-9


class GeomGroup(NamedTuple):
    """G geoms of one primitive type: ``size`` (G, 3), ``pos`` (G, 3), ``mat`` (G, 3, 3), ``ids`` (G,) int32."""

    size: jax.Array
    pos: jax.Array
    mat: jax.Array
    ids: jax.Array


class MeshGroup(NamedTuple):
    """M meshes: ``triangles`` (M, T, 3, 3) local vertices, ``valid`` (M, T) bool, ``pos``, ``mat``, ``ids``."""

    triangles: jax.Array
    valid: jax.Array
    pos: jax.Array
    mat: jax.Array
    ids: jax.Array


def quat_to_mat(q: jax.Array) -> jax.Array:
    """(..., 4) quaternions (w, x, y, z) -> (..., 3, 3) rotation matrices."""
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def mat_to_quat(r: jax.Array) -> jax.Array:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z) with w >= 0.

    Uses the best-conditioned of the four textbook formulas (largest of 1 + trace and the
    1 + 2 r_ii - trace), so it is exact for rotations by 180 degrees too.
    """
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    cand = jnp.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    k = jnp.argmax(cand, axis=-1)
    s = 2.0 * jnp.sqrt(jnp.maximum(jnp.take_along_axis(cand, k[..., None], -1)[..., 0], 1e-30))
    d21, d02, d10 = r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]
    s21, s02, s10 = r[..., 2, 1] + r[..., 1, 2], r[..., 0, 2] + r[..., 2, 0], r[..., 1, 0] + r[..., 0, 1]
    q = jnp.stack([
        jnp.stack([s / 4, d21 / s, d02 / s, d10 / s], -1),
        jnp.stack([d21 / s, s / 4, s10 / s, s02 / s], -1),
        jnp.stack([d02 / s, s10 / s, s / 4, s21 / s], -1),
        jnp.stack([d10 / s, s02 / s, s21 / s, s / 4], -1),
    ], -2)
    q = jnp.take_along_axis(q, k[..., None, None], -2)[..., 0, :]
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
    return jnp.where(q[..., :1] < 0, -q, q)


def _safe(d: jax.Array) -> jax.Array:
    return jnp.where(jnp.abs(d) < EPS, jnp.where(d < 0, -EPS, EPS), d)


def _first_positive(t0: jax.Array, t1: jax.Array) -> jax.Array:
    """Smaller positive of two candidate parameters (inf if neither)."""
    t0 = jnp.where(t0 > EPS, t0, jnp.inf)
    t1 = jnp.where(t1 > EPS, t1, jnp.inf)
    return jnp.minimum(t0, t1)


def _quadratic(a, b, c) -> jax.Array:
    """First positive root of a t^2 + b t + c (inf if none)."""
    disc = b * b - 4 * a * c
    s = jnp.sqrt(jnp.maximum(disc, 0.0))
    a2 = 2 * _safe(a)
    t = _first_positive((-b - s) / a2, (-b + s) / a2)
    return jnp.where(disc >= 0, t, jnp.inf)


def _sphere(size, o, d):
    return _quadratic(jnp.sum(d * d, -1), 2 * jnp.sum(o * d, -1), jnp.sum(o * o, -1) - size[0] ** 2)


def _ellipsoid(size, o, d):
    return _sphere(jnp.ones(3), o / size, d / size)


def _side(radius, half, o, d):
    """Infinite cylinder along z, clipped to |z| <= half."""
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    t = _quadratic(a, 2 * (o[..., 0] * d[..., 0] + o[..., 1] * d[..., 1]),
                   o[..., 0] ** 2 + o[..., 1] ** 2 - radius ** 2)
    return jnp.where(jnp.abs(o[..., 2] + t * d[..., 2]) <= half, t, jnp.inf)


def _cylinder(size, o, d):
    radius, half = size[0], size[1]
    best = _side(radius, half, o, d)
    for cap in (-half, half):
        t = (cap - o[..., 2]) / _safe(d[..., 2])
        x, y = o[..., 0] + t * d[..., 0], o[..., 1] + t * d[..., 1]
        best = jnp.minimum(best, jnp.where((t > EPS) & (x * x + y * y <= radius ** 2), t, jnp.inf))
    return best


def _capsule(size, o, d):
    radius, half = size[0], size[1]
    best = _side(radius, half, o, d)
    for end in (-half, half):
        best = jnp.minimum(best, _sphere(size, o - jnp.array([0.0, 0.0, end]), d))
    return best


def _box(size, o, d):
    inv = 1.0 / _safe(d)
    t1, t2 = (-size - o) * inv, (size - o) * inv
    near = jnp.max(jnp.minimum(t1, t2), -1)
    far = jnp.min(jnp.maximum(t1, t2), -1)
    return jnp.where((far >= near) & (far > EPS), jnp.where(near > EPS, near, jnp.inf), jnp.inf)


def _plane(size, o, d):
    t = -o[..., 2] / _safe(d[..., 2])
    x, y = o[..., 0] + t * d[..., 0], o[..., 1] + t * d[..., 1]
    inside = ((size[0] <= 0) | (jnp.abs(x) <= size[0])) & ((size[1] <= 0) | (jnp.abs(y) <= size[1]))
    return jnp.where((t > EPS) & (o[..., 2] > 0) & inside, t, jnp.inf)


_LOCAL = {"plane": _plane, "sphere": _sphere, "capsule": _capsule, "ellipsoid": _ellipsoid,
          "cylinder": _cylinder, "box": _box}


def ray_local(kind: str, size: jax.Array, origin: jax.Array, dirs: jax.Array) -> jax.Array:
    """Ray parameters against one primitive in its local frame: (3,), (3,), (N, 3) -> (N,)."""
    return _LOCAL[kind](size, origin, dirs)


TRIANGLE_CHUNK = 128   # triangles tested together: memory (rays x chunk x 3), not rays x triangles


def _mesh_chunk(triangles, valid, o, d):
    """Moller-Trumbore against (C, 3, 3) triangles: (N, 3) local rays -> (N,) first hits."""
    v0, e1, e2 = triangles[:, 0], triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    p = jnp.cross(d[:, None, :], e2[None])                               # (N, C, 3)
    det = jnp.sum(e1[None] * p, -1)
    inv = 1.0 / _safe(det)
    s = o - v0                                                           # (C, 3)
    u = jnp.sum(s[None] * p, -1) * inv
    q = jnp.cross(s, e1)                                                 # (C, 3)
    v = jnp.sum(d[:, None, :] * q[None], -1) * inv
    t = jnp.sum(e2 * q, -1)[None] * inv
    hit = valid[None] & (jnp.abs(det) > 1e-14) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > EPS)
    return jnp.min(jnp.where(hit, t, jnp.inf), axis=-1)


def _mesh(triangles, valid, o, d):
    """First hits against a (T, 3, 3) triangle soup, scanned in chunks of ``TRIANGLE_CHUNK``.

    Scanned meshes have 10^4-10^5 triangles; testing all of them against every ray at once
    would need rays x triangles memory.
    """
    t = triangles.shape[0]
    chunk = min(TRIANGLE_CHUNK, t)
    pad = -t % chunk
    tris = jnp.pad(triangles, ((0, pad), (0, 0), (0, 0))).reshape(-1, chunk, 3, 3)
    ok = jnp.pad(valid, (0, pad)).reshape(-1, chunk)

    def one(best, part):
        return jnp.minimum(best, _mesh_chunk(*part, o, d)), None

    best, _ = jax.lax.scan(one, jnp.full(d.shape[:1], jnp.inf), (tris, ok))
    return best


def _closest(best, best_id, t, geom_id):
    closer = t < best
    return jnp.where(closer, t, best), jnp.where(closer, geom_id, best_id)


def _times(rows: jax.Array, mat: jax.Array) -> jax.Array:
    """``rows @ mat`` for (..., 3) rows and a (3, 3) matrix, as three multiply-adds.

    Under ``vmap`` (a batch of trials, each with its own geom frames) a 3x3 product becomes a
    batched matrix product, which a GPU runs as a GEMM kernel launch of its own: the largest
    JAX kernel of a trial step was one, launched twice per scanned geom (``BENCHMARKS.md``).
    The multiply-adds fuse with the intersection tests around them instead.
    """
    return rows[..., 0:1] * mat[0] + rows[..., 1:2] * mat[1] + rows[..., 2:3] * mat[2]


def cast(origin: jax.Array, dirs: jax.Array, primitives: dict, meshes: MeshGroup | None = None):
    """First hit of every ray among all geoms.

    Args:
      origin: (3,) world ray origin (the camera centre).
      dirs: (N, 3) world directions.
      primitives: {type name: :class:`GeomGroup`} for types in ``PRIMITIVE_TYPES``.
      meshes: optional :class:`MeshGroup`.

    Returns:
      ``(t (N,), geom_id (N,) int32)``: ray parameter (inf: no hit) and the hit geom's id
      (-1: no hit).
    """
    best = jnp.full(dirs.shape[:1], jnp.inf)
    best_id = jnp.full(dirs.shape[:1], -1, jnp.int32)

    def per_geom(fn):
        def one(carry, geom):
            *shape, pos, mat, gid = geom
            t = fn(*shape, _times(origin - pos, mat), _times(dirs, mat))
            return _closest(*carry, t, gid), None
        return one

    for kind, group in primitives.items():
        fn = per_geom(lambda size, o, d, kind=kind: _LOCAL[kind](size, o, d))
        (best, best_id), _ = jax.lax.scan(fn, (best, best_id), tuple(group))
    if meshes is not None:
        (best, best_id), _ = jax.lax.scan(per_geom(_mesh), (best, best_id), tuple(meshes))
    return best, best_id


def camera_rays(intrinsics: jax.Array, rotation: jax.Array, height: int, width: int) -> jax.Array:
    """(H*W, 3) world directions of pixel rays with unit optical-axis component (row-major)."""
    fx, fy, cx, cy = intrinsics
    v, u = jnp.meshgrid(jnp.arange(height, dtype=jnp.float32), jnp.arange(width, dtype=jnp.float32),
                        indexing="ij")
    local = jnp.stack([(u - cx) / fx, (v - cy) / fy, jnp.ones_like(u)], -1).reshape(-1, 3)
    return local @ rotation.T
