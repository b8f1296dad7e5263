"""The world engine: one batch of grasp trials across many scenes, on MuJoCo Warp directly.

A labelling job is thousands of distinct scenes with a few hundred trials each; the MJX engine
compiles one program per scene and fills a device batch only with trials of that scene. Here
the trials of every scene of a :class:`~mjxgrasp.trials.worlds.WorldSet` (scenes of one
structure) share batches: trial ``i`` is world ``i`` of one MuJoCo Warp model whose per-world
fields (meshes, geom frames and sizes, masses and inertias, :mod:`mjxgrasp.trials.worlds`) are
its scene's, times its perturbation scales (friction, object mass and inertia, as the MJX
engine's ``scales``). The trial, the rules and the per-step work are the MJX engine's
(:class:`~mjxgrasp.trials.mjx_steps.BatchSteps`, run on ``jax.numpy`` over arrays that alias
MuJoCo Warp's data without copies); the step is ``mujoco_warp.step`` (on a GPU replayed from one
captured CUDA graph per batch). Same model options as the MJX engine on MuJoCo Warp: Newton, the
MJX engine's line-search iterations, the solver loop ending once every trial has converged,
sleeping on a GPU only, the same contact and constraint capacities.

Memory: MuJoCo Warp allocates the batch's model and data itself, beside JAX's pool (which takes
75% of a GPU by default, ``XLA_PYTHON_CLIENT_MEM_FRACTION``): the rest of the card must hold them.

Labels equal the per-scene MJX engine's on MuJoCo Warp (``run_trials_mjx(..., impl="warp")``)
up to MuJoCo Warp's run-to-run repeatability (its contact list is filled with atomic operations;
the tests compare them on the CPU). Not here: recording trials step by step (use the MJX or C
engine for a recorded trial), ``object_index`` (each trial's object is the one its gripper
touches, the engines' default).
"""

from __future__ import annotations

import copy
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import fail, int_at_least
from ..kernels.precision import full_precision
from ..outcomes import Outcomes
from ..progress import progress
from .inputs import check_batch_size, checked_inputs, unsimulated
from .mjx_engine import (LS_ITERATIONS, SOLVERS, _configure_warp, _sleeps, _solver_loop_conditional, _warp_data_sizes,
                         default_batch_size, joined, padded, warn_dropped)
from .mjx_steps import BatchSteps
from .model import lift_directions
from .rules import Schedule, gripper_rules, outcome_fields
from .worlds import WorldSet, canonical, structure_key

__all__ = ["balanced_batch_size", "run_trials_worlds"]

#: Data fields the per-step functions read (MJX names: ``_impl`` ones are MuJoCo Warp's nested
#: fields joined by ``__``), and those written before a step.
_READ = ("qpos", "qvel", "xpos", "xquat", "xipos", "site_xpos", "site_xquat", "mocap_pos", "mocap_quat", "ctrl",
         "xfrc_applied")
_READ_IMPL = ("contact__dist", "contact__worldid", "contact__efc_address", "contact__geom", "contact__includemargin",
              "nacon", "efc__force", "overflow")


def _field(d, name: str):
    """The MuJoCo Warp array of an MJX-style field name (``contact__dist``: ``d.contact.dist``)."""
    for part in name.split("__"):
        d = getattr(d, part)
    return d


def _flat_float(array):
    """A flat float32 Warp view of a contiguous Warp array of float32 scalars, vectors, quaternions or matrices."""
    import warp as wp

    n = array.size * wp.types.type_size_in_bytes(array.dtype) // 4
    return wp.array(ptr=array.ptr, dtype=wp.float32, shape=(n,), device=array.device, copy=False)


