"""Depth rendering of scenes by ray casting: MuJoCo C rays on CPUs, batched JAX rays anywhere.

Both engines see the geoms of :data:`RENDER_GROUPS` (primitives, supports and visual
meshes; not the convex collision hulls of meshes) and return depth along the optical axis.
"""

from __future__ import annotations

import copy
import functools
import multiprocessing
import warnings
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import fail, int_at_least
from ..camera import Camera
from ..kernels import raycast as kr
from ..kernels.precision import full_precision
from ..workers import default_workers

__all__ = ["RENDER_GROUPS", "MIN_RAYS_PER_THREAD", "depth_and_geoms", "ray_threads", "render_depth_mujoco",
           "SceneGeometry", "scene_geometry", "place", "render_arrays", "render_depth_batch"]

#: Geom groups depth cameras see (MuJoCo's ``geomgroup`` flags): 0 primitives and supports, 2 visual meshes
#: (group 3, the convex collision hulls of meshes, is not rendered).
RENDER_GROUPS = (1, 0, 1, 0, 0, 0)

SLOW_CPU_TESTS = 2e9    # ray-triangle tests beyond which the JAX engine on a CPU takes minutes
_MJ_TYPES = {0: "plane", 2: "sphere", 3: "capsule", 4: "ellipsoid", 5: "cylinder", 6: "box", 7: "mesh"}


#: Rays per thread below which :func:`render_depth_mujoco` does not split a frame further (a
#: thread and its copy of the data cost about a millisecond; 640x480 is 307,200 rays).
MIN_RAYS_PER_THREAD = 16384


@functools.lru_cache(maxsize=16)
def _unit_rays(width: int, height: int, fx: float, fy: float, cx: float, cy: float,
               rotation: bytes) -> tuple[np.ndarray, np.ndarray]:
    """A camera's pixel rays in the world frame: unit directions (H * W * 3,) flat, row-major, and
    the length (H * W,) of each pixel's ray at unit depth; cached per intrinsics and orientation."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    local = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], -1).reshape(-1, 3)
    dirs = local @ np.frombuffer(rotation, np.float64).reshape(3, 3).T
    norms = np.linalg.norm(dirs, axis=1)
    unit = np.ascontiguousarray((dirs / norms[:, None]).reshape(-1))
    unit.flags.writeable = norms.flags.writeable = False
    return unit, norms


def ray_threads(n_rays: int, threads: int | None = None) -> int:
    """Threads :func:`render_depth_mujoco` casts ``n_rays`` rays on: ``threads``, by default every
    core this process may use, or one in a worker process of a pool (``multiprocessing``: the
    pool already spreads its work over the cores); at most one per :data:`MIN_RAYS_PER_THREAD` rays."""
    if threads is None:
        threads = default_workers() if multiprocessing.parent_process() is None else 1
    return max(1, min(int_at_least("threads", threads, 1), n_rays // MIN_RAYS_PER_THREAD))


def render_depth_mujoco(model, data, camera: Camera, groups,
                        threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo C ``mj_multiRay`` from the camera centre through every pixel, on several threads.

    Args:
      model, data: the scene's render model and its state (``Scene.render_model``).
      camera: a posed :class:`Camera`.
      groups: the geom groups seen (:data:`RENDER_GROUPS`).
      threads: threads casting the rays (contiguous blocks of pixels, each on its own copy of
        ``data``: ``mj_multiRay`` works on the data's stack); default and cap as
        :func:`ray_threads`. MuJoCo releases Python's lock while it casts, and each ray is
        independent: the frame is the same at any count.

    Returns ``(depth (H, W) float32 metres, 0 = no hit; geom (H, W) int32, -1 = no hit)``.
    """
    import mujoco

    rotation = np.ascontiguousarray(camera.pose[:3, :3], np.float64).tobytes()
    unit, norms = _unit_rays(camera.width, camera.height, float(camera.fx), float(camera.fy), float(camera.cx),
                             float(camera.cy), rotation)
    n = len(norms)
    geom = np.zeros(n, np.int32)
    dist = np.zeros(n)
    origin = camera.pose[:3, 3].astype(np.float64)
    flags = np.asarray(groups, np.uint8)
    parts = ray_threads(n, threads)
    bounds = np.linspace(0, n, parts + 1).astype(int)

    def cast(i: int) -> None:
        lo, hi = bounds[i], bounds[i + 1]
        own = data if parts == 1 else copy.copy(data)
        mujoco.mj_multiRay(model, own, origin, unit[3 * lo:3 * hi], flags, 1, -1, geom[lo:hi], dist[lo:hi], None,
                           hi - lo, 1e3)

    if parts == 1:
        cast(0)
    else:                   # a pool per call: no threads left alive when a worker pool forks this process
        with ThreadPoolExecutor(parts) as pool:
            list(pool.map(cast, range(parts)))
    hit = dist >= 0
    depth = np.where(hit, dist / norms, 0.0)        # distance along the unit ray -> optical-axis depth
    shape = (camera.height, camera.width)
    return depth.reshape(shape).astype(np.float32), np.where(hit, geom, -1).reshape(shape).astype(np.int32)


