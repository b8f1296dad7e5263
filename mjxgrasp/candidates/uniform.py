"""The baseline every grasp-dataset paper reports: grasps at uniform random points of the objects' surfaces.

:func:`uniform_grasps` draws points uniformly by area over every object's surface in the scene
(its render geoms as triangle meshes, :func:`object_surfaces`), each with its outward normal n:

- a suction cup seals there: TCP at the point, approach -n;
- a jaw closes along n through the point: the far pad meets the object where the line through
  the point along -n leaves it (the object's width w there); TCP midway, x = n, approach a
  uniform random direction perpendicular to x with no upward component (the gripper comes from
  above the support). Points where w exceeds the jaw's stroke, or the line does not leave the
  object, are drawn again (at most 20 rounds); the rest is padding (``valid`` False).

No ranking: every candidate scores 0, in draw order. The sampler knows the true geometry (no
camera), as the baselines of simulated datasets do.
"""

from __future__ import annotations

import numpy as np

from .._checks import int_at_least
from ..grasps import GraspSet
from ..grippers import ParallelJaw, SuctionCup

__all__ = ["object_surfaces", "uniform_grasps"]

_ROUNDS = 20


def _primitive(kind: str, size: np.ndarray):
    import trimesh

    if kind == "box":
        return trimesh.creation.box(2 * size)
    if kind == "sphere":
        return trimesh.creation.icosphere(3, radius=size[0])
    if kind == "ellipsoid":
        mesh = trimesh.creation.icosphere(3, radius=1.0)
        mesh.apply_scale(size)
        return mesh
    if kind == "cylinder":
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=48)
    return trimesh.creation.capsule(radius=size[0], height=2 * size[1], count=[24, 24])


def object_surfaces(scene) -> list:
    """One ``trimesh.Trimesh`` per object of ``scene``: its render geoms in the world frame (m)."""
    import trimesh

    parts: list[list] = [[] for _ in scene.objects]
    for kind, entry in scene.geometry.arrays.items():
        for g, obj in enumerate(entry["object"]):
            if obj < 0:
                continue
            if kind == "mesh":
                tris = entry["triangles"][g][entry["valid"][g]].reshape(-1, 3).astype(np.float64)
                mesh = trimesh.Trimesh(tris, np.arange(len(tris)).reshape(-1, 3))
                mesh.merge_vertices()
            else:
                mesh = _primitive(kind, entry["size"][g].astype(np.float64))
            pose = np.eye(4)
            pose[:3, :3], pose[:3, 3] = entry["mat"][g], entry["pos"][g]
            parts[obj].append(mesh.apply_transform(pose))
    return [trimesh.util.concatenate(p) for p in parts]


def _draw(surfaces, areas, count, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` uniform surface points (K, 3), their outward normals and object indices."""
    import trimesh

    objects = rng.choice(len(surfaces), count, p=areas / areas.sum())
    points, normals = np.zeros((count, 3)), np.zeros((count, 3))
    for o in np.unique(objects):
        rows = np.flatnonzero(objects == o)
        p, face = trimesh.sample.sample_surface(surfaces[o], len(rows), seed=int(rng.integers(2**31)))
        points[rows], normals[rows] = p, surfaces[o].face_normals[face]
    return points, normals, objects


def _exit_distance(triangles: np.ndarray, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """(K,) the farthest hit of each ray (origin (K, 3), unit dir (K, 3)) on ``triangles`` (T, 3, 3)
    (Moller-Trumbore), inf where it hits none."""
    v0, e1, e2 = triangles[:, 0], triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    out = np.full(len(origins), -np.inf)
    for start in range(0, len(origins), 64):
        o, d = origins[start:start + 64, None], dirs[start:start + 64, None]            # (k, 1, 3)
        p = np.cross(d, e2)
        det = np.sum(e1 * p, axis=-1)
        inv = 1.0 / np.where(np.abs(det) < 1e-12, np.nan, det)
        s = o - v0
        u = np.sum(s * p, axis=-1) * inv
        q = np.cross(s, e1)
        v = np.sum(d * q, axis=-1) * inv
        t = np.sum(e2 * q, axis=-1) * inv
        hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        out[start:start + 64] = np.where(hit, t, -np.inf).max(axis=1)
    return np.where(np.isfinite(out), out, np.inf)


def _widths(surfaces, points, normals, objects) -> np.ndarray:
    """(K,) metres from each point along -normal to where the line leaves its object (inf: never)."""
    width = np.full(len(points), np.inf)
    for o in np.unique(objects):
        rows = np.flatnonzero(objects == o)
        width[rows] = _exit_distance(surfaces[o].triangles, points[rows] - 1e-6 * normals[rows], -normals[rows])
    return width


def _jaw_frames(normals: np.ndarray, rng) -> np.ndarray:
    """(K, 3, 3) frames: x = normal, z uniform perpendicular to x without an upward component."""
    x = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    a = rng.normal(size=x.shape)
    z = a - np.sum(a * x, axis=1, keepdims=True) * x
    z /= np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-12)
    z = np.where(z[:, 2:3] > 0, -z, z)                   # from above: no upward approach
    return np.stack([x, np.cross(z, x), z], axis=2)


def uniform_grasps(scene, gripper, n: int, *, seed: int = 0) -> GraspSet:
    """``n`` uniform random surface grasps of ``scene``'s objects for ``gripper`` (module docstring)."""
    n = int_at_least("n", n, 1)
    if not isinstance(gripper, (ParallelJaw, SuctionCup)):
        raise TypeError(f"gripper: expected an mjxgrasp.ParallelJaw or SuctionCup, got {type(gripper).__name__}")
    rng = np.random.default_rng(seed)
    surfaces = object_surfaces(scene)
    areas = np.array([s.area for s in surfaces])
    if isinstance(gripper, SuctionCup):
        points, normals, _ = _draw(surfaces, areas, n, rng)
        return GraspSet(points.astype(np.float32), approach=-normals.astype(np.float32),
                        score=np.zeros(n, np.float32))
    kept_p, kept_x = [], []
    for _ in range(_ROUNDS):
        points, normals, objects = _draw(surfaces, areas, n, rng)
        width = _widths(surfaces, points, normals, objects)
        ok = width <= gripper.stroke
        kept_p.append(points[ok] - 0.5 * width[ok, None] * normals[ok])
        kept_x.append(normals[ok])
        if sum(len(k) for k in kept_p) >= n:
            break
    position, x = np.concatenate(kept_p)[:n], np.concatenate(kept_x)[:n]
    k = len(position)
    pad = n - k
    rotation = np.concatenate([_jaw_frames(x, rng), np.tile(np.eye(3), (pad, 1, 1))]) if k else np.tile(np.eye(3), (n, 1, 1))
    position = np.concatenate([position, np.zeros((pad, 3))])
    return GraspSet(position.astype(np.float32), approach=rotation[:, :, 2].astype(np.float32),
                    rotation=rotation.astype(np.float32), score=np.where(np.arange(n) < k, 0.0, -np.inf).astype(np.float32),
                    valid=np.arange(n) < k)