class _Batch:
    """One batch of B worlds on MuJoCo Warp: the model with per-world fields, its data, and the
    JAX views of that data the per-step functions read."""

    def __init__(self, world_set: WorldSet, impl_model, batch_size: int):
        import warp as wp
        from mujoco.mjx.third_party import mujoco_warp as mjw

        self.world_set = world_set
        self.varying = dict(world_set.varying)
        for field in ("geom_friction", "body_mass", "body_inertia"):        # scaled per trial
            self.varying.setdefault(field, np.asarray(getattr(impl_model, field))[None])
        self.m = mjw.put_model(impl_model, batch_sizes={f: batch_size for f in self.varying})
        self.m.opt.warn_overflow = 0
        self.m.opt.graph_conditional = _solver_loop_conditional()
        self.d = mjw.make_data(impl_model, nworld=batch_size, **_warp_data_sizes(impl_model, batch_size))
        self.views = {name: wp.to_jax(_field(self.d, name)) for name in _READ + _READ_IMPL}
        self._written, self._copied = {}, None
        self.graph = None
        self.mjw, self.wp = mjw, wp

    def load(self, world: np.ndarray, scale: np.ndarray, object_body: np.ndarray) -> None:
        """Set world i to scene ``world[i]`` with the scales ``scale[i]`` (friction, mass, -), at its initial state."""
        for field, values in self.varying.items():
            per_trial = np.array(values[world if len(values) > 1 else np.zeros_like(world)])   # one row: shared
            if field == "geom_friction":
                per_trial[:, :, 0] *= scale[:, :1]
            elif field == "body_mass":
                per_trial[:, object_body] *= scale[:, 1:2]
            elif field == "body_inertia":
                per_trial[:, object_body] *= scale[:, 1:2, None]
            target = getattr(self.m, field)
            layout = target.numpy()
            target.assign(per_trial.reshape(layout.shape).astype(layout.dtype))
        self.mjw.reset_data(self.m, self.d)
        qpos0 = self.varying.get("qpos0", np.asarray(self.world_set.model.qpos0)[None])
        self.d.qpos.assign(np.asarray(qpos0[world if len(qpos0) > 1 else np.zeros_like(world)], np.float32))

    def write(self, fields: dict) -> None:
        """Copy the per-step functions' new field values (JAX arrays) into the data, after JAX has
        computed them. The copies go on Warp's stream, before the :meth:`forward` or :meth:`step`
        that reads them; the JAX buffers are kept until that call has synchronised the device."""
        flat = jax.block_until_ready({name: jnp.ravel(value) for name, value in fields.items()})
        for name, value in flat.items():
            if name not in self._written:
                self._written[name] = _flat_float(_field(self.d, name))
            self.wp.copy(self._written[name], self.wp.from_jax(value))
        self._copied = flat

    def _finish(self) -> None:
        """Wait for Warp's stream (the JAX views read its results next), then free the copied buffers."""
        self.wp.synchronize_device(self.d.qpos.device)
        self._copied = None

    def forward(self) -> None:
        self.mjw.forward(self.m, self.d)
        self._finish()

    def step(self) -> None:
        """One physics step of every world (a captured CUDA graph on a GPU)."""
        wp = self.wp
        if self.d.qpos.device.is_cpu:
            self.mjw.step(self.m, self.d)
        else:
            if self.graph is None:
                with wp.ScopedCapture(device=self.d.qpos.device) as capture:
                    self.mjw.step(self.m, self.d)
                self.graph = capture.graph
            wp.capture_launch(self.graph)
        self._finish()


def _namespace(views: dict):
    """An ``mjx.Data``-like namespace over the views (MuJoCo Warp's fields under ``_impl``), with
    ``site_xmat`` from MuJoCo Warp's site quaternions as ``mjx.step`` makes it (MJX's
    ``support.sync_warp_xmat``)."""
    from mujoco.mjx._src import math as mjx_math

    site_xmat = jax.vmap(jax.vmap(mjx_math.quat_to_mat))(views["site_xquat"])
    return SimpleNamespace(**{k: views[k] for k in _READ}, site_xmat=site_xmat,
                           _impl=SimpleNamespace(**{k: views[k] for k in _READ_IMPL}))


class _StepFunctions:
    """The jitted per-step functions of one trial layout, schedule and gripper (shared by every
    world set of one structure: :func:`_step_functions`), on the JAX views of a batch's data."""

    def __init__(self, layout, schedule, rules):
        steps = BatchSteps(layout, schedule, rules)

        @jax.jit
        @full_precision
        def start(views, position, rotation):
            return steps.start(_namespace(views), position, rotation)

        @jax.jit
        @full_precision
        def first(views):
            return steps.first_state(_namespace(views))

        @jax.jit
        @full_precision
        def before(views, state, k, position, rotation, max_pull, held_q):
            return steps.before(_namespace(views), state, k, position, rotation, max_pull, held_q)

        @jax.jit
        @full_precision
        def after(views, state, k, overflow, geometry, world):
            geometry = None if geometry is None else (*jax.tree_util.tree_map(lambda a: a[world], geometry), True)
            d = _namespace(views)
            return steps.after(d, state, k, geometry), overflow | d._impl.overflow

        @jax.jit
        def final(views, state, start_pos, lift_dir):
            return steps.risen(_namespace(views), state, start_pos, lift_dir)

        self.steps = steps
        self.start, self.first, self.before, self.after, self.final = start, first, before, after, final


