"""Depth rendering of scenes by ray casting: MuJoCo C rays on CPUs, batched JAX rays anywhere.

Both engines see the geoms of ``scene.RENDER_GROUPS`` (primitives, supports and visual
meshes; not the convex collision hulls of meshes) and return depth along the optical axis.
"""

from __future__ import annotations

import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from ._checks import fail
from .camera import Camera
from .kernels import raycast as kr

__all__ = ["depth_and_geoms", "render_depth_mujoco", "SceneGeometry", "scene_geometry", "render_depth_batch"]

SLOW_CPU_TESTS = 2e9    # ray-triangle tests beyond which the JAX engine on a CPU takes minutes
_MJ_TYPES = {0: "plane", 2: "sphere", 3: "capsule", 4: "ellipsoid", 5: "cylinder", 6: "box", 7: "mesh"}


def _pixel_dirs(camera: Camera) -> np.ndarray:
    v, u = np.mgrid[0:camera.height, 0:camera.width].astype(np.float64)
    local = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], -1)
    return local.reshape(-1, 3) @ camera.pose[:3, :3].T


def render_depth_mujoco(model, data, camera: Camera, groups) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo C ``mj_multiRay`` from the camera centre through every pixel.

    Returns ``(depth (H, W) float32 metres, 0 = no hit; geom (H, W) int32, -1 = no hit)``.
    """
    import mujoco

    dirs = _pixel_dirs(camera)
    norms = np.linalg.norm(dirs, axis=1)
    unit = dirs / norms[:, None]
    n = len(unit)
    geom = np.zeros(n, np.int32)
    dist = np.zeros(n)
    mujoco.mj_multiRay(model, data, camera.pose[:3, 3].astype(np.float64), unit.reshape(-1),
                       np.asarray(groups, np.uint8), 1, -1, geom, dist, None, n, 1e3)
    hit = dist >= 0
    depth = np.where(hit, dist / norms, 0.0)        # distance along the unit ray -> optical-axis depth
    shape = (camera.height, camera.width)
    return depth.reshape(shape).astype(np.float32), np.where(hit, geom, -1).reshape(shape).astype(np.int32)


class SceneGeometry:
    """The renderable geoms of a compiled MuJoCo model, grouped by type for :mod:`kernels.raycast`.

    Geoms on object bodies move with the objects; ``place(object_poses)`` returns the
    groups for (n, 7) poses (traceable, so it vmaps over a batch of scenes).
    """

    def __init__(self, model, data, groups):
        self.types: dict[str, list[int]] = {}
        for g in range(model.ngeom):
            kind = _MJ_TYPES.get(int(model.geom_type[g]))
            if kind is None or not groups[int(model.geom_group[g])]:
                continue
            self.types.setdefault(kind, []).append(g)
        self.body = np.asarray(model.geom_bodyid)
        # object index of each body with a free joint (in joint order), -1 for static bodies
        free = [int(model.jnt_bodyid[j]) for j in range(model.njnt) if model.jnt_type[j] == 0]
        self.object_of_body = np.full(model.nbody, -1)
        self.object_of_body[free] = np.arange(len(free))
        body_xmat = np.asarray(data.xmat).reshape(-1, 3, 3)
        geom_xmat = np.asarray(data.geom_xmat).reshape(-1, 3, 3)
        # geom pose relative to its body (world pose for static geoms)
        self.local_pos = np.einsum("gji,gj->gi", body_xmat[self.body], data.geom_xpos - data.xpos[self.body])
        self.local_mat = np.einsum("gji,gjk->gik", body_xmat[self.body], geom_xmat)
        self.world_pos, self.world_mat = np.asarray(data.geom_xpos).copy(), geom_xmat.copy()
        self.size = np.asarray(model.geom_size, np.float32)
        self.n_triangles = 0
        if "mesh" in self.types:
            tris = [self._triangles(model, g) for g in self.types["mesh"]]
            t_max = max(len(t) for t in tris)
            self.n_triangles = len(tris) * t_max
            self.triangles = np.zeros((len(tris), t_max, 3, 3), np.float32)
            self.valid = np.zeros((len(tris), t_max), bool)
            for i, t in enumerate(tris):
                self.triangles[i, :len(t)], self.valid[i, :len(t)] = t, True

    @staticmethod
    def _triangles(model, g) -> np.ndarray:
        mesh = int(model.geom_dataid[g])
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        verts = model.mesh_vert[v0:v0 + nv]
        return verts[model.mesh_face[f0:f0 + nf]].astype(np.float32)

    def _poses(self, ids, object_poses):
        ids = np.asarray(ids)
        obj = self.object_of_body[self.body[ids]]
        moving = obj >= 0
        pos, mat = jnp.asarray(self.world_pos[ids], jnp.float32), jnp.asarray(self.world_mat[ids], jnp.float32)
        if not moving.any() or object_poses is None:
            return pos, mat
        p = object_poses[np.maximum(obj, 0)]
        r = kr.quat_to_mat(p[:, 3:])
        moved_pos = p[:, :3] + jnp.einsum("gij,gj->gi", r, jnp.asarray(self.local_pos[ids], jnp.float32))
        moved_mat = r @ jnp.asarray(self.local_mat[ids], jnp.float32)
        keep = jnp.asarray(moving)
        return jnp.where(keep[:, None], moved_pos, pos), jnp.where(keep[:, None, None], moved_mat, mat)

    def place(self, object_poses=None):
        """(primitives dict, MeshGroup or None) with objects at ``object_poses`` (n, 7) (default: model pose)."""
        prims = {}
        for kind, ids in self.types.items():
            if kind == "mesh":
                continue
            pos, mat = self._poses(ids, object_poses)
            prims[kind] = kr.GeomGroup(jnp.asarray(self.size[ids]), pos, mat, jnp.asarray(ids, jnp.int32))
        meshes = None
        if "mesh" in self.types:
            ids = self.types["mesh"]
            pos, mat = self._poses(ids, object_poses)
            meshes = kr.MeshGroup(jnp.asarray(self.triangles), jnp.asarray(self.valid), pos, mat,
                                  jnp.asarray(ids, jnp.int32))
        return prims, meshes


def scene_geometry(scene) -> SceneGeometry:
    """The :class:`SceneGeometry` of a scene's render model (cached on the scene)."""
    from .scene import RENDER_GROUPS

    model, data = scene._render_model
    return SceneGeometry(model, data, RENDER_GROUPS)


