"""A job's work units: one scene x one gripper x one candidate source, independent and deterministic.

:func:`units` enumerates them in a fixed order (scene specs, their seeds, grippers, sources that
fit the gripper), so that a unit's index names the same work in every run of the same config;
:func:`prepare_unit` builds the unit's scene and proposes its candidates (host work and JAX kernels),
:func:`label_unit` labels them (the rollouts), :func:`label_units` several of them in shared batches
on the world engine; :func:`run_unit` does both.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import GripperSpec, JobConfig, SceneSpec, SourceSpec

__all__ = ["Prepared", "Unit", "UnitResult", "build_scene", "label_unit", "label_units", "prepare_unit", "run_unit",
           "units"]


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
        kind = s.preset if s.meshes is None else "meshes-" + Path(s.meshes).name
        return f"{kind}-{s.support}-{s.objects}-s{self.seed}"

    def build_scene(self):
        """The unit's :class:`mjxgrasp.Scene` (:func:`build_scene` of its spec and seed)."""
        return build_scene(self.scene, self.seed)


def build_scene(spec: SceneSpec, seed: int):
    """Scene ``seed`` of ``spec``, rebuilt identically from them: the preset's, or ``spec.objects``
    files drawn (seeded, without repeats while the folder lasts) from the mesh folder, placed and
    settled on the support."""
    import mjxgrasp as mg

    if spec.preset == "ycb":
        from ..world.ycb import ycb_scene

        return ycb_scene(spec.objects, seed, spec.support)
    if spec.meshes is None:
        return mg.Scene.packaged_food(n_objects=spec.objects, seed=seed, support=spec.support)
    files = spec.mesh_files()
    rng = np.random.default_rng(seed)
    drawn = [files[i] for i in (rng.permutation(len(files)).tolist() * spec.objects)[:spec.objects]]
    weight = {"mass": spec.mass} if spec.mass is not None else ({"density": spec.density} if spec.density else {})
    objects = [mg.Object.from_mesh(f, name=f.stem[:24], scale=spec.scale, decompose=spec.decompose, **weight)
               for f in drawn]
    return mg.Scene.from_objects(objects, spec.support, seed)


@dataclass(frozen=True)
class UnitResult:
    """What a unit produced: its scene, candidates (best first) and their outcomes (None: no
    candidates); ``stages``: seconds of each stage (scene, candidates: render and kernels, rollouts)."""

    unit: Unit
    scene: object
    grasps: object
    outcomes: object
    stages: dict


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


def _candidates(unit: Unit, scene, gripper, config: JobConfig):
    """The unit's candidates, best first, at most ``config.candidates``."""
    n = config.candidates
    if unit.source.kind == "suction":
        from ..candidates.suction import scene_suction_grasps

        return scene_suction_grasps(scene, gripper, n, seed=unit.seed, prune=unit.source.prune, noise=config.noise,
                                    segmentation=unit.source.segmentation, **unit.source.heuristic())
    if unit.source.kind == "uniform":
        from ..candidates.uniform import uniform_grasps

        return uniform_grasps(scene, gripper, n, seed=unit.seed).compact()
    from ..candidates.box_grasps import scene_box_grasps

    hypotheses = scene_box_grasps(scene, gripper, seed=unit.seed, noise=config.noise)[1]
    return hypotheses.grasps.take(hypotheses.kept).top(n)


@dataclass(frozen=True)
class Prepared:
    """A unit's host work done (:func:`prepare_unit`): its scene, gripper, candidates (best first),
    and the seconds of the ``scene`` and ``candidates`` stages."""

    unit: Unit
    scene: object
    gripper: object
    grasps: object
    stages: dict


def prepare_unit(unit: Unit, config: JobConfig, *, structure: bool = False) -> Prepared:
    """Build the unit's scene and propose its candidates (rendering and the candidate kernels run on
    JAX's default device); with ``structure`` (a unit to be labelled with others on the world
    engine, :func:`label_units`) and candidates to label, also compile the scene's trial model
    and find its structure (:func:`mjxgrasp.trials.worlds.scene_structure`, counted in the
    ``scene`` stage), so that the device's thread finds it compiled."""
    from ..trials.inputs import trial_config
    from ..trials.worlds import scene_structure

    t0 = time.perf_counter()
    scene = unit.build_scene()
    t1 = time.perf_counter()
    gripper = unit.gripper.build()
    grasps = _candidates(unit, scene, gripper, config)
    t2 = time.perf_counter()
    if structure and len(grasps):
        scene_structure(scene, gripper, trial_config(gripper, config.trial_config()))
    return Prepared(unit, scene, gripper, grasps, {"scene": t1 - t0 + time.perf_counter() - t2, "candidates": t2 - t1})


