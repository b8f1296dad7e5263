"""Pure JAX array kernels of mjxgrasp (shipped as ``mjxgrasp.kernels``).

No mujoco, no file I/O, no rerun: arrays in, arrays out, jit- and vmap-able.
"""

from . import boxes, depth, plane, raycast, suction, templates

__all__ = ["boxes", "depth", "plane", "raycast", "suction", "templates"]
