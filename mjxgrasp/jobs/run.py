"""Running a labelling job into a durable dataset folder, resumable after any kill.

Layout of ``out``:

- ``shards/<unit id>.parquet``: the unit's rows (:mod:`mjxgrasp.jobs.shards`);
- ``scenes/<scene id>.xml``: the MJCF that rebuilds the scene exactly (``Scene.to_mjcf``);
- ``recordings/<unit id>.rrd``: rerun recordings of the first ``recordings`` units
  (:mod:`mjxgrasp.jobs.recordings`);
- ``manifest.json``: schema version, the config and its hash, package versions, the machine and
  its JAX devices (the card), and per completed unit its shard, row count, SHA-256, device and
  stage seconds; failed units with their reason.

Units run on an executor (:mod:`mjxgrasp.jobs.executors`: every local JAX device, or a Ray
cluster); each is committed here as it completes. Nothing is lost: a shard is written to a temporary name, flushed and renamed before the manifest,
itself replaced atomically, lists it, so a unit is either complete in the manifest or absent, and
a run killed at any point resumes (``resume=True``) with the units the manifest lacks. Units are
deterministic, so a resumed job's rows equal an uninterrupted one's.
"""

from __future__ import annotations

import hashlib
import json
import platform
import shutil
import time
from pathlib import Path

from .._checks import fail
from ..caches import enable_compile_cache
from ..files import check_output_path, write_json, write_text
from ..progress import progress
from .config import JobConfig, load_config
from .dataset import MANIFEST, Dataset
from .shards import SCHEMA_VERSION, write_shard
from .executors import UnitOutput, make_executor
from .units import units

__all__ = ["label"]


def package_versions() -> dict:
    """The installed versions of mjxgrasp and its main packages (None where one is missing)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("mjxgrasp", "mujoco", "mujoco-mjx", "jax", "numpy", "pyarrow"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _devices() -> list[str]:
    """The local JAX devices' kinds ("NVIDIA H100 80GB HBM3", "cpu", ...)."""
    import jax

    return [str(getattr(d, "device_kind", "") or d.platform) for d in jax.local_devices()]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _prepare(out: Path, config: JobConfig, resume: bool, overwrite: bool) -> dict:
    """The manifest to continue from (a fresh one unless resuming); refuses another job's folder."""
    manifest_path = out / MANIFEST
    if manifest_path.is_file() and not overwrite:
        manifest = json.loads(manifest_path.read_text())
        if not resume:
            fail("out", "a new folder, or resume=True / --resume to continue the job in it, or overwrite",
                 f"{str(out)!r}, which holds a dataset ({len(manifest['units'])} units done)")
        if manifest.get("config_hash") != config.hash:
            fail("config", f"the config of the job in {str(out)!r} (hash {manifest.get('config_hash')}) to resume it",
                 f"another config (hash {config.hash})")
        return manifest
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        fail("out", "a new or empty folder (or overwrite)", f"{str(out)!r}, which holds other files")
    for sub in ("shards", "scenes", "recordings"):
        shutil.rmtree(out / sub, ignore_errors=True)
    manifest_path.unlink(missing_ok=True)
    return {"schema_version": SCHEMA_VERSION, "config": config.to_dict(), "config_hash": config.hash,
            "versions": package_versions(), "machine": f"{platform.node()} {platform.machine()} {platform.processor()}".strip(),
            "devices": _devices(),
            "units": {}, "failed": {}}


