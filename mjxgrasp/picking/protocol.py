"""The picking protocol: cycles of executed grasps per method, simulated on MuJoCo C.

**A cycle** (seed 002's appendix): the method's best candidate is executed by a simulated trial
(:func:`mjxgrasp.trials.mujoco_engine.run_trials`, the reference engine, the config's trial); on
failure the next, up to ``attempts``, without recomputing. Top-k success: one of the first k
held. Every attempt starts from the same scene state: a failed attempt in simulation leaves the
scene as it was before it (on a robot it may have pushed objects; here the next attempt sees the
image the candidates were computed on, which is what "without recomputing" assumes).

**Trays.** Tray ``t`` is scene seed ``first_seed + t`` (:func:`mjxgrasp.jobs.units.build_scene`).
``protocol = "fresh"``: each tray is one cycle, every method sees the same trays. ``"clear"``:
after a success the held object is taken out (:meth:`mjxgrasp.Scene.without`: the rest settles
again) and the tray's next cycle sees it without; a tray ends when it is empty or a cycle fails
all its attempts (the robot would need help), and the next tray starts. A method's cycles are its
trays' cycles in (tray, cycle) order, the first ``cycles`` of them.

**Determinism.** Scene states are named by (tray, objects taken out, in order); each state's
image noise, point subsets and random draws come from a seed of that name. Trials are
deterministic (MuJoCo C), and identical poses on one state (the same pixel proposed by several
rows) are simulated once and shared: the result of a run depends on the config alone, not on
the number of worker processes or trays run at a time.

**The oracle** sees every other method's whole candidate list on its state (their union, in
config order) and succeeds when any of them is held (top-1 = top-3: it picks by simulation);
it is simulated lazily, from what the other rows already ran, the rest only where none of
those was held. So on every state its success is at least any row's top-3.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._checks import fail
from ..grasps import GraspSet
from ..outcomes import LABELS, REASONS
from ..trials.mujoco_engine import finish_trials, plan_trials, run_plan_block
from .config import PickingConfig
from .methods import Method, View

__all__ = ["Attempt", "Cycle", "StateKey", "run_cycles", "state_seed"]

#: Pose resolution of the shared trial cache: candidates within 0.1 mm and 1e-4 (rotation matrix
#: entries) of each other on one state are one trial.
POSE_QUANTUM = 1e-4
#: Trials per worker task (the pool's unit of work).
TASK_TRIALS = 6


@dataclass(frozen=True)
class StateKey:
    """A scene state: tray seed ``tray`` with the objects ``removed`` (indices into the tray's
    objects, in the order they were picked)."""

    tray: int
    removed: tuple = ()


def state_seed(key: StateKey) -> int:
    """The state's seed (noise, point subsets, random draws): a hash of its name, < 2**31."""
    return int(np.random.SeedSequence([key.tray, len(key.removed), *key.removed]).generate_state(1)[0] >> 1)


@dataclass(frozen=True)
class Attempt:
    """One executed grasp: ``rank`` in the method's list (0 = best), its label and reason
    (:data:`mjxgrasp.outcomes.LABELS` / ``REASONS`` names), the tray object it acted on (-1: none)
    and that object's name ("" for none)."""

    rank: int
    label: str
    reason: str
    object: int
    name: str


