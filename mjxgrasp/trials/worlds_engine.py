"""The world engine: one batch of grasp trials across many scenes, on MuJoCo Warp directly.

A labelling job is thousands of distinct scenes with a few hundred trials each; the MJX engine
compiles one program per scene and fills a device batch only with trials of that scene. Here
the trials of every scene of a :class:`~mjxgrasp.trials.worlds.WorldSet` (scenes of one
structure) share batches: trial ``i`` is world ``i`` of one MuJoCo Warp model whose per-world
fields (meshes, geom frames and sizes, masses and inertias, :mod:`mjxgrasp.trials.worlds`) are
its scene's, times its perturbation scales (friction, object mass and inertia, as the MJX
engine's ``scales``). The trial, the rules and the per-step work are the MJX engine's
(:class:`~mjxgrasp.trials.mjx_steps.BatchSteps`, on ``jax.numpy``). A batch's whole trial is one
jitted JAX program (a ``fori_loop`` over the steps) in which ``mujoco_warp.step`` is a JAX FFI
call (``warp.jax_callable``) on JAX's own stream: it copies the fields the rules wrote into
MuJoCo Warp's data, launches the step (on a GPU one CUDA graph captured per batch) and copies
the fields the rules read out. The device never waits for the host between steps: the host
runs each step's FFI callback (about two dozen copies and a graph launch) ahead of the device.
The program is shared by the world sets of one structure and compiled once per batch size and
shape of the cup's seal geometry (scenes per set rounded up to a power of two, the longest
triangle list to a quarter octave; a jaw has none); the FFI call acts on the batch bound to its
device for the run (one at a time per device, the thread's JAX device and the Warp device of
the same card). Same model options as the MJX engine on MuJoCo Warp: Newton, the MJX engine's
line-search iterations, the solver loop ending once every trial has converged, sleeping on a
GPU only (and never with the neighbours fixed, ``TrialConfig.fix_neighbours``), the same contact
and constraint capacities.

Memory: MuJoCo Warp allocates the batch's model and data itself, beside JAX's pool (which takes
75% of a GPU by default, ``XLA_PYTHON_CLIENT_MEM_FRACTION``): the rest of the card must hold them.

Labels equal the per-scene MJX engine's on MuJoCo Warp (``run_trials_mjx(..., impl="warp")``)
up to MuJoCo Warp's run-to-run repeatability (its contact list is filled with atomic operations;
the tests compare them on the CPU). Not here: recording trials step by step (use the MJX or C
engine for a recorded trial), ``object_index`` (each trial's object is the one its gripper
touches, the engines' default).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import copy
import dataclasses
import functools
import inspect
import math
import sys
import threading
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import fail, int_at_least
from ..devices import device_memory
from ..kernels.precision import full_precision
from ..outcomes import Outcomes
from ..progress import progress
from .inputs import check_batch_size, check_per_scene, checked_inputs, one_model, trial_config, unsimulated
from .mjx_engine import (LS_ITERATIONS, SOLVERS, _configure_warp, _sleeps, _solver_loop_conditional, _warp_data_sizes,
                         default_batch_size, joined, padded, warn_dropped)
from .mjx_steps import BatchSteps
from .model import lift_directions
from .rules import Schedule, gripper_rules, outcome_fields
from .worlds import WorldSet, canonical, checked_scenes, structure_key

__all__ = ["batch_plan", "forget_world_sets", "prepare_world_set", "run_trials_worlds", "trace_count"]

#: Data fields the per-step functions read (MJX names: ``_impl`` ones are MuJoCo Warp's nested
#: fields joined by ``__``).
_READ = ("qpos", "qvel", "xpos", "xquat", "xipos", "site_xpos", "site_xquat", "mocap_pos", "mocap_quat", "ctrl",
         "xfrc_applied")
_READ_IMPL = ("contact__dist", "contact__worldid", "contact__efc_address", "contact__geom", "contact__includemargin",
              "nacon", "efc__force", "overflow")


#: Model fields every batch holds per world, scaled by each trial's perturbation (friction, object mass and inertia).
_SCALED = ("geom_friction", "body_mass", "body_inertia")


def _field(d, name: str):
    """The MuJoCo Warp array of an MJX-style field name (``contact__dist``: ``d.contact.dist``)."""
    for part in name.split("__"):
        d = getattr(d, part)
    return d


def _scalar(dtype):
    """The Warp scalar type of a Warp scalar, vector, quaternion or matrix type."""
    return getattr(dtype, "_wp_scalar_type_", dtype)


def _flat(array):
    """A flat Warp view (its scalar type) of a contiguous Warp array of scalars, vectors, quaternions or matrices."""
    import warp as wp

    if not array.is_contiguous:
        raise TypeError(f"a MuJoCo Warp field of shape {array.shape} is not contiguous: it cannot be copied flat")
    scalar = _scalar(array.dtype)
    n = array.size * wp.types.type_size_in_bytes(array.dtype) // wp.types.type_size_in_bytes(scalar)
    return wp.array(ptr=array.ptr, dtype=scalar, shape=(n,), device=array.device, copy=False)


def _read_spec(d) -> tuple:
    """((name, shape, dtype name), ...) of the read fields as JAX arrays (vector types as trailing axes)."""
    import warp as wp

    spec = []
    for name in _READ + _READ_IMPL:
        array = _field(d, name)
        if _scalar(array.dtype) not in (wp.float32, wp.int32):
            raise TypeError(f"MuJoCo Warp's {name} holds {array.dtype}, not float32 or int32 values")
        shape = tuple(array.shape) + tuple(getattr(array.dtype, "_shape_", ()))
        spec.append((name, shape, "int32" if _scalar(array.dtype) == wp.int32 else "float32"))
    return tuple(spec)


class _Batch:
    """One batch of B worlds on MuJoCo Warp: the model with per-world fields and its data, which
    the trial program (:class:`_StepFunctions`) reads and writes only through :func:`_physics`
    while the batch is bound to its device (:meth:`bound`)."""

    def __init__(self, world_set: WorldSet, impl_model, batch_size: int, device):
        import warp as wp
        from mujoco.mjx.third_party import mujoco_warp as mjw

        self.world_set, self.device, self.graph, self._flats = world_set, device, None, {}
        self.mjw, self.wp = mjw, wp
        self.varying = dict(world_set.varying)
        for field in _SCALED:
            self.varying.setdefault(field, np.asarray(getattr(impl_model, field))[None])
        with wp.ScopedDevice(device):
            self.m = mjw.put_model(impl_model, batch_sizes={f: batch_size for f in self.varying})
            self.m.opt.warn_overflow = 0
            self.m.opt.graph_conditional = _solver_loop_conditional()
            self.d = mjw.make_data(impl_model, nworld=batch_size, **_warp_data_sizes(impl_model, batch_size))
        self.read_spec = _read_spec(self.d)

    def load(self, world: np.ndarray, scale: np.ndarray, object_body: np.ndarray) -> None:
        """Set world i to scene ``world[i]`` with the scales ``scale[i]`` (friction, mass, -), at its
        initial state; on a GPU, capture the step as a CUDA graph the first time. Returns once done."""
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
        qpos0 = self.varying.get("qpos0", np.asarray(self.world_set.model.qpos0)[None])
        with self.wp.ScopedDevice(self.device):
            self.mjw.reset_data(self.m, self.d)
            self.d.qpos.assign(np.asarray(qpos0[world if len(qpos0) > 1 else np.zeros_like(world)], np.float32))
            if self.world_set.static_poses is not None:            # each world's static geoms (WorldSet.static_poses)
                geoms, *poses = self.world_set.static_poses
                for target, values in zip((self.d.geom_xpos, self.d.geom_xquat), poses):
                    full = target.numpy()
                    full[:, geoms] = values[world]
                    target.assign(full)
            if self.graph is None and not self.device.is_cpu:
                with self.wp.ScopedCapture(device=self.device) as capture:
                    self.mjw.step(self.m, self.d)
                self.graph = capture.graph
        self.wp.synchronize_device(self.device)

    def flat(self, name: str):
        """The flat view (:func:`_flat`) of one of the data's fields, made once."""
        if name not in self._flats:
            self._flats[name] = _flat(_field(self.d, name))
        return self._flats[name]

    def apply(self, op: str, written, inputs, read, outputs) -> None:
        """:func:`_physics`'s work, on the current device and stream (JAX's, in its FFI call): copy ``inputs``
        into the fields ``written``, run ``op`` ("read", "forward" or "step"), copy the fields
        ``read`` into ``outputs`` (flat Warp arrays)."""
        wp = self.wp
        for name, value in zip(written, inputs):
            wp.copy(self.flat(name), value)
        if op == "forward":
            self.mjw.forward(self.m, self.d)
        elif op == "step":
            if self.graph is None:
                self.mjw.step(self.m, self.d)
            else:
                wp.capture_launch(self.graph)
        for name, value in zip(read, outputs):
            wp.copy(value, self.flat(name))

    @contextlib.contextmanager
    def bound(self):
        """Bind the batch to its device for a trial program's run (the program's :func:`_physics`
        calls act on it), with the device's lock held (:func:`_device_lock`)."""
        key = str(self.device)
        _BOUND[key] = self
        try:
            yield
        finally:
            del _BOUND[key]