def _bounded(store: dict, key, make, size: int = 4):
    """``store[key]``, made by ``make()`` the first time; the oldest entry goes past ``size`` entries."""
    if key not in store:
        if len(store) >= size:
            store.pop(next(iter(store)))
        store[key] = make()
    return store[key]


_FUNCTIONS: dict = {}     # (structure, gripper, config) -> (schedule, rules, _StepFunctions)
_ENGINES: dict = {}       # (scene MJCFs, gripper, config) -> _Engine


class _Engine:
    """A world set's shared model on MuJoCo Warp, its batches, and its structure's step functions."""

    def __init__(self, world_set: WorldSet, gripper, config):
        import mujoco

        _configure_warp()
        model = world_set.model
        impl_model = copy.copy(model)
        impl_model.opt.solver = getattr(mujoco.mjtSolver, SOLVERS["warp"])
        impl_model.opt.ls_iterations = LS_ITERATIONS
        if not _sleeps("warp"):
            impl_model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self.impl_model, self.world_set = impl_model, world_set
        self.layout = world_set.layout

        def functions():                          # compiled once for every world set of this structure
            schedule = Schedule.of(config, len(world_set.scenes[0].objects), None)
            rules = gripper_rules(gripper)
            return schedule, rules, _StepFunctions(self.layout, schedule, rules)

        self.schedule, self.rules, self.functions = _bounded(_FUNCTIONS, (structure_key(model), gripper, config),
                                                             functions, size=8)
        self.geometry = _stacked_geometry(world_set) if self.layout.suction else None
        self._batches = {}

    def batch(self, size: int) -> _Batch:
        if size not in self._batches:
            self._batches[size] = _Batch(self.world_set, self.impl_model, size)
        return self._batches[size]

    def run(self, world, position, rotation, scale, lift_dir):
        """One batch of trials (arrays with leading axis B): (rules' final state, risen, overflow bits)."""
        batch = self.batch(len(world))
        batch.load(world, scale, self.layout.object_body)
        views = batch.views
        position, rotation = jnp.asarray(position, jnp.float32), jnp.asarray(rotation, jnp.float32)
        lift_dir = jnp.asarray(lift_dir, jnp.float32)
        max_pull = jnp.asarray(self.functions.steps.max_pull(scale), jnp.float32)
        world_j = jnp.asarray(world, jnp.int32)
        batch.write(self.functions.start(views, position, rotation))
        batch.forward()
        state, start_pos, held_q = self.functions.first(views)
        overflow = jnp.zeros(len(world), jnp.int32)
        for k in range(self.schedule.n_steps):
            k = jnp.int32(k)
            batch.write(self.functions.before(views, state, k, position, rotation, max_pull, held_q))
            batch.step()
            state, overflow = self.functions.after(views, state, k, overflow, self.geometry, world_j)
        return jax.device_get((state, self.functions.final(views, state, start_pos, lift_dir), overflow))


def _stacked_geometry(world_set: WorldSet):
    """The scenes' render geometry for the cup's seal rays, one scene per leading index (W, ...):
    mesh triangle lists padded to the longest (padding triangles not valid)."""
    per_world = [s.geometry for s in world_set.scenes]
    arrays = {}
    for kind, entry in per_world[0].arrays.items():
        arrays[kind] = {}
        for key in entry:
            values = [g.arrays[kind][key] for g in per_world]
            if key in ("triangles", "valid"):
                t_max = max(v.shape[1] for v in values)
                values = [np.concatenate([v, np.zeros((v.shape[0], t_max - v.shape[1]) + v.shape[2:], v.dtype)], 1)
                          for v in values]
            arrays[kind][key] = jnp.asarray(np.stack(values))
    return arrays, jnp.asarray(np.stack([g.geom_object for g in per_world]))


