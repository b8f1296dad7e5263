"""Reading depth images and camera files; writing grasps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ._checks import fail, positive_number
from .camera import DEPTH_RANGE, Camera, DepthFrame, implausible_depth, unit_hint

__all__ = ["load_depth", "load_camera", "load_frame", "read_json"]

MILLIMETRE = 0.001


def _existing_file(path: Path, name: str, what: str) -> None:
    """A ValueError naming ``name`` unless ``path`` is an existing file (not a directory)."""
    if not path.is_file():
        why = "a directory" if path.is_dir() else "no such file"
        fail(name, f"an existing {what}", f"{str(path)!r} ({why})")


def _read_npy(path: Path) -> np.ndarray:
    """The array in a ``.npy`` file; a corrupt or pickled file is a ValueError naming ``depth``."""
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        fail("depth", "a readable .npy file of numbers", f"{str(path)!r}: {e}")


def _read_png(path: Path) -> np.ndarray:
    """(H, W) uint16 pixels of a 16-bit single-channel PNG; anything else is a ValueError naming ``depth``."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            raw, mode = np.asarray(im), im.mode
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as e:
        fail("depth", "a readable 16-bit PNG file", f"{str(path)!r}: {e}")
    if raw.dtype != np.uint16:
        fail("depth", "a 16-bit single-channel PNG (depth in sensor units)",
             f"{str(path)!r} with mode {mode} ({raw.dtype}, shape {raw.shape})")
    return raw


def load_depth(path, depth_scale: float | None = None) -> np.ndarray:
    """Depth image in metres from ``.npy`` or 16-bit ``.png``.

    ``.npy`` holding floats is read as metres (multiplied by ``depth_scale`` if given);
    integer ``.npy`` and 16-bit PNG hold sensor units, metres = value * ``depth_scale``
    (default 0.001: millimetres, the RealSense / Kinect convention). 0 stays missing.
    The result must be plausible metres (median valid depth within 0.05..20 m, see
    :func:`mjxgrasp.camera.implausible_depth`); otherwise the ValueError names
    ``depth_scale`` and suggests the one that fits (e.g. 0.001 for millimetres).

    Returns:
      (H, W) float32 metres.
    """
    path = Path(path)
    scale = None if depth_scale is None else positive_number("depth_scale", depth_scale)
    _existing_file(path, "depth", ".npy or .png file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        raw = _read_npy(path)
    elif suffix == ".png":
        raw = _read_png(path)
    else:
        fail("depth", "a .npy (metres) or 16-bit .png (millimetres) file", repr(str(path)))
    if raw.ndim != 2 or raw.dtype.kind not in "fiu":
        fail("depth", "a 2-D numeric image", f"{str(path)!r} with shape {raw.shape} and dtype {raw.dtype}")
    used = scale if scale is not None else 1.0 if raw.dtype.kind == "f" else MILLIMETRE
    depth = (raw.astype(np.float64) * used).astype(np.float32)
    bad = implausible_depth(depth)
    if bad:
        fix = "" if bad[1] is None else f"; pass depth_scale={used * bad[1]:g} (CLI: --depth-scale)"
        fail("depth_scale", f"metres per unit of {str(path)!r} giving {DEPTH_RANGE}",
             f"{used:g}{' (the default)' if scale is None else ''}: {unit_hint(*bad)}{fix}")
    return depth


def read_json(path, name: str, what: str = "JSON file"):
    """The JSON value in ``path``; a missing, unreadable or invalid file is a ValueError naming ``name``."""
    path = Path(path)
    _existing_file(path, name, what)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as e:
        fail(name, f"a readable {what}", f"{str(path)!r}: {e}")
    except json.JSONDecodeError as e:
        fail(name, "valid JSON", f"{str(path)!r}: {e}")


def load_camera(path) -> Camera:
    """Camera from a JSON file with fx, fy, cx, cy, width, height and optionally a 4x4 ``pose``."""
    return Camera.from_dict(read_json(path, "camera"))


def load_frame(depth_path, camera_path, depth_scale: float | None = None) -> DepthFrame:
    """:class:`DepthFrame` from a depth file and a camera JSON file."""
    return DepthFrame(load_depth(depth_path, depth_scale), load_camera(camera_path))
