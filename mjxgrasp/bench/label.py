"""End-to-end speed of a labelling job (``mjxgrasp bench label``): labelled trials per hour, and where the time goes.

For each config (the ``demo`` preset, and a larger one: four scenes of six objects, 32
candidates per unit; ``quick``: the demo's first scene alone with 4 candidates) a job runs into a temporary
folder on the default backend and executor; measured:

* wall time and labelled trials per hour, end to end (building scenes, rendering and candidate
  kernels, rollouts, writing shards and the manifest, the job's own bookkeeping);
* each stage's summed seconds (from the manifest: ``scene``, ``candidates``, ``rollouts``,
  ``recording``, ``writing``) and its share of the wall time;
* the bare rollout rate of the same trials (trials / rollout seconds) and the end-to-end rate's
  ratio to it: the fraction of the engine's speed the pipeline delivers (1.0: the rollouts
  never wait for the host). With several devices the stages overlap and the shares sum above 1.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Callable

from ..report import table
from . import common

__all__ = ["CONFIGS", "run"]

STAGES = ("scene", "candidates", "rollouts", "recording", "writing")

#: The larger config: four scenes of six objects, both grippers, every source, 32 candidates.
LARGE = {"candidates": 32, "scenes": [{"seeds": [0, 4], "objects": 6, "support": "tray"}],
         "grippers": [{"kind": "suction", "diameter": 0.03}, {"kind": "jaw", "preset": "franka"}],
         "sources": [{"kind": "suction"}, {"kind": "boxes"}, {"kind": "uniform"}]}
CONFIGS = {"demo": "demo", "large": LARGE}

#: (header, row key, format) of the printed table.
COLUMNS = (("config", "config", "{}"), ("device", "device", "{}"), ("units", "units", "{}"), ("trials", "trials", "{}"),
           ("wall s", "wall_s", "{:.1f}"), ("trials/h", "trials_per_hour", "{:,.0f}"),
           *((f"{s} s", f"{s}_s", "{:.1f}") for s in STAGES),
           ("bare trials/s", "rollout_trials_per_s", "{:.1f}"), ("end-to-end / bare", "ratio_to_rollouts", "{:.2f}"))


def _measure(name: str, config, out_dir: Path, backend, workers) -> dict:
    from ..jobs.run import label

    t0 = time.perf_counter()
    dataset = label(config, out_dir / name, backend=backend, workers=workers)
    wall = time.perf_counter() - t0
    units = json.loads((out_dir / name / "manifest.json").read_text())["units"].values()
    stages = {s: sum(u["stages"].get(s, 0.0) for u in units) for s in STAGES}
    trials = len(dataset)
    bare = trials / max(stages["rollouts"], 1e-9)
    return dict(config=name, device=common.device_name(), units=len(units), trials=trials, wall_s=wall,
                trials_per_hour=3600.0 * trials / wall, **{f"{s}_s": v for s, v in stages.items()},
                rollout_trials_per_s=bare, ratio_to_rollouts=(trials / wall) / bare)


def run(quick: bool = False, backend: str | None = None, workers: int | None = None,
        out: Callable[[str], object] | None = print) -> list[dict]:
    """Run the configs (module docstring); prints a table through ``out``, returns its rows."""
    from ..jobs.config import load_config

    say = out if out is not None else (lambda *_: None)
    demo = load_config("demo").to_dict()
    quick_demo = {**demo, "candidates": 4, "scenes": [{**demo["scenes"][0], "seeds": [0, 1]}]}
    configs = {"demo (1 scene, 4 candidates)": quick_demo} if quick else CONFIGS
    rows = []
    with tempfile.TemporaryDirectory(prefix="mjxgrasp-bench-label-") as tmp:
        for i, (name, config) in enumerate(configs.items()):
            rows.append({**_measure(str(i), config, Path(tmp), backend, workers), "config": name})
    say(f"label benchmark: end to end on {common.device_name()}, CPU {common.cpu_name() or 'unknown'}")
    say(table([c[0] for c in COLUMNS], [[fmt.format(r[key]) for _, key, fmt in COLUMNS] for r in rows]))
    return rows
