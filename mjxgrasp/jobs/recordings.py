"""The rerun recordings of a labelling job's sampled units (``recordings = N`` in the config).

``recordings/<unit id>.rrd`` per recorded unit: the scene, its overhead depth as the candidate
source saw it, the candidates as arrows coloured by label, and :data:`TRIALS` trials step by step
on their own timelines (traced by the engine that labelled them), laid out by
:func:`mjxgrasp.log.trials_blueprint` (a tab per trial with its time series). Imports rerun only here, so
jobs without recordings run where rerun is not installed.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["TRIALS", "record_unit"]

#: Trials of a recorded unit traced step by step (its best candidates).
TRIALS = 3


def record_unit(path: Path, result, noise: bool) -> None:
    """Write ``result``'s (:class:`mjxgrasp.jobs.units.UnitResult`) recording to ``path`` (atomically)."""
    from .. import log
    from ..grippers import SuctionCup
    from ..world.noise import DepthNoise

    scene, unit = result.scene, result.unit
    frame = scene.render_depth(scene.default_camera(), noise=DepthNoise() if noise else None, seed=unit.seed)
    traces = result.outcomes.traces if result.outcomes is not None else ()
    gripper = unit.gripper.build()
    layout = log.trials_blueprint([t.index for t in traces], suction=isinstance(gripper, SuctionCup))
    with log.saved_recording(path, application_id=f"mjxgrasp-{unit.id}", layout=layout) as rec:
        log.log_scene(rec, scene)
        log.log_depth_frame(rec, frame)
        if result.outcomes is not None:
            log.log_outcomes(rec, result.grasps, result.outcomes)
            if traces:
                log.log_trials(rec, scene, traces, gripper=gripper)
