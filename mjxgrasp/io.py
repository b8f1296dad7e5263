"""Reading depth images and camera files; writing grasps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ._checks import fail, positive_number
from .camera import Camera, DepthFrame

__all__ = ["load_depth", "load_camera", "load_frame", "read_json"]

MILLIMETRE = 0.001


def load_depth(path, depth_scale: float | None = None) -> np.ndarray:
    """Depth image in metres from ``.npy`` or 16-bit ``.png``.

    ``.npy`` holding floats is read as metres (multiplied by ``depth_scale`` if given);
    integer ``.npy`` and 16-bit PNG hold sensor units, metres = value * ``depth_scale``
    (default 0.001: millimetres, the RealSense / Kinect convention). 0 stays missing.

    Returns:
      (H, W) float32 metres.
    """
    path = Path(path)
    scale = None if depth_scale is None else positive_number("depth_scale", depth_scale)
    if not path.is_file():
        fail("depth", "an existing .npy or .png file", f"{str(path)!r} (no such file)")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        raw = np.load(path, allow_pickle=False)
    elif suffix == ".png":
        from PIL import Image

        with Image.open(path) as im:
            raw = np.asarray(im)
        if raw.dtype != np.uint16:
            fail("depth", "a 16-bit single-channel PNG (depth in sensor units)",
                 f"{str(path)!r} with mode {im.mode} ({raw.dtype}, shape {raw.shape})")
    else:
        fail("depth", "a .npy (metres) or 16-bit .png (millimetres) file", repr(str(path)))
    if raw.ndim != 2 or raw.dtype.kind not in "fiu":
        fail("depth", "a 2-D numeric image", f"{str(path)!r} with shape {raw.shape} and dtype {raw.dtype}")
    if raw.dtype.kind == "f":
        return (raw * (1.0 if scale is None else scale)).astype(np.float32)
    return (raw.astype(np.float64) * (MILLIMETRE if scale is None else scale)).astype(np.float32)


def read_json(path, name: str, what: str = "JSON file"):
    """The JSON value in ``path``; a missing file or invalid JSON is a ValueError naming ``name``."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        fail(name, f"an existing {what}", f"{str(path)!r} (no such file)")
    except json.JSONDecodeError as e:
        fail(name, "valid JSON", f"{str(path)!r}: {e}")


def load_camera(path) -> Camera:
    """Camera from a JSON file with fx, fy, cx, cy, width, height and optionally a 4x4 ``pose``."""
    return Camera.from_dict(read_json(path, "camera"))


def load_frame(depth_path, camera_path, depth_scale: float | None = None) -> DepthFrame:
    """:class:`DepthFrame` from a depth file and a camera JSON file."""
    return DepthFrame(load_depth(depth_path, depth_scale), load_camera(camera_path))