def balanced_batch_size(n: int, cap: int | None = None) -> int:
    """Trials per device batch for ``n`` trials of one world set: the fewest batches of at most
    ``cap`` trials (default :func:`~mjxgrasp.trials.mjx_engine.default_batch_size`'s cap on
    ``"warp"``: 16,384 on a GPU), of equal size rounded up to the smaller of the next power of two
    and the next multiple of an eighth of the cap (a few distinct sizes, each compiled once).

    A world set's trials rarely fill whole batches, and a padded trial costs about what a real
    one does (on an H100 a step took about 4.4 ms plus 0.31 us per world, BENCHMARKS.md): 27,824
    trials run as two batches of 14,336, not of 16,384 (the second one 11,440 trials and padding:
    12% fewer simulated worlds), 18,528 as two of 10,240, not of 16,384 (38% fewer).
    """
    cap = default_batch_size(1 << 30, "warp") if cap is None else int_at_least("cap", cap, 1)
    per = -(-n // -(-max(n, 1) // cap))
    quantum = max(1, cap // 8)
    return int(min(cap, 1 << max(0, int(np.ceil(np.log2(per)))), -(-per // quantum) * quantum))


def run_trials_worlds(scenes, grasps, gripper, config=None, *, scales=None, batch_size: int | None = None,
                      max_batch_size: int | None = None):
    """Run the trials of several scenes of one structure in shared MuJoCo Warp batches (module docstring).

    Args:
      scenes: W :class:`mjxgrasp.Scene` of one structure, objects in any order
        (:func:`mjxgrasp.trials.worlds.group_by_structure`; the trials run on their canonical
        order, :func:`~mjxgrasp.trials.worlds.canonical`, and the outcomes name the scenes' own
        object indices).
      grasps: W :class:`mjxgrasp.GraspSet`, scene w's grasps (world frame); invalid rows are not simulated.
      gripper: a :class:`mjxgrasp.ParallelJaw` or :class:`mjxgrasp.SuctionCup`.
      config: the trial; default as the other engines'.
      scales: None or W (N_w, 3) arrays of per-trial factors on friction, object mass and vacuum.
      batch_size: trials per device batch (the last one padded); default
        :func:`balanced_batch_size` of all the trials.
      max_batch_size: the largest batch :func:`balanced_batch_size` may choose (default the
        MuJoCo Warp cap of :func:`~mjxgrasp.trials.mjx_engine.default_batch_size`; not used where
        ``batch_size`` is given). Larger batches amortise the per-step fixed cost and need room on
        the device beside JAX's pool: it is not checked against the device's memory (MuJoCo Warp
        fails to allocate where it does not fit).

    Returns:
      W :class:`~mjxgrasp.outcomes.Outcomes`, engine ``"mjx-warp-worlds"``.
    """
    scenes, grasps = list(scenes), list(grasps)
    if len(grasps) != len(scenes):
        fail("grasps", f"one GraspSet per scene ({len(scenes)})", f"{len(grasps)}")
    if scales is not None and len(scales) != len(scenes):
        fail("scales", f"None or one (N, 3) array per scene ({len(scenes)})", f"{len(scales)}")
    checked = [checked_inputs(s, g, gripper, config, None, None if scales is None else scales[w])
               for w, (s, g) in enumerate(zip(scenes, grasps))]
    config = checked[0][0]
    check_batch_size(batch_size)
    if max_batch_size is not None:
        int_at_least("max_batch_size", max_batch_size, 1)
    rows = [np.flatnonzero(g.valid) for g in grasps]
    outs = [unsimulated(s, len(g), None) for s, g in zip(scenes, grasps)]
    scenes, orders = zip(*(canonical(s) for s in scenes))
    n = sum(len(r) for r in rows)
    if n == 0:
        return [Outcomes(**o, engine="mjx-warp-worlds") for o in outs]
    world = np.concatenate([np.full(len(r), w, np.int32) for w, r in enumerate(rows)])
    inputs = [np.concatenate(parts).astype(np.float32) for parts in zip(*(
        (g.position[r], g.rotation[r], s[r], lift_directions(config, g.rotation[r]))
        for g, r, (_, s) in zip(grasps, rows, checked)))]
    engine = _engine(tuple(scenes), gripper, config)
    bs = int(batch_size or balanced_batch_size(n, max_batch_size))
    parts = []
    with progress(n, "trials") as bar:
        for start in range(0, n, bs):
            chunk = [world[start:start + bs]] + [a[start:start + bs] for a in inputs]
            k = len(chunk[0])
            parts.append((*engine.run(*padded(chunk, bs)), k))
            bar.update(k)
    state, rise, overflow = joined(parts)
    warn_dropped(overflow)
    fields = outcome_fields(engine.schedule, engine.rules, state, rise)
    offset = 0
    for order, r, out in zip(orders, rows, outs):
        part = {key: value[offset:offset + len(r)] for key, value in fields.items()}
        part["object"] = np.where(part["object"] >= 0, order[np.maximum(part["object"], 0)], -1)   # the scene's indices
        for key, value in part.items():
            out[key][r] = value
        offset += len(r)
    return [Outcomes(**o, engine="mjx-warp-worlds") for o in outs]


def _engine(scenes: tuple, gripper, config) -> _Engine:
    """The engine of a world set, kept for the last two (scene MJCFs, gripper, config): each holds its
    batches' model and data on the device."""
    return _bounded(_ENGINES, (tuple(s.to_mjcf() for s in scenes), gripper, config),
                    lambda: _Engine(WorldSet.of(scenes, gripper, config), gripper, config), size=2)