_TRACES = [0]                # trial programs traced (compiled) in this process: trace_count()
_BOUND: dict = {}            # Warp device name -> the _Batch a running trial program acts on
_DEVICE_LOCKS: dict = {}     # Warp device name -> lock held while a batch is made, loaded or run there
_PHYSICS_CALLS: dict = {}    # (op, written names, read (name, dtype)) -> Warp's JAX FFI callable


def _device_lock(device) -> threading.Lock:
    """The lock of a Warp device: one thread at a time makes, loads and runs batches there (a
    step's graph capture records any work on the device's stream; a bound batch is the device's)."""
    return _DEVICE_LOCKS.setdefault(str(device), threading.Lock())


def trace_count() -> int:
    """How many times a world-engine trial program has been traced (compiled) in this process."""
    return _TRACES[0]


def _warp_device(jax_device):
    """The Warp device of a JAX device (the same card, or the host)."""
    import warp as wp

    return wp.device_from_jax(jax_device)


def _jax_device():
    """The JAX device this thread's computations run on (``jax.default_device`` or the first device)."""
    device = jax.config.jax_default_device
    if device is None:
        return jax.devices()[0]
    return jax.devices(device)[0] if isinstance(device, str) else device


def _physics_call(op: str, written: tuple, read: tuple):
    """The JAX FFI call (``warp.jax_callable``, no graph capture: it acts on the bound batch,
    whose captured step it launches) of ``op`` writing the fields ``written`` (flat float32
    inputs) and returning the fields ``read`` ((name, dtype name), flat outputs). Its first input
    is an order token (int32, unread): the previous call's output, so that the calls of a program
    are ordered by data, not only by the loop around them."""
    import warp as wp

    key = (op, written, read)
    if key not in _PHYSICS_CALLS:
        n, read_names = len(written), [name for name, _ in read]

        def physics(*arrays):
            device = str(arrays[-1].device)
            batch = _BOUND.get(device)
            if batch is None:
                raise RuntimeError(f"a world-engine trial program ran on {device} with no batch bound there")
            batch.apply(op, written, arrays[1:n + 1], read_names, arrays[n + 1:])

        positional = inspect.Parameter.POSITIONAL_OR_KEYWORD
        parameters = ([inspect.Parameter("order", positional, annotation=wp.array(dtype=wp.int32))]
                      + [inspect.Parameter(f"in_{name}", positional, annotation=wp.array(dtype=wp.float32))
                         for name in written]
                      + [inspect.Parameter(f"out_{name}", positional, annotation=wp.array(dtype=getattr(wp, dtype)))
                         for name, dtype in read])
        physics.__signature__ = inspect.Signature(parameters)
        physics.__annotations__ = {p.name: p.annotation for p in parameters}
        _PHYSICS_CALLS[key] = wp.jax_callable(physics, num_outputs=len(read), graph_mode=wp.JaxCallableGraphMode.NONE,
                                              vmap_method=None, has_side_effect=True)
    return _PHYSICS_CALLS[key]