@dataclass(frozen=True)
class Cycle:
    """One picking cycle of one method.

    Attributes:
      method: the row's name.
      tray, step: the tray seed and the cycle's index on it (0 for a fresh scene).
      removed: the tray objects taken out before the cycle, in order (its state's name).
      objects: objects in the scene at the cycle.
      candidates: the method's number of candidates (the oracle: its pool).
      seconds: processing time (NaN for methods without image processing).
      attempts: the executed grasps, in order; the last one held where the cycle succeeded.
    """

    method: str
    tray: int
    step: int
    removed: tuple
    objects: int
    candidates: int
    seconds: float
    attempts: tuple

    @property
    def success_at(self) -> int:
        """1-based attempt that held, 0 for none."""
        return next((k + 1 for k, a in enumerate(self.attempts) if a.label == "held"), 0)

    def to_json(self) -> dict:
        """The cycle as JSON-ready values (NaN seconds as None)."""
        return {"method": self.method, "tray": self.tray, "step": self.step, "removed": list(self.removed),
                "objects": self.objects, "candidates": self.candidates,
                "seconds": self.seconds if np.isfinite(self.seconds) else None,
                "attempts": [[a.rank, a.label, a.reason, a.object, a.name] for a in self.attempts]}

    @classmethod
    def from_json(cls, d: dict) -> "Cycle":
        return cls(d["method"], d["tray"], d["step"], tuple(d["removed"]), d["objects"], d["candidates"],
                   float("nan") if d["seconds"] is None else d["seconds"], tuple(Attempt(*a) for a in d["attempts"]))


@dataclass
class _State:
    key: StateKey
    scene: object
    kept: np.ndarray                   # tray object index of each of the scene's objects
    view: View
    proposals: dict = field(default_factory=dict)      # method name -> (GraspSet, seconds)


@dataclass
class _Tray:
    seed: int
    removed: list = field(default_factory=list)
    cycles: list = field(default_factory=list)
    done: bool = False


def _pose_key(grasps: GraspSet, row: int) -> tuple:
    q = np.round(np.concatenate([grasps.position[row], grasps.rotation[row].ravel()]) / POSE_QUANTUM)
    return tuple(q.astype(np.int64).tolist())


def _local(parent: _State, key: StateKey) -> int:
    """The index in ``parent``'s scene of the tray object that ``key`` took out last."""
    return int(np.flatnonzero(parent.kept == key.removed[-1])[0])


def _build_state(task):
    """Worker: ``(scene, frame)`` of a state: the tray's scene (``parent`` None) or the parent's
    scene without its object ``local``, and its overhead depth frame (MuJoCo rays; the noise model
    seeded by the state)."""
    from ..jobs.units import build_scene
    from ..world.noise import DepthNoise

    spec, key, parent, local, noise = task
    scene = build_scene(spec, key.tray) if parent is None else parent.without([local])
    return scene, scene.render_depth(noise=DepthNoise() if noise else None, seed=state_seed(key))