@functools.partial(jax.jit, static_argnames=("geometry", "height", "width"))
def _render(object_poses, origins, rotations, intrinsics, *, geometry, height, width):
    def one(poses, origin, rotation, k):
        prims, meshes = geometry.place(poses)
        t, gid = kr.cast(origin, kr.camera_rays(k, rotation, height, width), prims, meshes)
        return (jnp.where(jnp.isfinite(t), t, 0.0).reshape(height, width),
                gid.reshape(height, width))
    return jax.vmap(one)(object_poses, origins, rotations, intrinsics)


def render_depth_batch(scene, cameras, object_poses=None):
    """Depth of B scene states seen by B cameras, in one vmapped JAX call.

    Args:
      scene: a :class:`mjxgrasp.Scene` (its geometry; all cameras of one image size).
      cameras: sequence of B :class:`Camera` with poses.
      object_poses: optional (B, n, 7) object poses (default: the scene's, for all B).

    Returns:
      ``(depth (B, H, W) float32 metres (0 = no hit), geom (B, H, W) int32 (-1 = no hit))``.
    """
    cameras = list(cameras)
    if not cameras or len({(c.width, c.height) for c in cameras}) != 1 or any(c.pose is None for c in cameras):
        fail("cameras", "a non-empty sequence of posed cameras of one image size",
             [(c.width, c.height, c.pose is not None) for c in cameras])
    b = len(cameras)
    geometry = scene._geometry
    tests = b * cameras[0].width * cameras[0].height * geometry.n_triangles
    if tests > SLOW_CPU_TESTS and jax.default_backend() == "cpu":
        warnings.warn(f"JAX ray casting on the CPU against {geometry.n_triangles} mesh triangles "
                      f"({tests:.1e} ray-triangle tests): expect minutes; engine='mujoco' (a BVH) is the "
                      "CPU path, or decimate the mesh", stacklevel=3)
    poses = np.broadcast_to(scene.poses, (b, *scene.poses.shape)) if object_poses is None else object_poses
    poses = np.asarray(poses, np.float32)
    if poses.shape != (b, *scene.poses.shape):
        fail("object_poses", f"shape {(b, *scene.poses.shape)}", f"shape {poses.shape}")
    depth, geom = _render(jnp.asarray(poses), jnp.asarray(np.stack([c.pose[:3, 3] for c in cameras]), jnp.float32),
                          jnp.asarray(np.stack([c.pose[:3, :3] for c in cameras]), jnp.float32),
                          jnp.asarray(np.stack([c.intrinsics for c in cameras])),
                          geometry=geometry, height=cameras[0].height, width=cameras[0].width)
    return np.asarray(depth), np.asarray(geom)


def depth_and_geoms(scene, camera: Camera, engine: str) -> tuple[np.ndarray, np.ndarray]:
    """Depth and hit geom ids of one view with the named ``engine`` ("mujoco" or "jax")."""
    from .scene import RENDER_GROUPS

    if engine == "mujoco":
        model, data = scene._render_model
        return render_depth_mujoco(model, data, camera, RENDER_GROUPS)
    if engine == "jax":
        depth, geom = render_depth_batch(scene, [camera])
        return depth[0], geom[0]
    fail("engine", '"mujoco" or "jax"', repr(engine))
