"""Running a labelling job into a durable dataset folder, resumable after any kill.

Layout of ``out``:

- ``shards/<unit id>.parquet``: the unit's rows (:mod:`mjxgrasp.jobs.shards`);
- ``scenes/<scene id>.xml``: the MJCF that rebuilds the scene exactly (``Scene.to_mjcf``);
- ``manifest.json``: schema version, the config and its hash, package versions, the machine,
  and per completed unit its shard, row count and SHA-256; failed units with their reason.

Nothing is lost: a shard is written to a temporary name, flushed and renamed before the manifest,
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
from ..files import check_output_path, write_json, write_text
from ..progress import progress
from .config import JobConfig, load_config
from .shards import SCHEMA_VERSION, unit_table, write_shard
from .units import run_unit, units

__all__ = ["MANIFEST", "label", "read_rows", "summary"]

MANIFEST = "manifest.json"


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("mjxgrasp", "mujoco", "mujoco-mjx", "jax", "numpy", "pyarrow"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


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
    for sub in ("shards", "scenes"):
        shutil.rmtree(out / sub, ignore_errors=True)
    manifest_path.unlink(missing_ok=True)
    return {"schema_version": SCHEMA_VERSION, "config": config.to_dict(), "config_hash": config.hash,
            "versions": _versions(), "machine": f"{platform.node()} {platform.machine()} {platform.processor()}".strip(),
            "units": {}, "failed": {}}


def label(config, out, *, resume: bool = False, overwrite: bool = False, backend: str | None = None,
          workers: int | None = None) -> dict:
    """Label every unit of ``config`` into the dataset folder ``out`` (module docstring).

    Args:
      config: a :class:`~mjxgrasp.jobs.config.JobConfig`, a TOML path, a preset name or a dict.
      out: the dataset folder (created).
      resume: continue the job already in ``out`` (same config hash), skipping its units.
      overwrite: replace whatever dataset ``out`` holds.
      backend, workers: as :func:`mjxgrasp.evaluate`'s.

    Returns:
      The manifest (a dict, as written to ``out/manifest.json``).
    """
    config = load_config(config)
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
    with progress(len(todo), "units") as bar:
        for unit in todo:
            t0 = time.perf_counter()
            try:
                result = run_unit(unit, config, backend=backend, workers=workers)
            except (ValueError, OSError, RuntimeError) as e:        # a scene or source that cannot be built
                manifest["failed"][unit.id] = f"{type(e).__name__}: {e}"
                write_json(out / MANIFEST, manifest)
                bar.update(1)
                continue
            scene_file = out / "scenes" / f"{unit.scene_id}.xml"
            if not scene_file.is_file():
                write_text(scene_file, result.scene.to_mjcf())
            shard = out / "shards" / f"{unit.id}.parquet"
            table = unit_table(result)
            write_shard(shard, table)
            manifest["units"][unit.id] = {
                "shard": str(shard.relative_to(out)), "rows": table.num_rows, "sha256": _sha256(shard),
                "scene": str(scene_file.relative_to(out)), "gripper": unit.gripper.name, "source": unit.source.kind,
                "engine": result.outcomes.engine if result.outcomes is not None else None,
                "seconds": round(time.perf_counter() - t0, 3)}
            write_json(out / MANIFEST, manifest)
            bar.update(1)
    return manifest


def read_rows(out):
    """Every row of the dataset in ``out`` as one pyarrow Table, in unit order (completed units only)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .shards import schema

    out = Path(out)
    if not (out / MANIFEST).is_file():
        fail("out", "a dataset folder (with manifest.json)", repr(str(out)))
    manifest = json.loads((out / MANIFEST).read_text())
    tables = [pq.read_table(out / manifest["units"][uid]["shard"]) for uid in sorted(manifest["units"])]
    return pa.concat_tables(tables) if tables else schema().empty_table()


def summary(out) -> str:
    """Per source x gripper: units, trials, held, dropped, invalid (by reason), seconds of the units."""
    from ..report import table

    out = Path(out)
    rows = read_rows(out).to_pydict()
    manifest = json.loads((out / MANIFEST).read_text())
    groups: dict = {}
    for info in manifest["units"].values():
        g = groups.setdefault((info["source"], info["gripper"]), {"units": 0, "seconds": 0.0})
        g["units"] += 1
        g["seconds"] += info["seconds"]
    lines = []
    for (source, gripper), g in sorted(groups.items()):
        mine = [i for i, (s, gr) in enumerate(zip(rows["source"], rows["gripper"])) if s == source and gr == gripper]
        labels = [rows["label"][i] for i in mine]
        reasons: dict = {}
        for i in mine:
            if rows["label"][i] == "invalid":
                reasons[rows["reason"][i]] = reasons.get(rows["reason"][i], 0) + 1
        lines.append([source, gripper, g["units"], len(mine), labels.count("held"), labels.count("dropped"),
                      ", ".join(f"{r}: {k}" for r, k in sorted(reasons.items())) or "0", f"{g['seconds']:.1f}"])
    failed = manifest.get("failed", {})
    text = table(["source", "gripper", "units", "trials", "held", "dropped", "invalid", "unit s"], lines)
    return text + (f"\n{len(failed)} units failed: " + "; ".join(f"{k}: {v}" for k, v in failed.items())
                   if failed else "")
