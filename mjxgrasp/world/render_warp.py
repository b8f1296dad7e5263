"""Batched depth rendering with MuJoCo Warp's ray-tracing renderer (a BVH over geoms and meshes).

The JAX ray caster (:mod:`mjxgrasp.kernels.raycast`) tests every ray against every triangle:
its cost is rays x triangles, fine for primitives and prism hulls, and hundreds of times too
slow for scanned meshes (16,384 triangles each). MuJoCo Warp (the GPU MuJoCo that mujoco-mjx
carries, ``mujoco.mjx.third_party.mujoco_warp``) ships a batch renderer that walks a bounding
volume hierarchy: one over the geoms of every world (refitted each frame) and one per mesh
(built once, in the mesh's frame). :class:`WarpDepthRenderer` drives it for B states of one
scene seen by one camera, the same frames as :func:`mjxgrasp.world.render.render_depth_batch`:

* the camera is added to the scene's MJCF as a MuJoCo camera with the pinhole's exact
  intrinsics (sensor size = image size, so focal length and principal point are in pixels);
  MuJoCo looks along -z with y up, the :class:`~mjxgrasp.Camera` pose along +z with y down;
* only the geoms of :data:`~mjxgrasp.world.render.RENDER_GROUPS` are drawn (primitives,
  supports, visual meshes; not the convex collision hulls);
* depth is along the optical axis, metres, 0 where nothing is hit; geom ids -1 there.

``tests/test_render_warp.py`` compares its frames with MuJoCo C's ``mj_multiRay`` pixel by
pixel; ``mjxgrasp bench render`` times it beside the JAX caster and MuJoCo C. On a GPU the
per-frame work (kinematics, BVH refit, render) is one captured CUDA graph. Warp also runs on
CPUs (its kernels compiled for the host), which is what the tests use where no GPU is present.

Needs warp-lang (``pip install "mjxgrasp[warp]"``); imports mujoco, not rerun.
"""

from __future__ import annotations

import numpy as np

from .._checks import fail, int_at_least
from ..camera import Camera
from .render import RENDER_GROUPS

__all__ = ["WarpDepthRenderer", "camera_mjcf_frame"]

#: MuJoCo's near clipping distance for the added camera, as a fraction of the model's extent:
#: MuJoCo Warp starts its rays on the near plane, so it must lie closer than anything seen.
ZNEAR = 1e-4
_FLIP_YZ = np.diag([1.0, -1.0, -1.0])


def camera_mjcf_frame(camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A :class:`Camera` as a MuJoCo camera: ``(pos (3,), quat (4,) w-x-y-z, principal (2,))``.

    ``principal`` is the principal point's offset from the image centre in pixels (MuJoCo's
    ``principal`` with a sensor of width x height units), sign-converted for MuJoCo's y-up
    frame: pixel ``(u, v)``'s ray passes through ``((u - cx) / fx, (v - cy) / fy, 1)`` in the
    pinhole frame, as :func:`mjxgrasp.kernels.raycast.camera_rays` casts it.
    """
    import mujoco

    if camera.pose is None:
        fail("camera", "a Camera with a pose", "a Camera without one")
    rotation = np.asarray(camera.pose[:3, :3], np.float64) @ _FLIP_YZ
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.reshape(-1))
    principal = np.array([camera.width / 2 - 0.5 - camera.cx, camera.height / 2 - 0.5 - camera.cy])
    return np.asarray(camera.pose[:3, 3], np.float64), quat, principal


def _model_with_camera(scene, camera: Camera):
    """The scene's MJCF compiled with ``camera`` added (the last camera of the model)."""
    import mujoco

    spec = mujoco.MjSpec.from_string(scene.to_mjcf())
    pos, quat, principal = camera_mjcf_frame(camera)
    spec.worldbody.add_camera(name="mjxgrasp_depth", pos=pos, quat=quat,
                              resolution=[camera.width, camera.height],
                              sensor_size=[camera.width, camera.height],
                              focal_length=[camera.fx, camera.fy], principal_length=principal)
    spec.visual.map.znear = ZNEAR
    model = spec.compile()
    return model, model.ncam - 1