def _physics(op: str, written: dict, read_spec: tuple, order) -> dict:
    """Inside a trial program: write the fields ``written`` (name -> JAX array) into the bound
    batch's data, run ``op`` on it and return its read fields (``read_spec``, :func:`_read_spec`)
    as JAX arrays, after the call that made ``order`` (an int32 array: the previous call's
    ``nacon``). Empty fields are neither written nor copied (zeros of their shape)."""
    names = tuple(name for name, value in written.items() if value.size)
    copied = tuple((name, shape, dtype) for name, shape, dtype in read_spec if math.prod(shape))
    call = _physics_call(op, names, tuple((name, dtype) for name, _, dtype in copied))
    flat = [jnp.ravel(written[name]).astype(jnp.float32) for name in names]
    outputs = call(jnp.ravel(order).astype(jnp.int32), *flat,
                   output_dims={f"out_{name}": (math.prod(shape),) for name, shape, _ in copied})
    outputs = outputs if isinstance(outputs, (list, tuple)) else [outputs]
    fields = {name: jnp.zeros(shape, dtype) for name, shape, dtype in read_spec}
    fields.update({name: out.reshape(shape) for (name, shape, _), out in zip(copied, outputs)})
    return fields


def _namespace(fields: dict):
    """An ``mjx.Data``-like namespace over the read fields (MuJoCo Warp's under ``_impl``), with
    ``site_xmat`` from MuJoCo Warp's site quaternions as ``mjx.step`` makes it (MJX's
    ``support.sync_warp_xmat``)."""
    from mujoco.mjx._src import math as mjx_math

    site_xmat = jax.vmap(jax.vmap(mjx_math.quat_to_mat))(fields["site_xquat"])
    return SimpleNamespace(**{k: fields[k] for k in _READ}, site_xmat=site_xmat,
                           _impl=SimpleNamespace(**{k: fields[k] for k in _READ_IMPL}))