class _Run:
    """The state of one run (module docstring); :func:`run_cycles` drives it."""

    def __init__(self, config: PickingConfig, methods: list[Method], gripper, pool, progress):
        self.config, self.methods, self.gripper, self.pool, self.progress = config, methods, gripper, pool, progress
        self.trial = config.trial_config()
        self.states: dict[StateKey, _State] = {}
        self.trials: dict[tuple, tuple] = {}          # (StateKey, pose key) -> Attempt fields but the rank
        self.journal = None                           # called with each step's cycles (a checkpoint)
        self.simulated = 0                            # trials run (after the sharing)
        self.trays = {m.name: [] for m in methods}

    # ---- scheduling -------------------------------------------------------------------------
    def _count(self, trays, upto: int | None = None) -> int:
        return sum(len(t.cycles) for t in (trays if upto is None else trays[:upto + 1]))

    def _in_flight(self, method: Method, parallel: int) -> list[_Tray]:
        """The method's trays that run this step, new ones started while its cycles fall short."""
        trays = self.trays[method.name]
        running = sum(not t.done for t in trays)
        while running < parallel and self._count(trays) + running < self.config.cycles:   # each gives one more at least
            trays.append(_Tray(self.config.first_seed + len(trays)))
            running += 1
        return [t for t in trays if not t.done]

    def step(self, parallel: int) -> bool:
        """Run the next cycle of up to ``parallel`` trays of every method; False when all are done."""
        slots = [(m, t, StateKey(t.seed, tuple(t.removed))) for m in self.methods for t in self._in_flight(m, parallel)]
        if not slots:
            return False
        self._ensure_states({key for _, _, key in slots})
        for method, _, key in slots:
            self._ensure_proposals(key, [method] if method.spec.kind != "oracle" else self._others())
        self._check_candidates(slots)
        cycles = self._resolve(slots)
        if self.journal is not None:
            self.journal(cycles)
        for (method, tray, _), cycle in zip(slots, cycles):
            self._advance(method, tray, cycle)
        current = {StateKey(t.seed, tuple(t.removed)) for trays in self.trays.values() for t in trays if not t.done}
        self.states = {k: v for k, v in self.states.items() if k in current}    # the images' memory
        return True

    def _others(self) -> list[Method]:
        return [m for m in self.methods if m.spec.kind != "oracle"]

    def replay(self, cycles) -> None:
        """Take ``cycles`` of an earlier run of the same config (its checkpoint, in the order they
        ran) as done, so that the run goes on where that one stopped."""
        methods = {m.name: m for m in self.methods}
        for cycle in cycles:
            trays = self.trays[cycle.method]
            while len(trays) <= cycle.tray - self.config.first_seed:
                trays.append(_Tray(self.config.first_seed + len(trays)))
            tray = trays[cycle.tray - self.config.first_seed]
            if tray.done or cycle.step != len(tray.cycles) or tuple(tray.removed) != cycle.removed:
                fail("cycles", "a checkpoint of this config's run (cycles in the order they ran)",
                     f"cycle {cycle.step} of tray {cycle.tray} of {cycle.method!r} out of order")
            self._advance(methods[cycle.method], tray, cycle)

    def _advance(self, method: Method, tray: _Tray, cycle: Cycle) -> None:
        tray.cycles.append(cycle)
        self.progress(1)
        trays = self.trays[method.name]
        held = cycle.success_at
        if self.config.protocol == "fresh" or not held or cycle.objects == 1 \
                or self._count(trays, trays.index(tray)) >= self.config.cycles:
            tray.done = True
            return
        tray.removed.append(cycle.attempts[held - 1].object)

    # ---- states -----------------------------------------------------------------------------
    def _ensure_states(self, keys) -> None:
        """Build the missing states of ``keys`` (scenes settled and rendered in the pool)."""
        missing = sorted((k for k in keys if k not in self.states), key=lambda k: (k.tray, k.removed))
        parents = {k: self._state(StateKey(k.tray, k.removed[:-1])) for k in missing if k.removed}
        tasks = [self._build_task(k, parents.get(k)) for k in missing]
        built = self.pool.map(_build_state, tasks) if self.pool is not None else map(_build_state, tasks)
        for key, (scene, frame) in zip(missing, built):
            self._add_state(key, parents.get(key), scene, frame)

    def _state(self, key: StateKey) -> _State:
        """The state of ``key``, built here where missing (states no tray stands on are dropped
        after each step, and rebuilt identically when a tray needs one as a parent)."""
        if key not in self.states:
            parent = self._state(StateKey(key.tray, key.removed[:-1])) if key.removed else None
            self._add_state(key, parent, *_build_state(self._build_task(key, parent)))
        return self.states[key]

    def _build_task(self, key: StateKey, parent: "_State | None") -> tuple:
        local = None if parent is None else _local(parent, key)
        return (self.config.scenes, key, None if parent is None else parent.scene, local, self.config.noise)

    def _add_state(self, key: StateKey, parent, scene, frame) -> None:
        kept = np.arange(len(scene.objects)) if parent is None else np.delete(parent.kept, _local(parent, key))
        self.states[key] = _State(key, scene, kept, self._view(frame, scene, key))

    def _view(self, frame, scene, key: StateKey) -> View:
        """The robot's view of a rendered state (config ``mask``)."""
        import time

        from ..camera import DepthFrame
        from ..candidates.support import support_removal

        seed = state_seed(key)
        if self.config.mask == "objects":
            return View(scene, frame.with_mask(frame.segmentation >= 0), 0.0, seed)
        t0 = time.perf_counter()
        robot = support_removal(DepthFrame(frame.depth, frame.camera), seed=seed)
        return View(scene, robot.frame, time.perf_counter() - t0, seed, robot.plane)

    def _ensure_proposals(self, key: StateKey, methods) -> None:
        state = self.states[key]
        for m in methods:
            if m.name not in state.proposals:
                state.proposals[m.name] = m.propose(state.view)

    def _check_candidates(self, slots) -> None:
        """A first step in which no method proposes anything: the scenes give nothing to evaluate."""
        if any(len(t.cycles) for trays in self.trays.values() for t in trays):
            return
        keys = {key for _, _, key in slots}
        if not any(len(g) for k in keys for g, _ in self.states[k].proposals.values()):
            fail_scenes(self.config, sorted(k.tray for k in keys))

    # ---- trials -----------------------------------------------------------------------------
    def _candidates(self, method: Method, state: _State) -> GraspSet:
        if method.spec.kind != "oracle":
            return state.proposals[method.name][0]
        return _union([state.proposals[m.name][0] for m in self._others()])

    def _simulate(self, needed: list[tuple[_State, GraspSet, int]]) -> None:
        """Run the trials of ``needed`` (state, candidates, row) not in the cache, in the pool."""
        groups: dict[StateKey, dict] = {}
        for state, grasps, row in needed:
            pose = _pose_key(grasps, row)
            if (state.key, pose) not in self.trials:
                groups.setdefault(state.key, {}).setdefault(pose, (grasps, row))
        plans, owners = [], []
        for key, poses in groups.items():
            items = list(poses.items())
            for k in range(0, len(items), TASK_TRIALS):
                chunk = items[k:k + TASK_TRIALS]
                grasps = GraspSet.concatenate([g.take([r]) for _, (g, r) in chunk])
                plans.append(plan_trials(self.states[key].scene, grasps, self.gripper, self.trial))   # JAX: here
                owners.append((self.states[key], [p for p, _ in chunk]))
        tasks = [(plan.shared, args) for plan in plans for args in plan.block_args]
        self.simulated += sum(len(plan.rows) for plan in plans)
        if not tasks:
            parts = []
        elif self.pool is not None:
            parts = list(self.pool.map(run_plan_block, *zip(*tasks)))
        else:
            parts = [run_plan_block(*t) for t in tasks]
        for plan, (state, poses) in zip(plans, owners):
            out, parts = finish_trials(plan, parts[:len(plan.blocks)]), parts[len(plan.blocks):]
            for pose, label, reason, obj in zip(poses, out.label, out.reason, out.object):
                self.trials[(state.key, pose)] = (LABELS[label], REASONS[reason], int(state.kept[obj]) if obj >= 0 else -1,
                                                  state.scene.objects[obj].name if obj >= 0 else "")

    def _result(self, state: _State, grasps: GraspSet, row: int):
        return self.trials.get((state.key, _pose_key(grasps, row)))

    def _resolve(self, slots) -> list[Cycle]:
        """Every slot's cycle: attempts round by round (each round's trials in one pool batch),
        then the oracle's."""
        plain = [(m, self.states[k], self._candidates(m, self.states[k])) for m, _, k in slots]
        attempts: list[list[Attempt]] = [[] for _ in slots]
        for rank in range(self.config.attempts):
            todo = [(i, state, grasps) for i, (m, state, grasps) in enumerate(plain)
                    if m.spec.kind != "oracle" and rank < len(grasps)
                    and all(a.label != "held" for a in attempts[i])]
            self._simulate([(state, grasps, rank) for _, state, grasps in todo])
            for i, state, grasps in todo:
                attempts[i].append(Attempt(rank, *self._result(state, grasps, rank)))
        oracles = [i for i, (m, _, _) in enumerate(plain) if m.spec.kind == "oracle"]
        for i, picked in zip(oracles, self._oracle_picks([plain[i][1:] for i in oracles])):
            attempts[i] = picked
        cycles = []
        for (m, tray, key), (_, state, grasps), tried in zip(slots, plain, attempts):
            cycles.append(Cycle(m.name, tray.seed, len(tray.cycles), key.removed, len(state.scene.objects), len(grasps),
                                state.proposals[m.name][1] if m.name in state.proposals else float("nan"),
                                tuple(tried)))
        return cycles

    def _oracle_picks(self, items) -> list[list[Attempt]]:
        """The oracle's pick on each ``(state, pool)`` of ``items`` (module docstring): the first
        held in pool order among the trials run so far; where there is none, the rest of the pool
        is run (one batch for all of them) and the first held taken, else its best one's failure."""
        def held(state, pool):
            results = [self._result(state, pool, r) for r in range(len(pool))]
            return results, [r for r, res in enumerate(results) if res is not None and res[0] == "held"]

        missing = []
        for state, pool in items:
            results, rows = held(state, pool)
            if not rows:
                missing += [(state, pool, r) for r, res in enumerate(results) if res is None]
        self._simulate(missing)
        picks = []
        for state, pool in items:
            results, rows = held(state, pool)
            picks.append([Attempt(rows[0], *results[rows[0]])] if rows else
                         [Attempt(0, *results[0])] if len(pool) else [])
        return picks

    def recorded(self) -> list[tuple]:
        """``(cycle, view, candidates)`` of every method's first ``config.recordings`` cycles, their
        states rebuilt where they were dropped."""
        out = []
        for m in self.methods:
            for cycle in [c for t in self.trays[m.name] for c in t.cycles][:self.config.recordings]:
                state = self._state(StateKey(cycle.tray, cycle.removed))
                self._ensure_proposals(state.key, [m] if m.spec.kind != "oracle" else self._others())
                out.append((cycle, state.view, self._candidates(m, state)))
        return out

    def cycles(self) -> list[Cycle]:
        """Every method's first ``config.cycles`` cycles, in method then (tray, step) order."""
        return [c for m in self.methods for c in [c for t in self.trays[m.name] for c in t.cycles][:self.config.cycles]]