class WarpDepthRenderer:
    """Depth and geom ids of B states of one scene seen by one camera, by MuJoCo Warp.

    Args:
      scene: a :class:`mjxgrasp.Scene`.
      camera: a posed :class:`~mjxgrasp.Camera` (its image size, intrinsics and pose are fixed
        for the renderer's life).
      batch: B, the number of scene states each :meth:`render` call draws (static: the render
        context holds B worlds).
      device: a Warp device name ("cuda:0", "cpu"), or None for Warp's preferred device.

    Building one compiles (first use in a process, or an empty Warp kernel cache: tens of
    seconds on a CPU) and builds the mesh BVHs; each :meth:`render` then costs one upload of
    the poses and the frames' work.
    """

    def __init__(self, scene, camera: Camera, batch: int, device: str | None = None):
        import mujoco
        import warp as wp
        from mujoco.mjx.third_party import mujoco_warp as mjw

        from ..trials.mjx_engine import _configure_warp

        _configure_warp()
        if any(scene.fixed):
            fail("scene", "a scene without fixed objects (each frame sets every object's pose)",
                 f"objects {[i for i, f in enumerate(scene.fixed) if f]} fixed")
        self.batch = int_at_least("batch", batch, 1)
        self.width, self.height = camera.width, camera.height
        self.n_objects = len(scene.objects)
        model, camera_id = _model_with_camera(scene, camera)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        self._qpos0 = np.asarray(data.qpos, np.float32)
        self._object_qpos = np.array([model.jnt_qposadr[model.joint(f"object{i}_joint").id]
                                      for i in range(self.n_objects)], np.int64)
        self.wp, self.mjw = wp, mjw
        self.device = wp.get_device(device)
        with wp.ScopedDevice(self.device):
            self.m = mjw.put_model(model)
            self.d = mjw.put_data(model, data, nworld=self.batch)
            groups = [g for g, on in enumerate(RENDER_GROUPS) if on]
            self.rc = mjw.create_render_context(
                model, nworld=self.batch, cam_res=(self.width, self.height), render_rgb=False,
                render_depth=True, render_seg=True, use_textures=False, use_shadows=False,
                enabled_geom_groups=groups, cam_active=[camera_id])
        # the one active camera's pixels in the render buffers (read once: each read is a device copy)
        n = self.width * self.height
        depth_start, seg_start = int(self.rc.depth_adr.numpy()[0]), int(self.rc.seg_adr.numpy()[0])
        self._depth_pixels, self._seg_pixels = slice(depth_start, depth_start + n), slice(seg_start, seg_start + n)
        self._graph = None

    def _frame(self) -> None:
        """Kinematics, camera frames, BVH refit and the render of every world."""
        self.mjw.kinematics(self.m, self.d)
        self.mjw.camlight(self.m, self.d)
        self.mjw.refit_bvh(self.m, self.d, self.rc)
        self.mjw.render(self.m, self.d, self.rc)

    def render_device(self, object_poses: np.ndarray) -> None:
        """Draw B states (B, n, 7) (position m, quaternion w-x-y-z per object) into the render
        context's buffers, without copying them back (``wp.synchronize`` to wait)."""
        poses = np.asarray(object_poses, np.float32)
        if poses.shape != (self.batch, self.n_objects, 7):
            fail("object_poses", f"shape {(self.batch, self.n_objects, 7)} (batch, objects, pos + quat)",
                 f"shape {poses.shape}")
        qpos = np.broadcast_to(self._qpos0, (self.batch, len(self._qpos0))).copy()
        idx = self._object_qpos[:, None] + np.arange(7)
        qpos[:, idx] = poses
        wp = self.wp
        with wp.ScopedDevice(self.device):
            self.d.qpos.assign(qpos)
            if not self.device.is_cuda:
                self._frame()
                return
            if self._graph is None:
                self._frame()                                    # load every kernel before capturing
                with wp.ScopedCapture(device=self.device) as capture:
                    self._frame()
                self._graph = capture.graph
            wp.capture_launch(self._graph)

    def render(self, object_poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Depth (B, H, W) float32 metres along the optical axis (0: no hit) and geom ids
        (B, H, W) int32 (-1: no hit) of B states (B, n, 7) of the scene's objects."""
        self.render_device(object_poses)
        shape = (self.batch, self.height, self.width)
        depth = self.rc.depth_data.numpy()[:, self._depth_pixels].reshape(shape).astype(np.float32)
        geom = self.rc.seg_data.numpy()[:, self._seg_pixels, 0].reshape(shape)
        return depth, np.where(depth > 0, geom, -1).astype(np.int32)