def _commit(out: Path, manifest: dict, done: UnitOutput) -> None:
    """Write a finished unit's scene and shard, then list it in the manifest (replaced atomically);
    a failed unit is listed with its reason."""
    unit = done.unit
    if done.error is not None:
        manifest["failed"][unit.id] = done.error
        write_json(out / MANIFEST, manifest)
        return
    scene_file = out / "scenes" / f"{unit.scene_id}.xml"
    shard = out / "shards" / f"{unit.id}.parquet"
    t0 = time.perf_counter()
    try:
        if not scene_file.is_file():
            write_text(scene_file, done.mjcf)
        write_shard(shard, done.table)
    except OSError as e:                                          # a full disk, a folder made read-only
        fail("out", "a dataset folder that can take the shards",
             f"{str(shard)!r}: {e.strerror or e} (units done so far are kept; resume once fixed)")
    manifest["units"][unit.id] = {
        "shard": str(shard.relative_to(out)), "rows": done.table.num_rows, "sha256": _sha256(shard),
        "scene": str(scene_file.relative_to(out)), "gripper": unit.gripper.name, "source": unit.source.kind,
        "engine": done.engine, "device": done.device,
        "recording": f"recordings/{unit.id}.rrd" if done.recorded else None, "seconds": round(done.seconds, 3),
        "stages": {k: round(v, 4) for k, v in {**done.stages, "writing": time.perf_counter() - t0}.items()}}
    write_json(out / MANIFEST, manifest)


def _executor(executor, backend: str | None, scenes_per_batch):
    """The job's executor: ``executor`` made from its name, with ``scenes_per_batch`` (checked: more
    than 1 only for the local executor on MJX with MuJoCo Warp)."""
    from ..trials.evaluate import default_backend
    from ..trials.mjx_engine import default_impl

    if scenes_per_batch != 1:                      # the local executor checks the number itself
        if executor != "local":
            fail("scenes_per_batch", "1 with an executor other than the local one", repr(scenes_per_batch))
        if (backend or default_backend()) != "mjx" or default_impl() != "warp":
            fail("scenes_per_batch", "1 unless the backend is MJX with MuJoCo Warp (warp-lang installed)",
                 f"{scenes_per_batch!r} with backend {backend or default_backend()!r}")
        return make_executor("local", scenes_per_batch=scenes_per_batch)
    return make_executor(executor) if isinstance(executor, str) else executor


def label(config, out, *, resume: bool = False, overwrite: bool = False, backend: str | None = None,
          workers: int | None = None, executor="local", scenes_per_batch: int = 1) -> Dataset:
    """Label every unit of ``config`` into the dataset folder ``out`` (module docstring).

    Args:
      config: a :class:`~mjxgrasp.jobs.config.JobConfig`, a TOML path, a preset name or a dict.
      out: the dataset folder (created).
      resume: continue the job already in ``out`` (same config hash), skipping its units.
      overwrite: replace whatever dataset ``out`` holds.
      backend, workers: as :func:`mjxgrasp.evaluate`'s.
      executor: "local" (every local JAX device), "ray" (a Ray cluster) or an executor
        (:mod:`mjxgrasp.jobs.executors`).
      scenes_per_batch: with the local executor on MJX with MuJoCo Warp, label this many units
        at a time on each device, those of one gripper and scene structure in shared batches of
        the world engine (:func:`mjxgrasp.jobs.units.label_units`); 1 (the default): one unit at
        a time on the MJX or C engine. The rows are the same either way, up to MuJoCo Warp's
        run-to-run repeatability, and a job may resume with another value.

    Returns:
      The :class:`~mjxgrasp.jobs.dataset.Dataset` in ``out``.
    """
    config = load_config(config)
    executor = _executor(executor, backend, scenes_per_batch)
    enable_compile_cache()
    try:
        Path(out).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        fail("out", "a folder that can be created", f"{str(out)!r} ({e.strerror})")
    out = check_output_path("out", Path(out) / MANIFEST).parent
    manifest = _prepare(out, config, resume, overwrite)
    (out / "shards").mkdir(exist_ok=True)
    (out / "scenes").mkdir(exist_ok=True)
    todo = [u for u in units(config) if u.id not in manifest["units"]]
    manifest["failed"] = {}
    write_json(out / MANIFEST, manifest)
    started, trials = time.perf_counter(), 0
    with progress(len(todo), "units") as bar:
        for done in executor.map(todo, config, out, backend, workers):
            _commit(out, manifest, done)
            trials += 0 if done.table is None else done.table.num_rows
            bar.set_postfix(trials=trials, per_s=f"{trials / (time.perf_counter() - started):.1f}")
            bar.update(1)
    return Dataset.open(out)