class _StepFunctions:
    """The trial program of one trial layout, schedule and gripper (shared by every world set of
    one structure: ``_FUNCTIONS``): the whole trial of a bound batch in one jitted JAX
    program, a ``fori_loop`` over the steps in which the rules run on JAX and MuJoCo Warp steps
    the batch through :func:`_physics` on JAX's stream (no host round trip per step)."""

    def __init__(self, layout, schedule, rules):
        steps = BatchSteps(layout, schedule, rules)

        @functools.partial(jax.jit, static_argnames=("read_spec",))
        @full_precision
        def trial(position, rotation, max_pull, lift_dir, world, geometry, read_spec):
            """(rules' final state, risen (B,), overflow bits (B,)) of the bound batch's trials."""
            _TRACES[0] += 1
            def physics(op, written, after):
                return _physics(op, written, read_spec, after["nacon"])

            fields = physics("read", {}, {"nacon": jnp.zeros(1, jnp.int32)})
            fields = physics("forward", steps.start(_namespace(fields), position, rotation), fields)
            state, start_pos, held_q = steps.first_state(_namespace(fields))
            per_world = None if geometry is None else (*jax.tree_util.tree_map(lambda a: a[world], geometry), True)

            def step(k, carry):
                fields, state, overflow = carry
                fields = physics("step", steps.before(_namespace(fields), state, k, position, rotation, max_pull,
                                                      held_q), fields)
                state = steps.after(_namespace(fields), state, k, per_world)
                return fields, state, overflow | fields["overflow"]

            fields, state, overflow = jax.lax.fori_loop(0, schedule.n_steps, step,
                                                        (fields, state, jnp.zeros(len(world), jnp.int32)))
            return state, steps.risen(_namespace(fields), state, start_pos, lift_dir), overflow

        self.steps, self.trial = steps, trial