class SceneGeometry:
    """The renderable geoms of a compiled MuJoCo model as arrays for :mod:`kernels.raycast`.

    ``arrays`` is a pytree (dict of NumPy arrays, one entry per geom type present) that the
    jitted renderer takes as a traced input: scenes of the same structure (geom types and
    counts, triangle counts) share one compiled program, and nothing of a scene is baked
    into the program. Geoms on object bodies move with the objects (:func:`place`).

    Per type: ``size`` (G, 3), ``pos`` / ``mat`` (G, 3) / (G, 3, 3) world pose in the model's
    state, ``local_pos`` / ``local_mat`` the pose in the geom's body frame, ``object`` (G,)
    the object index (-1: static), ``ids`` (G,) MuJoCo geom ids; meshes add ``triangles``
    (M, T, 3, 3) and ``valid`` (M, T).
    """

    def __init__(self, model, data, groups):
        kinds: dict[str, list[int]] = {}
        for g in range(model.ngeom):
            kind = _MJ_TYPES.get(int(model.geom_type[g]))
            if kind is not None and groups[int(model.geom_group[g])]:
                kinds.setdefault(kind, []).append(g)
        body = np.asarray(model.geom_bodyid)
        free = [int(model.jnt_bodyid[j]) for j in range(model.njnt) if model.jnt_type[j] == 0]
        object_of_body = np.full(model.nbody, -1, np.int32)
        object_of_body[free] = np.arange(len(free))
        body_xmat = np.asarray(data.xmat).reshape(-1, 3, 3)
        geom_xmat = np.asarray(data.geom_xmat).reshape(-1, 3, 3)
        local_pos = np.einsum("gji,gj->gi", body_xmat[body], data.geom_xpos - data.xpos[body])
        local_mat = np.einsum("gji,gjk->gik", body_xmat[body], geom_xmat)
        #: (ngeom,) object index of every geom id (-1: static or not an object's).
        self.geom_object = object_of_body[body]
        self.arrays: dict[str, dict[str, np.ndarray]] = {}
        self.n_triangles = 0
        for kind, ids in sorted(kinds.items()):
            ids = np.asarray(ids)
            entry = dict(size=np.asarray(model.geom_size[ids], np.float32),
                         pos=np.asarray(data.geom_xpos[ids], np.float32), mat=geom_xmat[ids].astype(np.float32),
                         local_pos=local_pos[ids].astype(np.float32), local_mat=local_mat[ids].astype(np.float32),
                         object=object_of_body[body[ids]], ids=ids.astype(np.int32))
            if kind == "mesh":
                tris = [self._triangles(model, g) for g in ids]
                t_max = max(len(t) for t in tris)
                entry["triangles"] = np.zeros((len(tris), t_max, 3, 3), np.float32)
                entry["valid"] = np.zeros((len(tris), t_max), bool)
                for i, t in enumerate(tris):
                    entry["triangles"][i, :len(t)], entry["valid"][i, :len(t)] = t, True
                self.n_triangles = len(tris) * t_max
            self.arrays[kind] = entry

    @staticmethod
    def _triangles(model, g) -> np.ndarray:
        mesh = int(model.geom_dataid[g])
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        verts = model.mesh_vert[v0:v0 + nv]
        return verts[model.mesh_face[f0:f0 + nf]].astype(np.float32)


