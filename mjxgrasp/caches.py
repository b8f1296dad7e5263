"""mjxgrasp's cache folder and the compiled programs kept in it between processes.

Everything derived that is worth keeping across runs lives under :func:`cache_dir`
(``$MJXGRASP_CACHE``, else ``~/.cache/mjxgrasp``): cleaned scans (``ycb/``), convex pieces
(``coacd/``), and the compiled programs, so that a second job, benchmark or evaluation with the
same shapes starts without compiling:

- ``jax/``: JAX's persistent compilation cache (``jax_compilation_cache_dir``): every XLA
  program that took at least :data:`MIN_COMPILE_SECONDS` to compile (the suction and depth
  kernels, the renderer, MJX's rollouts), keyed by JAX on the program, its shapes, the
  backend and the versions; turned on by :func:`enable_compile_cache`, which the ``mjxgrasp``
  command and :func:`mjxgrasp.label` call.
- ``warp/``: NVIDIA Warp's kernel cache (MuJoCo Warp's kernels, ``warp.config.kernel_cache_dir``),
  set by :func:`warp_kernel_cache` before Warp initialises (Warp keeps one by default in its
  own folder; here it sits beside the rest).

``MJXGRASP_COMPILE_CACHE=0`` in the environment turns both off; a folder the user has already
given JAX or Warp is kept. Deleting the folders is always safe (the programs are recompiled).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir", "compile_cache_enabled", "enable_compile_cache", "warp_kernel_cache", "MIN_COMPILE_SECONDS"]

#: Programs that compile faster than this (seconds) are not written (JAX's own default is 1 s).
MIN_COMPILE_SECONDS = 0.5
_OFF = ("0", "false", "no", "off")


def cache_dir() -> Path:
    """The folder of mjxgrasp's derived files: ``$MJXGRASP_CACHE``, else ``~/.cache/mjxgrasp``."""
    root = os.environ.get("MJXGRASP_CACHE") or Path.home() / ".cache" / "mjxgrasp"
    return Path(root)


def compile_cache_enabled() -> bool:
    """Whether compiled programs are kept (``MJXGRASP_COMPILE_CACHE``, default on)."""
    return os.environ.get("MJXGRASP_COMPILE_CACHE", "1").strip().lower() not in _OFF


def enable_compile_cache() -> Path | None:
    """Turn on JAX's persistent compilation cache in ``cache_dir() / "jax"``; returns the folder
    in use: the user's own where ``jax_compilation_cache_dir`` was already set (whatever
    ``MJXGRASP_COMPILE_CACHE`` says: it is JAX's setting), else None where
    ``MJXGRASP_COMPILE_CACHE`` turns it off. Programs compiled before the call are not written."""
    import jax

    if jax.config.jax_compilation_cache_dir:
        return Path(jax.config.jax_compilation_cache_dir)
    if not compile_cache_enabled():
        return None
    folder = cache_dir() / "jax"
    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    return folder


def warp_kernel_cache() -> Path | None:
    """Point NVIDIA Warp's kernel cache at ``cache_dir() / "warp"`` (before Warp initialises; a
    folder already set is kept); returns the folder in use, None where the caches are off."""
    import warp as wp

    if not compile_cache_enabled():
        return None
    if wp.config.kernel_cache_dir is None:
        folder = cache_dir() / "warp"
        folder.mkdir(parents=True, exist_ok=True)
        wp.config.kernel_cache_dir = str(folder)
    return Path(wp.config.kernel_cache_dir)