#: A batch's MuJoCo Warp data and per-world model fields are estimated as this many times the
#: bytes of their arrays (allocator rounding, the captured graph): a lower bound of what it takes
#: (MuJoCo Warp's own temporaries are not counted); a batch whose estimate exceeds what Warp's
#: device can hold beside JAX's pool (:func:`_warp_memory`) is refused before anything is
#: allocated (:meth:`_Engine.check_memory`).
WARP_MEMORY_FACTOR = 1.25


def _warp_bytes(struct) -> int:
    """Bytes of the Warp arrays of a MuJoCo Warp ``Data`` (its nested structs included)."""
    import warp as wp

    total = 0
    for field in dataclasses.fields(struct):
        value = getattr(struct, field.name)
        if isinstance(value, wp.array):
            total += value.capacity or 0
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            total += _warp_bytes(value)
    return total


def _warp_memory(device) -> tuple[int, str]:
    """(bytes, what they are) that MuJoCo Warp's batches can have on the Warp ``device``: a GPU's
    memory less JAX's pool (``device_memory``, which JAX takes up front), or the host's memory.
    An upper bound (batches already allocated are not subtracted): it refuses only batches that
    could not fit at all."""
    if device.is_cpu:
        return int(device.total_memory), "host memory"
    jax_pool, _ = device_memory()
    return int(device.total_memory) - (jax_pool if jax.default_backend() == "gpu" else 0), \
        f"{device.name} memory beside JAX's pool"


def _bounded(store: dict, key, make, size: int = 4):
    """``store[key]``, made by ``make()`` the first time; the oldest entry goes past ``size`` entries.
    One thread at a time (a world set may be built on a builder thread beside a run)."""
    with _BOUNDED_LOCK:
        if key not in store:
            _make_room(store, size)
            store[key] = make()
        return store[key]


def _make_room(store: dict, size: int) -> None:
    """Drop ``store``'s oldest entries (first inserted first) until one more fits in ``size``; the
    caller holds the store's lock."""
    while len(store) >= size:
        store.pop(next(iter(store)))


_BOUNDED_LOCK = threading.Lock()


_FUNCTIONS: dict = {}     # (structure, gripper, config) -> (schedule, rules, _StepFunctions)
_ENGINES: dict = {}       # (scene MJCF digests, gripper, config) -> Future of an _Engine


