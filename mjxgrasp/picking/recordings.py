"""rerun recordings of sampled picking cycles: one ``.rrd`` per (method, cycle).

Each shows the robot's depth frame, the method's ranked candidates (arrows coloured by rank),
the executed attempts coloured by outcome, the scene, and every attempt's trial step by step
(re-simulated on MuJoCo C with the same trial, recorded: :mod:`mjxgrasp.trials.trace`), laid out
by :func:`mjxgrasp.log.trials_blueprint`.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..grippers import SuctionCup

__all__ = ["recording_name", "write_cycle_recordings"]


def recording_name(method: str, cycle) -> str:
    """``<method slug>_tray<seed>_step<k>.rrd``."""
    slug = re.sub(r"[^a-z0-9]+", "-", method.lower()).strip("-")
    return f"{slug}_tray{cycle.tray}_step{cycle.step}.rrd"


def write_cycle_recordings(samples, gripper, trial, folder) -> list[Path]:
    """One recording per ``(cycle, view, candidates)`` of ``samples`` in ``folder`` (module
    docstring); returns their paths."""
    from .. import log
    from ..trials.evaluate import evaluate

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for cycle, view, candidates in samples:
        rows = np.array([a.rank for a in cycle.attempts], int)
        path = folder / recording_name(cycle.method, cycle)
        executed = candidates.take(rows) if len(rows) else None
        outcomes = (evaluate(view.scene, executed, gripper, backend="mujoco", workers=1, config=trial,
                             record=np.arange(len(rows))) if executed is not None else None)
        layout = log.trials_blueprint(range(len(rows)), suction=isinstance(gripper, SuctionCup)) if len(rows) else None
        with log.saved_recording(path, application_id="mjxgrasp-picking", layout=layout) as rec:
            log.log_depth_frame(rec, view.frame)
            log.log_scene(rec, view.scene)
            if len(candidates):
                log.log_grasps(rec, candidates, score_range=None)
            if outcomes is not None:
                log.log_outcomes(rec, executed, outcomes, entity="world/attempts")
                log.log_trials(rec, view.scene, outcomes.traces, gripper=gripper)
        paths.append(path)
    return paths