def _moved(entry, object_poses):
    """World poses of a geom group with the objects at ``object_poses`` (n, 7); traceable."""
    moving = entry["object"] >= 0
    p = object_poses[jnp.maximum(entry["object"], 0)]
    r = kr.quat_to_mat(p[:, 3:])
    pos = p[:, :3] + jnp.einsum("gij,gj->gi", r, entry["local_pos"])
    mat = r @ entry["local_mat"]
    return (jnp.where(moving[:, None], pos, entry["pos"]), jnp.where(moving[:, None, None], mat, entry["mat"]))


def place(arrays, object_poses):
    """(primitive groups, mesh group or None) of :class:`SceneGeometry` arrays at ``object_poses``."""
    prims, meshes = {}, None
    for kind, entry in arrays.items():
        pos, mat = _moved(entry, object_poses)
        if kind == "mesh":
            meshes = kr.MeshGroup(entry["triangles"], entry["valid"], pos, mat, entry["ids"])
        else:
            prims[kind] = kr.GeomGroup(entry["size"], pos, mat, entry["ids"])
    return prims, meshes


def scene_geometry(scene) -> SceneGeometry:
    """The :class:`SceneGeometry` of a scene's render model."""
    model, data = scene.render_model
    return SceneGeometry(model, data, RENDER_GROUPS)


@functools.partial(jax.jit, static_argnames=("height", "width"))
@full_precision
def render_arrays(arrays, object_poses, origins, rotations, intrinsics, *, height, width):
    """Depth (B, H, W) metres (0: no hit) and geom ids (B, H, W) (-1: no hit) of B scene states.

    Args:
      arrays: :attr:`SceneGeometry.arrays` (shared by the batch).
      object_poses: (B, n, 7); origins: (B, 3); rotations: (B, 3, 3) camera-to-world;
      intrinsics: (B, 4) ``(fx, fy, cx, cy)``.

    Matrix products run at full float32 precision, on GPUs too (not TF32: a 1e-3 relative error
    would move a hit at 0.5 m by half a millimetre).
    """
    def one(poses, origin, rotation, k):
        prims, meshes = place(arrays, poses)
        t, gid = kr.cast(origin, kr.camera_rays(k, rotation, height, width), prims, meshes)
        return jnp.where(jnp.isfinite(t), t, 0.0).reshape(height, width), gid.reshape(height, width)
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
    geometry = scene.geometry
    tests = b * cameras[0].width * cameras[0].height * geometry.n_triangles
    if tests > SLOW_CPU_TESTS and jax.default_backend() == "cpu":
        warnings.warn(f"JAX ray casting on the CPU against {geometry.n_triangles} mesh triangles "
                      f"({tests:.1e} ray-triangle tests): expect minutes; engine='mujoco' (a BVH) is the "
                      "CPU path, or decimate the mesh", stacklevel=3)
    poses = np.broadcast_to(scene.poses, (b, *scene.poses.shape)) if object_poses is None else object_poses
    poses = np.asarray(poses, np.float32)
    if poses.shape != (b, *scene.poses.shape):
        fail("object_poses", f"shape {(b, *scene.poses.shape)}", f"shape {poses.shape}")
    depth, geom = render_arrays(geometry.arrays, jnp.asarray(poses),
                                jnp.asarray(np.stack([c.pose[:3, 3] for c in cameras]), jnp.float32),
                                jnp.asarray(np.stack([c.pose[:3, :3] for c in cameras]), jnp.float32),
                                jnp.asarray(np.stack([c.intrinsics for c in cameras])),
                                height=cameras[0].height, width=cameras[0].width)
    return np.asarray(depth), np.asarray(geom)


def depth_and_geoms(scene, camera: Camera, engine: str) -> tuple[np.ndarray, np.ndarray]:
    """Depth and hit geom ids of one view with the named ``engine`` ("mujoco" or "jax")."""
    if engine == "mujoco":
        model, data = scene.render_model
        return render_depth_mujoco(model, data, camera, RENDER_GROUPS)
    if engine == "jax":
        depth, geom = render_depth_batch(scene, [camera])
        return depth[0], geom[0]
    fail("engine", '"mujoco" or "jax"', repr(engine))