class _Engine:
    """A world set's shared model on MuJoCo Warp, its batches, and its structure's step functions."""

    def __init__(self, world_set: WorldSet, gripper, config, key: tuple):
        import mujoco

        _configure_warp()
        model = world_set.model
        impl_model = copy.copy(model)
        impl_model.opt.solver = getattr(mujoco.mjtSolver, SOLVERS["warp"])
        impl_model.opt.ls_iterations = LS_ITERATIONS
        if not _sleeps("warp"):
            impl_model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self.impl_model, self.world_set, self.key = impl_model, world_set, key
        self.layout = world_set.layout

        def functions():                          # compiled once for every world set of this structure
            schedule = Schedule.of(config, len(world_set.scenes[0].objects), None)
            rules = gripper_rules(gripper)
            return schedule, rules, _StepFunctions(self.layout, schedule, rules)

        self.schedule, self.rules, self.functions = _bounded(_FUNCTIONS, (structure_key(model), gripper, config),
                                                             functions, size=8)
        self.geometry = _stacked_geometry(world_set) if self.layout.suction else None
        self._batches, self._geometry_on = {}, {}

    @functools.cached_property
    def world_bytes(self) -> tuple[int, int]:
        """(bytes per world, bytes shared by a batch) of a batch's data (measured once, on data
        made for one and two worlds: its contact list grows with the batch) and per-world model
        fields (float32 or int32 values of the scene-varying and per-trial scaled fields)."""
        from mujoco.mjx.third_party import mujoco_warp as mjw

        one, two = (_warp_bytes(mjw.make_data(self.impl_model, nworld=b, **_warp_data_sizes(self.impl_model, b)))
                    for b in (1, 2))
        fields = set(self.world_set.varying) | set(_SCALED)
        per_world_fields = 4 * sum(np.asarray(getattr(self.impl_model, f)).size for f in fields)
        return two - one + per_world_fields, 2 * one - two

    def check_memory(self, sizes, device, argument: str) -> None:
        """Refuse the new batches of ``sizes`` worlds (a run's distinct sizes, all allocated
        together) that would not fit the Warp ``device`` (:data:`WARP_MEMORY_FACTOR`), naming
        ``argument``, the one that chose the sizes. Batches already made are not counted again."""
        new = sorted(size for size in set(sizes) if (str(device), size) not in self._batches)
        if not new:
            return
        per_world, shared = self.world_bytes
        need = WARP_MEMORY_FACTOR * sum(shared + per_world * size for size in new)
        have, where = _warp_memory(device)
        if need > have:
            fits = max(0, int((have / WARP_MEMORY_FACTOR - shared) // per_world))
            fail(argument, f"batches that fit the {have / 1e9:.1f} GB of {where}: at most about {fits:,} trials "
                 f"(about {WARP_MEMORY_FACTOR * per_world / 1e3:.0f} kB a world)",
                 f"{' + '.join(f'{size:,}' for size in new)} (about {need / 1e9:,.1f} GB)")

    def batch(self, size: int, device) -> _Batch:
        """The batch of ``size`` worlds on Warp's ``device``, made the first time (under the device's lock)."""
        key = (str(device), size)
        if key not in self._batches:
            self._batches[key] = _Batch(self.world_set, self.impl_model, size, device)
        return self._batches[key]

    def run(self, world, position, rotation, scale, lift_dir):
        """One batch of trials (arrays with leading axis B) on this thread's JAX device (and the Warp
        device that is the same card): (rules' final state, risen, overflow bits)."""
        jax_device = _jax_device()
        device = _warp_device(jax_device)
        inputs = jax.device_put([np.asarray(a, np.float32) for a in (
            position, rotation, self.functions.steps.max_pull(scale), lift_dir)] + [np.asarray(world, np.int32)],
            jax_device)
        if str(jax_device) not in self._geometry_on:
            self._geometry_on[str(jax_device)] = jax.device_put(self.geometry, jax_device)
        geometry = self._geometry_on[str(jax_device)]
        with _device_lock(device):
            batch = self.batch(len(world), device)
            batch.load(world, scale, self.layout.object_body)
            with batch.bound():
                result = self.functions.trial(*inputs, geometry, read_spec=batch.read_spec)
                try:
                    jax.block_until_ready(result)
                except BaseException:               # interrupted or failed: the program ends before the unbinding
                    with contextlib.suppress(BaseException):
                        jax.block_until_ready(result)
                    raise
        return jax.device_get(result)


def _rounded_up(n: int, parts: int) -> int:
    """``n`` rounded up to one of ``parts`` sizes per octave (1: the next power of two; 4: the next
    multiple of a quarter of the power of two below, at most 25% more)."""
    if n <= parts:
        return max(n, 1)
    quantum = 1 << max(0, n.bit_length() - 1 - (parts.bit_length() - 1))
    return -(-n // quantum) * quantum


def _stacked_geometry(world_set: WorldSet):
    """The scenes' render geometry for the cup's seal rays (NumPy, on the host), one scene per leading index (W', ...):
    mesh triangle lists padded to a quarter-octave size above the longest (padding triangles not
    valid), and the scenes to the next power of two (copies of the first, never indexed), so that
    world sets of one structure share a few shapes of the trial program (:class:`_StepFunctions`)."""
    per_world = [s.geometry for s in world_set.scenes]
    per_world += per_world[:1] * (_rounded_up(len(per_world), 1) - len(per_world))
    arrays = {}
    for kind, entry in per_world[0].arrays.items():
        arrays[kind] = {}
        for key in entry:
            values = [g.arrays[kind][key] for g in per_world]
            if key in ("triangles", "valid"):
                t_max = _rounded_up(max(v.shape[1] for v in values), 4)
                values = [np.concatenate([v, np.zeros((v.shape[0], t_max - v.shape[1]) + v.shape[2:], v.dtype)], 1)
                          for v in values]
            arrays[kind][key] = np.stack(values)
    return arrays, np.stack([g.geom_object for g in per_world])


def batch_plan(n: int, cap: int | None = None) -> tuple[int, ...]:
    """The device batches' sizes for ``n`` trials of one world set: the fewest batches of at most
    ``cap`` trials (default :func:`~mjxgrasp.trials.mjx_engine.default_batch_size`'s cap on
    ``"warp"``: 16,384 on a GPU), each size rounded up to the smaller of the next power of two and
    the next multiple of an eighth of the cap (a few distinct sizes, each compiled once): of the
    two plans "equal batches" and "full batches and one smaller last batch", the one that
    simulates fewer worlds (equal batches where both do).

    A padded trial costs about what a real one does, and a step's cost is about a fixed part per
    batch plus a part per world (on an H100 1.4 ms plus 0.37 us per world, BENCHMARKS.md), so at
    one number of batches the fewer worlds the better: 27,824 trials run as two batches of 14,336
    (not 16,384 and 11,440 trials padded to 16,384), 71,952 as four of 16,384 and one of 8,192
    (73,728 worlds; five equal batches would be five of 16,384: 81,920).
    """
    cap = default_batch_size(1 << 30, "warp") if cap is None else int_at_least("cap", cap, 1)
    n = max(int(n), 1)
    batches = -(-n // cap)
    quantum = max(1, cap // 8)

    def rounded(k: int) -> int:
        return int(min(cap, 1 << max(0, int(np.ceil(np.log2(k)))), -(-k // quantum) * quantum))

    equal = (rounded(-(-n // batches)),) * batches
    last = (cap,) * (batches - 1) + (rounded(n - (batches - 1) * cap),)
    return last if sum(last) < sum(equal) else equal


def run_trials_worlds(scenes, grasps, gripper, config=None, *, scales=None, batch_size: int | None = None,
                      max_batch_size: int | None = None, world_set=None):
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
      batch_size: trials per device batch (the last one padded); default the batches of
        :func:`batch_plan` for all the trials.
      max_batch_size: the largest batch :func:`batch_plan` may choose (default the
        MuJoCo Warp cap of :func:`~mjxgrasp.trials.mjx_engine.default_batch_size`; not used where
        ``batch_size`` is given). Larger batches amortise the per-step fixed cost and need room on
        the device beside JAX's pool: a new batch that could not fit there at all is refused
        before it is allocated, with an error naming ``batch_size`` or ``max_batch_size``
        (:data:`WARP_MEMORY_FACTOR`; one that passes may still fail to allocate where other
        batches or MuJoCo Warp's temporaries take the room).
      world_set: None, or :func:`prepare_world_set`'s result for these scenes, gripper and config
        (built ahead, on any thread); else the world set is found in the engine cache or built here.

    Returns:
      W :class:`~mjxgrasp.outcomes.Outcomes`, engine ``"mjx-warp-worlds"``.
    """
    scenes, grasps = list(scenes), list(grasps)
    check_per_scene(scenes, grasps, scales)
    checked = [checked_inputs(s, g, gripper, config, None, None if scales is None else scales[w])
               for w, (s, g) in enumerate(zip(scenes, grasps))]
    config = one_model(checked[0][0], "run_trials_across")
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
    if world_set is None:
        engine = _engine(tuple(scenes), gripper, config)
    elif getattr(world_set, "key", None) != _engine_key(tuple(scenes), gripper, config):
        fail("world_set", "None or prepare_world_set's result for these scenes, gripper and config",
             f"{type(world_set).__name__} of other scenes or settings")
    else:
        engine = world_set
    sizes = (int(batch_size),) * -(-n // batch_size) if batch_size else batch_plan(n, max_batch_size)
    engine.check_memory(sizes, _warp_device(_jax_device()), "batch_size" if batch_size else "max_batch_size")
    parts, start = [], 0
    with progress(n, "trials") as bar:
        for size in sizes:
            chunk = [world[start:start + size]] + [a[start:start + size] for a in inputs]
            k = len(chunk[0])
            parts.append((*engine.run(*padded(chunk, size)), k))
            bar.update(k)
            start += size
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


_ENGINES_LOCK = threading.Lock()


def prepare_world_set(scenes, gripper, config=None):
    """Build the world set of ``scenes`` (one structure) and its engine on the host, ahead of
    :func:`run_trials_worlds` on the same scenes, gripper and config: pass the result as its
    ``world_set`` and the run starts stepping at once. A job's next world set can so be built on
    another thread while the device steps the current one
    (:func:`mjxgrasp.trials.worlds_runner.run_trials_across`). No batch is allocated on a device
    (the structure's step functions, made once per structure, may put a few constants on JAX's
    default device); the engine cache (:func:`_engine`) keeps the last two, the caller keeps this one."""
    config = one_model(trial_config(gripper, config), "run_trials_across")
    return _engine(tuple(canonical(s)[0] for s in checked_scenes(scenes)), gripper, config)


def forget_world_sets() -> None:
    """Drop the kept engines (their device batches are freed once no run holds them): the next run
    builds its world sets anew, as a job does for scenes it has not run. The scenes' compiled trial
    models (:func:`mjxgrasp.trials.worlds.scene_structure`; :func:`~mjxgrasp.trials.worlds.forget_trial_models`
    drops them), the compiled trial programs and MuJoCo Warp's kernels stay."""
    with _ENGINES_LOCK:
        _ENGINES.clear()


def _engine_key(scenes: tuple, gripper, config) -> tuple:
    """The engine cache's key of canonical ``scenes``: (their MJCF digests, gripper, config), as the
    scene trial models' cache keys them (:attr:`mjxgrasp.Scene.mjcf_digest`)."""
    return tuple(s.mjcf_digest for s in scenes), gripper, config


def _engine(scenes: tuple, gripper, config) -> _Engine:
    """The engine of a world set, kept for the last two (scene MJCF digests, gripper, config): each holds its
    batches' model and data on the device. Thread-safe: an engine being built by one thread is
    waited for by another that asks for it (built once); one whose build failed or was
    interrupted is not kept, and those waiting for it get its error."""
    key = _engine_key(scenes, gripper, config)
    with _ENGINES_LOCK:
        entry, building = _ENGINES.get(key), False
        if entry is None:
            _make_room(_ENGINES, 2)
            entry = _ENGINES[key] = concurrent.futures.Future()
            building = True
    if building:
        try:
            entry.set_result(_Engine(WorldSet.of(scenes, gripper, config), gripper, config, key))
        finally:
            if not entry.done():                   # failed or interrupted: dropped, the waiters told why
                with _ENGINES_LOCK:
                    if _ENGINES.get(key) is entry:
                        del _ENGINES[key]
                entry.set_exception(sys.exc_info()[1] or RuntimeError("the world set's build was interrupted"))
    return entry.result()