def label_unit(prepared: Prepared, config: JobConfig, *, backend: str | None = None, workers: int | None = None,
               record: int = 0) -> UnitResult:
    """Label a prepared unit's candidates: the config's trial, ``config.perturb`` perturbed copies per
    trial, the trials' seed ``config.seed`` plus the unit's index; ``record``: how many of the best
    candidates' trials to trace (``Outcomes.traces``). On MJX every unit's trials run padded to one
    batch size (:func:`~mjxgrasp.trials.mjx_engine.default_batch_size` of the config's most trials
    per unit), so units of one scene structure share a compiled program whatever their count."""
    import mjxgrasp as mg
    from ..trials.evaluate import default_backend
    from ..trials.mjx_engine import default_batch_size

    t0 = time.perf_counter()
    grasps = prepared.grasps
    perturb = mg.Perturbation(n=config.perturb) if config.perturb else None
    engine = {"workers": workers} if (backend or default_backend()) == "mujoco" else {
        "batch_size": default_batch_size(config.candidates * (1 + config.perturb))}
    outcomes = mg.evaluate(prepared.scene, grasps, prepared.gripper, backend=backend,
                           seed=config.seed + prepared.unit.index, perturb=perturb, config=config.trial_config(),
                           record=np.flatnonzero(grasps.valid)[:record] if record else None,
                           **engine) if len(grasps) else None
    return UnitResult(prepared.unit, prepared.scene, grasps, outcomes,
                      {**prepared.stages, "rollouts": time.perf_counter() - t0})


def label_units(prepared: list, config: JobConfig) -> list[UnitResult]:
    """Label several prepared units together on the world engine (MuJoCo Warp,
    :mod:`mjxgrasp.trials.worlds_engine`): the units of one gripper whose scenes have one structure
    share device batches (:func:`mjxgrasp.trials.worlds_runner.run_trials_across`: each next structure's
    world set is built while one steps). Each unit's trials are :func:`label_unit`'s (its candidates and
    ``config.perturb`` copies drawn with the seed ``config.seed`` plus its index, the config's trial),
    so its labels are the ones :func:`label_unit` gives on MJX with MuJoCo Warp, up to MuJoCo Warp's
    run-to-run repeatability; nothing is recorded step by step (a unit to record goes through
    :func:`label_unit`). A unit's ``rollouts`` seconds are its share (by trials) of its gripper's run."""
    import mjxgrasp as mg
    from ..trials.evaluate import nominal_outcomes, with_copies
    from ..trials.worlds_runner import run_trials_across

    trial = config.trial_config()
    perturb = mg.Perturbation(n=config.perturb) if config.perturb else None
    results: dict[int, UnitResult] = {}
    empty = [p for p in prepared if not len(p.grasps)]
    for p in empty:
        results[p.unit.index] = UnitResult(p.unit, p.scene, p.grasps, None, {**p.stages, "rollouts": 0.0})
    by_gripper: dict = {}
    for p in prepared:
        if len(p.grasps):
            by_gripper.setdefault(p.unit.gripper, []).append(p)
    for members in by_gripper.values():
        gripper = members[0].gripper
        trials = [with_copies(p.grasps, perturb, config.seed + p.unit.index) for p in members]
        t0 = time.perf_counter()
        outs = run_trials_across([p.scene for p in members], [t[0] for t in trials], gripper, trial,
                                 scales=None if perturb is None else [t[1] for t in trials])
        seconds = time.perf_counter() - t0
        total = sum(len(t[0]) for t in trials)
        for p, (batch, _), out in zip(members, trials, outs):
            results[p.unit.index] = UnitResult(p.unit, p.scene, p.grasps, nominal_outcomes(out, p.grasps, perturb),
                                               {**p.stages, "rollouts": seconds * len(batch) / total})
    return [results[p.unit.index] for p in prepared]


def run_unit(unit: Unit, config: JobConfig, *, backend: str | None = None, workers: int | None = None,
             record: int = 0) -> UnitResult:
    """:func:`prepare_unit` then :func:`label_unit`."""
    return label_unit(prepare_unit(unit, config), config, backend=backend, workers=workers, record=record)
