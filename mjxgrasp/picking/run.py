"""``mg.picking.evaluate_picking``: a picking evaluation run end to end, written to a folder.

The folder gets:

- ``table.md`` / ``table.csv``: one row per method (:mod:`mjxgrasp.picking.tables`);
- ``cycles.csv``: one row per cycle and method: tray, step, objects, candidates, processing ms,
  the attempts' ranks, labels, reasons and objects, and the attempt that held (0: none);
- ``success_vs_time.png``, ``success_by_category.png`` (with matplotlib installed);
- ``recordings/*.rrd``: the sampled cycles (with rerun-sdk installed; config ``recordings``);
- ``config.json`` and ``cycles.jsonl``: the expanded config and every cycle as it finished (one
  JSON line each, flushed to disk after each step): a killed run goes on from there with
  ``resume=True`` (``--resume``) and gives the results of an uninterrupted one; resumed with more
  ``cycles`` (``--cycles N``), a finished run goes on to them (the first cycles stay as they were);
- ``summary.json``: the expanded config, the device that ran the methods (JAX's default), the
  CPU and workers that ran the trials, package versions, seconds, the trials simulated (after
  the sharing of identical grasps) and what was skipped.
"""

from __future__ import annotations

import csv
import io
import os
import time
from dataclasses import dataclass
from pathlib import Path

from .._checks import fail, int_at_least
from ..files import write_json, write_text
from .config import PickingConfig, load_picking_config
from .methods import make_methods
from .protocol import run_cycles
from .tables import Row, category_rates, markdown, rows, write_csv

__all__ = ["PickingResult", "evaluate_picking"]


@dataclass(frozen=True)
class PickingResult:
    """What :func:`evaluate_picking` measured: ``table`` (a :class:`~mjxgrasp.picking.tables.Row`
    per method), ``cycles``, ``summary`` (as ``summary.json``) and the files written."""

    table: list[Row]
    cycles: list
    summary: dict
    files: list[Path]

    def markdown(self) -> str:
        """The table in Markdown, the methods' device in the time column's header."""
        return markdown(self.table, self.summary.get("device"))


def _cycles_csv(cycles) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["method", "tray", "step", "objects", "candidates", "ms", "success_at", "ranks", "labels", "reasons",
                "objects_touched"])
    for c in cycles:
        w.writerow([c.method, c.tray, c.step, c.objects, c.candidates, f"{1e3 * c.seconds:.3f}", c.success_at,
                    " ".join(str(a.rank) for a in c.attempts), " ".join(a.label for a in c.attempts),
                    ";".join(a.reason for a in c.attempts), " ".join(a.name or "-" for a in c.attempts)])
    return buf.getvalue()


def _environment(workers: int) -> dict:
    import platform

    from ..bench.common import cpu_name, device_name
    from ..jobs.run import package_versions

    return {"device": device_name(), "cpu": f"{cpu_name() or platform.processor() or 'unknown'}, {os.cpu_count()} cores",
            "trial_workers": workers, "versions": package_versions()}


def _older_scenes_table(saved: dict) -> dict:
    """A saved ``config.json`` as this version writes it: runs before 2026-12-18 wrote a preset's
    ``[scenes]`` with the mesh keys' defaults (``scale``, ``decompose``), which a preset leaves out."""
    scenes = saved.get("scenes")
    if isinstance(scenes, dict) and "meshes" not in scenes:
        saved = {**saved, "scenes": {k: v for k, v in scenes.items() if k not in ("scale", "decompose")}}
    return saved


def _checkpoint(out: Path, config: PickingConfig, resume: bool) -> list:
    """The cycles of an earlier run in ``out`` to go on from (``resume``), after checking that it
    ran this config; a new run's ``config.json`` and empty journal otherwise."""
    import json

    from .protocol import Cycle

    journal, saved = out / "cycles.jsonl", out / "config.json"
    expanded = json.loads(json.dumps(config.to_dict()))
    if not resume:
        if journal.exists():
            fail("out", "a folder without an earlier run's cycles.jsonl (or resume=True / --resume to go on with it)",
                 repr(str(out)))
        write_json(saved, expanded)
        journal.write_text("")
        return []
    if not journal.exists() or not saved.exists():
        fail("resume", f"a folder with a run's config.json and cycles.jsonl in {str(out)!r}", "none there")
    before = _older_scenes_table(json.loads(saved.read_text()))
    if {**before, "cycles": None} != {**expanded, "cycles": None} or expanded["cycles"] < before["cycles"]:
        fail("config", f"the config of the run in {str(out)!r} (its config.json; only more cycles may be asked for)",
             "another config")
    write_json(saved, expanded)                 # more cycles: the run goes on to them
    lines = journal.read_text().split("\n")
    done = []
    for k, line in enumerate(lines):
        try:
            done.append(Cycle.from_json(json.loads(line)))
        except (ValueError, KeyError, TypeError):
            if line.strip() and k < len(lines) - 1:
                fail("resume", f"a readable cycles.jsonl in {str(out)!r}", f"a broken line {k + 1}")
    # a last line cut short by a kill is dropped: its step's cycles run again
    journal.write_text("".join(json.dumps(c.to_json()) + "\n" for c in done))
    return done