def _union(sets: list[GraspSet]) -> GraspSet:
    """The distinct poses of ``sets`` (first occurrence, in order) as one compact GraspSet."""
    sets = [s for s in sets if len(s)]
    if not sets:
        return GraspSet(np.zeros((0, 3), np.float32), approach=np.zeros((0, 3), np.float32))
    joined = GraspSet.concatenate(sets)
    seen, keep = set(), []
    for r in range(len(joined)):
        key = _pose_key(joined, r)
        if key not in seen:
            seen.add(key)
            keep.append(r)
    return joined.take(np.array(keep))


def fail_scenes(config: PickingConfig, trays) -> None:
    fail("scenes", "scenes on which the methods propose candidates",
         f"no candidate from any method on trays {trays[:8]} ({config.scenes.preset or config.scenes.meshes}, "
         f"{config.gripper.name}, mask {config.mask!r})")


def run_cycles(config: PickingConfig, methods: list[Method], gripper, *, pool=None, parallel: int = 16,
               progress=lambda n: None, done=(), journal=None) -> tuple[list[Cycle], list[tuple], int]:
    """Run the protocol (module docstring) for every method: scenes and trials in ``pool`` (a
    process pool, or None: in this process), up to ``parallel`` trays of every method at a time;
    ``progress(k)`` after every k cycles.

    Args:
      done: the cycles of an earlier, interrupted run of the same config, in the order they ran
        (its ``journal``): the run goes on from there.
      journal: called with each step's new cycles before the run goes on (a checkpoint).

    Returns:
      ``(cycles, samples, trials)``: every method's first ``config.cycles`` cycles (method, then
      tray and step order), ``(cycle, view, candidates)`` of its first ``config.recordings``, and
      the number of trials this call simulated (each distinct pose of a state once).
    """
    run = _Run(config, methods, gripper, pool, progress)
    run.replay(done)
    run.journal = journal
    while run.step(parallel):
        pass
    return run.cycles(), run.recorded(), run.simulated
