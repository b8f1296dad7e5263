"""Replaying any row of a labelled dataset: its scene rebuilt from the config, its trial run again, step by step.

Units are deterministic, so on the engine that labelled it a row's trial gives the stored label
again (:func:`replay_row`); the trace can be logged to rerun (:func:`mjxgrasp.log.log_trials`).
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Replay", "replay_row"]


class Replay(NamedTuple):
    """A replayed row: its scene, gripper, the new :class:`mjxgrasp.Outcomes` (one row, with its
    trace), the stored one, and whether their labels (and reasons) agree."""

    scene: object
    gripper: object
    outcome: object
    stored: object
    same: bool


def replay_row(dataset, row: int, *, backend: str | None = None) -> Replay:
    """Run row ``row``'s trial again (the dataset's trial config; ``backend`` default: the engine of
    the row, "mujoco" or "mjx")."""
    import mjxgrasp as mg

    stored = dataset.outcomes([row])                       # checks the row
    unit = dataset.unit(row)
    engine = backend or ("mujoco" if stored.engine == "mujoco" else "mjx")
    scene, gripper = dataset.scene(row), unit.gripper.build()
    config = dataset.config
    perturb = mg.Perturbation(n=config.perturb) if config.perturb else None
    outcome = mg.evaluate(scene, dataset.grasps([row]), gripper, backend=engine, config=config.trial_config(),
                          record=[0], perturb=perturb, seed=config.seed + unit.index)
    same = outcome.label.tolist() == stored.label.tolist() and outcome.reason.tolist() == stored.reason.tolist()
    return Replay(scene, gripper, outcome, stored, same)