def _appender(path: Path):
    """``write(cycles)``: append them to the journal, each a JSON line, and flush to disk."""
    import json

    def write(cycles) -> None:
        with open(path, "a") as f:
            f.write("".join(json.dumps(c.to_json()) + "\n" for c in cycles))
            f.flush()
            os.fsync(f.fileno())

    return write


def evaluate_picking(config, out, *, workers: int | None = None, parallel: int | None = None,
                     progress: bool = True, resume: bool = False) -> PickingResult:
    """Run the picking evaluation of ``config`` (a :class:`~mjxgrasp.picking.config.PickingConfig`,
    a TOML path, a preset name or a dict) and write its results to the folder ``out``.

    Args:
      workers: processes for the scenes and trials (MuJoCo C; default every core; 1: in this
        process). The results do not depend on it.
      parallel: trays of every method in flight at a time (default 4 per worker, at least 8);
        the results do not depend on it either.
      progress: a progress bar over the cycles.
      resume: go on with the interrupted run of the same config in ``out``, or extend a run to
        more cycles (module docstring); without it, a folder that holds a run is refused.
    """
    from ..progress import progress as bar
    from ..workers import default_workers, process_pool

    config = load_picking_config(config)
    workers = default_workers() if workers is None else int_at_least("workers", workers, 1)
    parallel = max(8, 4 * workers) if parallel is None else int_at_least("parallel", parallel, 1)
    out = Path(out)
    if out.exists() and not out.is_dir():
        fail("out", "a folder (new or existing)", f"the file {str(out)!r}")
    out.mkdir(parents=True, exist_ok=True)
    done = _checkpoint(out, config, resume)
    gripper = config.gripper.build()
    pool = process_pool(workers) if workers > 1 else None     # forked before JAX runs anything here
    t0 = time.perf_counter()
    try:
        methods = make_methods(config, gripper)
        with bar(config.cycles * len(methods), "cycles") as pbar:
            cycles, samples, trials = run_cycles(config, methods, gripper, pool=pool, parallel=parallel,
                                         progress=pbar.update if progress else (lambda n: None), done=done,
                                         journal=_appender(out / "cycles.jsonl"))
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    seconds = time.perf_counter() - t0
    table = rows(cycles, config.methods, config.attempts)
    environment = _environment(workers)
    files, skipped = _write(out, config, table, cycles, samples, gripper, environment["device"])
    summary = {"config": config.to_dict(), **environment, "seconds": seconds, "cycles": len(cycles),
               "resumed_cycles": len(done), "trials": trials,
               "trays_in_flight": parallel, "skipped": skipped}
    write_json(out / "summary.json", summary)
    return PickingResult(table, cycles, summary, files + [out / "config.json", out / "cycles.jsonl", out / "summary.json"])


def _write(out: Path, config: PickingConfig, table, cycles, samples, gripper, device: str) -> tuple[list[Path], list[str]]:
    """The tables, cycles, plots and recordings in ``out``; ``(paths, skipped: why each missing part is missing)``."""
    files, skipped = [out / "table.md", out / "table.csv", out / "cycles.csv"], []
    write_text(out / "table.md", markdown(table, device) + "\n")
    write_csv(out / "table.csv", table)
    write_text(out / "cycles.csv", _cycles_csv(cycles))
    try:
        from .plots import write_success_by_category, write_success_vs_time

        write_success_vs_time(table, out / "success_vs_time.png", device)
        write_success_by_category(category_rates(cycles, [m.name for m in config.methods]), out / "success_by_category.png")
        files += [out / "success_vs_time.png", out / "success_by_category.png"]
    except ImportError as e:
        skipped.append(f"plots: {e}")
    if samples:
        try:
            from .recordings import write_cycle_recordings

            files += write_cycle_recordings(samples, gripper, config.trial_config(), out / "recordings")
        except ImportError as e:
            skipped.append(f"recordings: {e}")
    return files, skipped
