"""A job's work units: one scene x one gripper x one candidate source, independent and deterministic.

:func:`units` enumerates them in a fixed order (scene specs, their seeds, grippers, sources that
fit the gripper), so that a unit's index names the same work in every run of the same config;
:func:`run_unit` builds the unit's scene, proposes its candidates and labels them.
"""

from __future__ import annotations

from dataclasses import dataclass

from .config import GripperSpec, JobConfig, SceneSpec, SourceSpec

__all__ = ["Unit", "UnitResult", "run_unit", "units"]


@dataclass(frozen=True)
class Unit:
    """Work unit ``index`` of a job: scene ``seed`` of ``scene``, ``gripper``, ``source``."""

    index: int
    scene: SceneSpec
    seed: int
    gripper: GripperSpec
    source: SourceSpec

    @property
    def id(self) -> str:
        return f"u{self.index:05d}"

    @property
    def scene_id(self) -> str:
        s = self.scene
        return f"{s.preset}-{s.support}-{s.objects}-s{self.seed}"

    def build_scene(self):
        """The unit's :class:`mjxgrasp.Scene` (rebuilt identically from the spec and seed)."""
        import mjxgrasp as mg

        return mg.Scene.packaged_food(n_objects=self.scene.objects, seed=self.seed, support=self.scene.support)


@dataclass(frozen=True)
class UnitResult:
    """What a unit produced: its scene, candidates (best first) and their outcomes (None: no candidates)."""

    unit: Unit
    scene: object
    grasps: object
    outcomes: object


def units(config: JobConfig) -> list[Unit]:
    """Every unit of ``config``, in index order (module docstring)."""
    out = []
    for spec in config.scenes:
        for seed in range(*spec.seeds):
            for gripper in config.grippers:
                for source in config.sources:
                    if source.fits(gripper):
                        out.append(Unit(len(out), spec, seed, gripper, source))
    return out


def _candidates(unit: Unit, scene, gripper, n: int):
    if unit.source.kind == "suction":
        from ..candidates.suction import scene_suction_grasps

        return scene_suction_grasps(scene, gripper, n, seed=unit.seed, prune=unit.source.prune)
    from ..candidates.box_grasps import scene_box_grasps

    hypotheses = scene_box_grasps(scene, gripper, seed=unit.seed)[1]
    return hypotheses.grasps.take(hypotheses.kept).top(n)


def run_unit(unit: Unit, config: JobConfig, *, backend: str | None = None, workers: int | None = None) -> UnitResult:
    """Build, propose and label one unit; the trials' seed is ``config.seed`` plus the unit's index."""
    import mjxgrasp as mg

    scene = unit.build_scene()
    gripper = unit.gripper.build()
    grasps = _candidates(unit, scene, gripper, config.candidates)
    outcomes = mg.evaluate(scene, grasps, gripper, backend=backend, seed=config.seed + unit.index,
                           workers=workers) if len(grasps) else None
    return UnitResult(unit, scene, grasps, outcomes)
