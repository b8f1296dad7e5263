"""Compiled programs kept between processes (mjxgrasp.caches): JAX's persistent compilation cache
and Warp's kernel cache in mjxgrasp's cache folder, each checked in fresh processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

# A fresh process: turns the cache on (any program written, however fast it compiled), compiles
# one program and reports the folder, the cache hits and the result.
_COMPILE = """
import json, jax, jax.numpy as jnp
from mjxgrasp.caches import enable_compile_cache
folder = enable_compile_cache()
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
hits = []
jax.monitoring.register_event_listener(
    lambda event, *a, **k: hits.append(event) if event == "/jax/compilation_cache/cache_hits" else None)
y = jax.jit(lambda x: jnp.cumsum(jnp.sin(x) ** 2))(jnp.arange(12.0))
print(json.dumps({"folder": folder and str(folder), "hits": len(hits), "y": float(y[-1])}))
"""


def _fresh(code: str, cache: Path, **env) -> dict:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MJXGRASP_CACHE": str(cache), "MJXGRASP_COMPILE_CACHE": "1", **env})
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_second_process_loads_what_the_first_compiled(tmp_path):
    first = _fresh(_COMPILE, tmp_path)
    assert first["folder"] == str(tmp_path / "jax") and first["hits"] == 0
    assert any((tmp_path / "jax").iterdir())
    second = _fresh(_COMPILE, tmp_path)
    assert second["hits"] >= 1 and second["y"] == first["y"]


def test_the_environment_turns_the_cache_off(tmp_path):
    off = _fresh(_COMPILE, tmp_path, MJXGRASP_COMPILE_CACHE="0")
    assert off["folder"] is None and off["hits"] == 0
    assert not (tmp_path / "jax").exists()


def test_a_folder_the_user_gave_jax_is_kept(tmp_path):
    mine = tmp_path / "mine"
    code = f"import jax; jax.config.update('jax_compilation_cache_dir', {str(mine)!r})\n" + _COMPILE
    assert _fresh(code, tmp_path)["folder"] == str(mine)
    assert not (tmp_path / "jax").exists()


def test_warp_keeps_its_kernels_in_the_cache_folder(tmp_path):
    pytest.importorskip("warp")
    code = ("import json, warp\nfrom mjxgrasp.caches import warp_kernel_cache\nfolder = warp_kernel_cache()\n"
            "warp.config.quiet = True\nwarp.init()\n"
            "print(json.dumps({'folder': str(folder), 'used': warp.config.kernel_cache_dir}))")
    report = _fresh(code, tmp_path)
    assert report["folder"] == str(tmp_path / "warp")
    assert Path(report["used"]).is_relative_to(tmp_path / "warp")
