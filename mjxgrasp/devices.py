"""How much memory JAX's default device has: the bound that batch sizes are checked against up front
(the suction kernel's frames, the MJX engine's trials), before anything is compiled or allocated."""

from __future__ import annotations

import os

import jax

__all__ = ["device_memory"]


def device_memory() -> tuple[int, str]:
    """(bytes, what they are) of JAX's default device: a GPU's allocator limit (``memory_stats``),
    else (a CPU, which reports none) the host's RAM."""
    device = jax.devices()[0]
    limit = (device.memory_stats() or {}).get("bytes_limit")
    if limit:
        return int(limit), f"{device.device_kind} memory"
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")), "host RAM"
