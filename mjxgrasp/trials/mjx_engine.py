"""MJX engine for grasp trials, jaw and suction: the rules of :mod:`mjxgrasp.trials.rules` on MJX.

The model is the C engine's (:func:`mjxgrasp.trials.model.prepared_model`, put on the device
with ``mjx.put_model``). A batch of trials is one ``jax.lax.scan`` over the steps of the trial
with the batch's states and :class:`~mjxgrasp.trials.rules.TrialState` in its carry. Step ``k``
sets, per trial, the mocap target from :func:`mjxgrasp.trials.protocol.wrist_target` at
``t_k = k * timestep`` (the very function, vmapped, not precomputed arrays) and the gripper's
controls from its rules, calls the batched ``mjx.step``, reduces the batch's contacts per trial
(:mod:`mjxgrasp.trials.mjx_contacts`, either data layout) and runs the rules' update on ``jax.numpy``
over the batch: the same functions the C engine runs on NumPy. The cup's seal rays are cast
with :func:`mjxgrasp.trials.vacuum.scene_seal_gaps` (JAX rays against the scene's render geoms; the C
engine uses ``mj_ray``: the same geometry and criterion). A contact is "there" when
``dist < includemargin`` (MuJoCo C keeps exactly the contacts with ``dist < margin``; the trial
models have no ``gap``). Trials of a batch are independent: a trial that blows up leaves the
others' results unchanged (on MuJoCo Warp, whose trials share one contact list, as long as that
list does not overflow: the engine warns when it does).

Per-trial ``scales`` (friction, mass, vacuum) become batched model fields (friction, body
mass and inertia with a leading batch axis, the rest of the model shared through ``vmap``'s
``in_axes``), so perturbed copies share one compiled program.

Solver (:data:`SOLVERS`): the trial model's physics (elliptic cones, ``impratio`` 10,
tolerance, at most 100 iterations), solved with Newton on MuJoCo Warp (as the C engine does)
and with conjugate gradients on the JAX implementation, whose vmapped line search pays for every
one of its ``ls_iterations`` (:data:`LS_ITERATIONS`, 8 instead of MuJoCo's 50); on MuJoCo Warp
the solver loop ends once every trial of the batch has converged (``graph_conditional``, a
conditional node of the step's CUDA graph, CUDA >= 12.4; :func:`_solver_loop_conditional`):
each trial does the same iterations either way. Matrix products are traced at full float32
precision (:func:`mjxgrasp.kernels.precision.full_precision`), not the TF32 GPUs default to.
The measurements behind these choices are in BENCHMARKS.md ("Grasp trials").

Not in this engine: MuJoCo's bad-acceleration warning (``mjWARN_BADQACC``) has no MJX
counterpart, so only the non-finite and speed checks mark a trial unstable. MJX runs in float32
(unless ``jax_enable_x64`` is on) while the C engine runs in float64: labels agree away from
the physical limits, metrics (slip, peak force, time held) agree only approximately.

``impl``: ``"jax"`` (MJX's JAX implementation) or ``"warp"`` (MuJoCo Warp, which mujoco-mjx
bundles; needs NVIDIA Warp, ``warp-lang``: the ``warp`` and ``test`` extras install it);
``impl=None`` picks ``"warp"`` where warp-lang is installed, else ``"jax"``
(:func:`default_impl`). Both run the same model, trial and rules; what differs:

- contacts: the JAX implementation evaluates a fixed list per trial, the
  :data:`~mjxgrasp.trials.model.MJX_MAX_CONTACTS` closest candidates (a warning tells how many
  trials' active contacts filled it); MuJoCo Warp one list for the whole batch with room for
  that many contacts per trial on average, and up to that many contacts' constraint rows per
  trial (:func:`_warp_data_sizes`; a warning tells when a call overflowed either, which Warp
  flags per batch, not per trial);
- sleeping (:attr:`~mjxgrasp.trials.protocol.TrialConfig.sleep`, :func:`_sleeps`): MuJoCo Warp on a GPU
  puts resting objects to sleep as MuJoCo C does; MJX's JAX implementation has no sleeping, and
  MuJoCo Warp on a CPU runs without it too (its sleeping path is several times slower there);
  without it resting objects are simulated awake: the same physics up to their creep below the
  sleep tolerance;
- determinism: MuJoCo Warp fills its contact list with atomic operations, so the order of a
  trial's contacts, and with it the last bits of its solution, changes from run to run (a few
  labels in ten thousand change between identical runs on a GPU). Both implementations sum the
  contact forces per trial with scatter-adds (:mod:`mjxgrasp.trials.mjx_contacts`), which GPUs run in
  no fixed order, so peak forces may differ in their last bits between runs there.
  Bitwise-repeatable results come from the C engine.

Compilation: the jitted rollout is cached per (scene MJCF, gripper, config, object_index,
impl) and compiled once per batch size; a second call with the same ones does not retrace
(:func:`trace_count`). MuJoCo Warp's messages are off and its kernels are
cached in mjxgrasp's cache folder (:func:`_configure_warp`).
"""

from __future__ import annotations

import os
import warnings
from functools import cached_property, lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import fail
from ..grasps import GraspSet
from ..devices import device_memory
from ..kernels.precision import full_precision
from .mjx_contacts import is_warp
from .mjx_steps import BatchSteps
from ..outcomes import Outcomes
from ..progress import progress
from ..world.scene import Scene
from .protocol import TrialConfig
from .inputs import check_batch_size, checked_inputs, unsimulated
from .model import MJX_MAX_CONTACTS, TrialLayout, lift_directions, prepared_model
from .neighbours import run_by_target
from .trace import TraceSteps, check_record, with_traces
from .rules import Schedule, TrialState, gripper_rules, outcome_fields

__all__ = ["IMPLS", "LS_ITERATIONS", "SOLVERS", "available_impls", "default_batch_size", "default_impl", "run_trials_mjx",
           "trace_count", "warp_unavailable"]

IMPLS = ("jax", "warp")
#: Line-search iterations of MJX's solver per solver iteration (module docstring: "Solver").
LS_ITERATIONS = 8
#: The constraint solver per implementation, ``mujoco.mjtSolver`` names (module docstring: "Solver").
SOLVERS = {"jax": "mjSOL_CG", "warp": "mjSOL_NEWTON"}
_TRACES = [0]
# MuJoCo Warp's overflow bits (mujoco_warp OverflowType) that drop contacts or constraint rows or
# leave the step undefined: NEFC, NJMAX_NNZ, BROADPHASE, NARROWPHASE, CCD, HFIELD (bits 0-5) and
# NVMAX (bit 7); not the solver's iteration limits, which CG and Newton reach as MuJoCo C does.
_WARP_DROPPED = 0b10111111


def warn_dropped(overflow: np.ndarray) -> None:
    """Warn (to the engine's caller's caller) where MuJoCo Warp's overflow bits (B,) say that
    contacts or constraint rows were dropped: the batch's shared contact list or a trial's rows."""
    if np.any(overflow & _WARP_DROPPED):
        warnings.warn("MuJoCo Warp overflowed its contact or constraint capacity in this call "
                      "(trials.mjx_engine._warp_data_sizes): contacts or constraints beyond it were dropped", stacklevel=3)


def _solver_loop_conditional() -> bool:
    """Whether MuJoCo Warp's solver loop can stop once every trial has converged (module docstring:
    "Solver"): always on a CPU, on a GPU where CUDA supports conditional graph nodes (CUDA >= 12.4)."""
    import warp as wp

    return jax.default_backend() == "cpu" or wp.is_conditional_graph_supported()


def _configure_warp() -> None:
    """NVIDIA Warp set up before it initialises: its kernel cache in mjxgrasp's cache folder
    (:func:`mjxgrasp.caches.warp_kernel_cache`), and its messages off: without that, every MJX
    call on MuJoCo Warp printed a line per kernel module loaded (~45 on the first call of a
    process) to standard output. Warp >= 1.19 reads ``config.log_level`` (warnings and errors
    still show), older ones ``config.quiet``. ``MJXGRASP_WARP_VERBOSE=1`` in the environment
    keeps the messages."""
    import warp as wp

    from ..caches import warp_kernel_cache

    warp_kernel_cache()

    if os.environ.get("MJXGRASP_WARP_VERBOSE", "0").strip().lower() in ("0", "", "false", "no", "off"):
        wp.config.quiet = True
        if hasattr(wp, "LOG_WARNING"):
            wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)


def _sleeps(impl: str) -> bool:
    """Whether the engine keeps the trial model's sleeping (module docstring: "sleeping"): on
    MuJoCo Warp on a GPU only."""
    return impl == "warp" and jax.default_backend() != "cpu"


def trace_count() -> int:
    """How many times the MJX rollout has been traced (compiled) in this process."""
    return _TRACES[0]


def warp_unavailable() -> str | None:
    """Why MJX's MuJoCo Warp implementation cannot run here, or None when it can: warp-lang must
    be installed and import (MJX's own test, ``mujoco.mjx.warp.WARP_INSTALLED``), and mujoco and
    mujoco-mjx must be of one release (major.minor): the MuJoCo Warp that mujoco-mjx carries
    reads the fields of its own release's compiled models (mujoco 4.2.0 with mujoco-mjx 4.1.0
    fails on a missing model field)."""
    from importlib import metadata

    from mujoco.mjx import warp as mjx_warp

    if not mjx_warp.WARP_INSTALLED:
        return "warp-lang is not installed"
    try:
        versions = {name: metadata.version(name) for name in ("mujoco", "mujoco-mjx")}
    except metadata.PackageNotFoundError:                  # a source build: nothing to compare
        return None
    if len({".".join(v.split(".")[:2]) for v in versions.values()}) > 1:
        return (f"mujoco {versions['mujoco']} and mujoco-mjx {versions['mujoco-mjx']} "
                f"(install one release of both)")
    return None


def available_impls() -> tuple[str, ...]:
    """The MJX implementations this process can run: ``"jax"``, and ``"warp"`` where
    :func:`warp_unavailable` finds no reason against it."""
    return IMPLS if warp_unavailable() is None else IMPLS[:1]


def default_impl() -> str:
    """The implementation ``impl=None`` picks: ``"warp"`` where warp-lang is installed, else ``"jax"``."""
    return available_impls()[-1]


def default_batch_size(n: int, impl: str = "jax") -> int:
    """Trials per vmapped call for ``n`` trials: the next power of two >= n (few distinct compiles),
    capped on an accelerator at 4,096 for ``impl="jax"`` (fits a 80 GB GPU with room) and 16,384
    for ``"warp"`` (an H100 ran 16,384 default-scene trials 15% faster as one batch than as two of
    8,192), and on a CPU at 8 for ``"jax"`` and 32 for ``"warp"``.

    The CPU cap of ``"jax"`` is a workaround: on a 2-core CPU (jax 0.10.2), batches of 16 and 32
    trials of the default scene hung in XLA's CPU runtime after compiling (4 of 4 runs: 0% CPU,
    the main thread waiting for the result, every XLA worker idle; neither
    ``--xla_cpu_multi_thread_eigen=false`` nor ``jax_cpu_enable_async_dispatch=False`` helped),
    while batches of 8 finished (3 of 3); a batch of 16 hung again after the batch became one scan
    of vmapped steps. MuJoCo Warp on the same CPU ran a batch of 32 (in 49 s,
    compilation included, against 115 s for four batches of 8). The C engine is the CPU path.
    """
    on_cpu = jax.default_backend() == "cpu"
    cap = (32 if on_cpu else 16384) if impl == "warp" else (8 if on_cpu else 4096)
    return int(min(cap, 1 << max(0, int(np.ceil(np.log2(max(n, 1)))))))


def _overflow(d):
    """(B,) MuJoCo Warp's overflow bits of a batch of states (0 for the JAX implementation)."""
    return d._impl.overflow if is_warp(d) else jnp.zeros(d.qpos.shape[0], jnp.int32)


def _scaled_models(m, scale, obj_body):
    """The batch's models (per-trial friction, object mass and inertia, leading axis B) and the
    ``in_axes`` that vmap them over those three fields only."""
    def batched(x):
        return jnp.broadcast_to(x, (len(scale),) + x.shape)

    friction = batched(m.geom_friction).at[:, :, 0].multiply(scale[:, :1])
    mass = batched(m.body_mass).at[:, obj_body].multiply(scale[:, 1:2])
    inertia = batched(m.body_inertia).at[:, obj_body].multiply(scale[:, 1:2, None])
    models = m.replace(geom_friction=friction, body_mass=mass, body_inertia=inertia)
    axes = jax.tree_util.tree_map(lambda _: None, m).replace(geom_friction=0, body_mass=0, body_inertia=0)
    return models, axes


def _make_rollout(layout: TrialLayout, schedule: Schedule, rules, geometry, efc_layout):
    """jit of the batched trial for one model / schedule; the mjx model and data are arguments.

    The scan runs over the steps of the trial with the whole batch in its carry: before each step
    the fields of :meth:`~mjxgrasp.trials.mjx_steps.BatchSteps.before` (wrist targets, gripper
    controls), one batched ``mjx.step``, then the observation and the rules' update
    (:meth:`~mjxgrasp.trials.mjx_steps.BatchSteps.after`), all batched. The trials at the batch
    indices ``record`` (R,) are recorded as they run: the scan's output is their snapshot at
    every step (R = 0: none).
    """
    from mujoco import mjx

    steps = BatchSteps(layout, schedule, rules, efc_layout)
    if layout.suction:
        arrays, geom_object = geometry
        geometry = (jax.tree_util.tree_map(jnp.asarray, arrays), jnp.asarray(geom_object), False)
    else:
        geometry = None

    def rollout(m, d0, position, rotation, scale, lift_dir, record):
        _TRACES[0] += 1
        b = len(position)
        models, axes = _scaled_models(m, scale, steps.obj_body)
        step = jax.vmap(mjx.step, in_axes=(axes, 0))
        max_pull = steps.max_pull(scale)
        d = jax.vmap(lambda _: d0)(jnp.arange(b))
        d = jax.vmap(mjx.forward, in_axes=(axes, 0))(models, d.replace(**steps.start(d, position, rotation)))
        state, start, held_q = steps.first_state(d)

        def body(carry, k):
            d, state, overflow = carry
            d = step(models, d.replace(**steps.before(d, state, k, position, rotation, max_pull, held_q)))
            after = steps.after(d, state, k, geometry)
            return (d, after, overflow | _overflow(d)), steps.snapshot(d, state, after, record)

        carry = (d, state, jnp.zeros(b, jnp.int32))
        (d, state, overflow), snapshots = jax.lax.scan(body, carry, jnp.arange(schedule.n_steps, dtype=jnp.int32))
        return state, steps.risen(d, state, start, lift_dir), overflow, snapshots

    return jax.jit(full_precision(rollout))


def _warp_data_sizes(model, batch_size: int) -> dict:
    """MuJoCo Warp's contact and constraint capacities for a batch: :data:`MJX_MAX_CONTACTS`
    contacts per trial on average (one list for the batch), and per trial the constraint rows of
    that many contacts of the model's largest condim (elliptic cones) plus its equality and joint rows."""
    condim = int(np.max(model.geom_condim)) if model.ngeom else 1
    njmax = MJX_MAX_CONTACTS * condim + 6 * model.neq + model.njnt
    return {"naconmax": batch_size * MJX_MAX_CONTACTS, "njmax": int(njmax)}


#: A batch's device memory is estimated as this many copies of its trials' ``mjx.Data`` (the scan's
#: carry, the step's input and output, the solver's temporaries); a batch whose estimate exceeds
#: the device's memory is refused before anything is allocated (:func:`_check_batch_memory`).
BATCH_MEMORY_FACTOR = 4


def _data_bytes(d) -> int:
    return int(sum(x.nbytes for x in jax.tree_util.tree_leaves(d) if hasattr(x, "nbytes")))


def _check_batch_memory(engine: "_Engine", batch_size: int) -> None:
    """Refuse a ``batch_size`` whose trials cannot fit the device (:data:`BATCH_MEMORY_FACTOR`),
    before any allocation: the bytes of a trial's data, measured on the unbatched data (MuJoCo
    Warp's grows with the batch's contact list: measured at two sizes and extrapolated)."""
    per_trial, shared = engine.trial_bytes
    need = BATCH_MEMORY_FACTOR * (shared + per_trial * batch_size)
    have, where = device_memory()
    if need > have:
        fits = max(1, int((have / BATCH_MEMORY_FACTOR - shared) // per_trial))
        fail("batch_size", f"a batch that fits the {have / 1e9:.1f} GB of {where}: at most about {fits:,} trials "
             f"({engine.impl}, about {BATCH_MEMORY_FACTOR * per_trial / 1e3:.0f} kB a trial)",
             f"{batch_size:,} (about {need / 1e9:,.0f} GB)")


class _Engine:
    """The trial model on the device, its compiled rollout and its initial data per batch size."""

    def __init__(self, scene: Scene, gripper, config: TrialConfig, object_index, impl: str):
        import mujoco
        from mujoco import mjx

        if impl == "warp":
            _configure_warp()
        model, names = prepared_model(scene, gripper, config)
        model.opt.solver = getattr(mujoco.mjtSolver, SOLVERS[impl])    # module docstring: "Solver"
        model.opt.ls_iterations = LS_ITERATIONS
        if not _sleeps(impl):
            model.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self.model, self.impl = model, impl
        m = mjx.put_model(model, impl=impl)
        self._data = {}                                        # batch size (0: any) -> initial data
        if impl == "warp":                                     # overflows are read from the data and warned about
            m = m.replace(opt=m.opt.replace(_impl=m.opt._impl.replace(warn_overflow=0,
                                                                        graph_conditional=_solver_loop_conditional())))
            efc_layout = None
        else:
            self._data[0] = mjx.make_data(m)
            contact = self._data[0]._impl.contact
            efc_layout = (np.asarray(contact.efc_address), np.asarray(contact.dim))
        self.m = m
        self.layout = TrialLayout(model, names, len(scene.objects))
        geometry = scene.geometry
        self.schedule = Schedule.of(config, len(scene.objects), object_index)
        self.rules = gripper_rules(gripper)
        self.rollout = _make_rollout(self.layout, self.schedule, self.rules, (geometry.arrays, geometry.geom_object),
                                     efc_layout)

    @cached_property
    def trial_bytes(self) -> tuple[int, int]:
        """(bytes per trial, bytes shared by the batch) of the initial data (:func:`_check_batch_memory`),
        measured once per engine."""
        from mujoco import mjx

        if self.impl != "warp":
            return _data_bytes(self._data[0]), 0
        one, two = (_data_bytes(mjx.make_data(self.model, impl="warp", **_warp_data_sizes(self.model, b)))
                    for b in (1, 2))
        return two - one, 2 * one - two

    def data(self, batch_size: int):
        """The unbatched initial ``mjx.Data`` (Warp's is sized for ``batch_size`` trials)."""
        from mujoco import mjx

        if self.impl != "warp":
            return self._data[0]
        if batch_size not in self._data:
            self._data[batch_size] = mjx.make_data(self.model, impl="warp", **_warp_data_sizes(self.model, batch_size))
        return self._data[batch_size]


@lru_cache(maxsize=8)
def _engine(mjcf: str, gripper, config: TrialConfig, object_index, impl: str, _scene_ref) -> _Engine:
    return _Engine(_scene_ref[0], gripper, config, object_index, impl)


class _Ref(tuple):
    """A tuple holding the scene that compares equal for any scene (the cache key is its MJCF)."""

    def __eq__(self, other):
        return isinstance(other, _Ref)

    def __hash__(self):
        return 0


def _check_impl(impl) -> str:
    if impl is None:
        return default_impl()
    if impl not in IMPLS:
        fail("impl", f"None or one of {IMPLS}", repr(impl))
    if impl not in available_impls():
        fail("impl", '"jax", or "warp" where MuJoCo Warp can run', f'"warp" with {warp_unavailable()}')
    return impl


def run_trials_mjx(scene: Scene, grasps: GraspSet, gripper, config: TrialConfig | None = None, *,
                   object_index: int | None = None, scales=None, batch_size: int | None = None,
                   impl: str | None = None, record=None) -> Outcomes:
    """Run one trial per valid grasp on MJX (a ``lax.scan`` over the steps of a batch) and label it, jaw or cup.

    Same trial, labels and metrics as :func:`mjxgrasp.trials.mujoco_engine.run_trials` (see the
    module docstring for what differs).

    Args:
      scene: the scene.
      grasps: N grasps in the world frame; invalid rows get ``invalid: no contact`` without simulation.
      gripper: a :class:`mjxgrasp.ParallelJaw` or :class:`mjxgrasp.SuctionCup`.
      config: the trial; default as :func:`~mjxgrasp.trials.mujoco_engine.run_trials`.
      object_index: the object to grasp; default: the one the gripper touches (C engine's rule).
      scales: optional (N, 3) per-trial factors on friction, object mass and vacuum.
      batch_size: trials per vmapped call (the last chunk is padded; :func:`default_batch_size`
        by default). Bounds device memory: a chunk holds ``batch_size`` MJX states. The
        compiled rollout is reused for every chunk and every later call with the same scene,
        gripper, config, object_index, impl and batch size.
      impl: MJX implementation, "jax" or "warp"; None: :func:`default_impl` (module docstring).
      record: optional distinct valid rows whose trials are recorded step by step as they run
        (:mod:`mjxgrasp.trials.trace`), into ``Outcomes.traces``; every chunk's program records
        as many trials as asked (one compile per batch size and number recorded).

    Returns:
      :class:`~mjxgrasp.outcomes.Outcomes` of N trials.
    """
    config, scales = checked_inputs(scene, grasps, gripper, config, object_index, scales)
    recorded = check_record(record, grasps)
    n = len(grasps)
    impl = _check_impl(impl)
    check_batch_size(batch_size)
    if config.fix_neighbours:
        return run_by_target(run_trials_mjx, scene, grasps, gripper, config, object_index=object_index, scales=scales,
                             record=None if record is None else recorded, batch_size=batch_size, impl=impl)
    out = unsimulated(scene, n, object_index)
    rows = np.flatnonzero(grasps.valid)
    if len(rows) == 0:
        return Outcomes(**out, engine=f"mjx-{impl}")
    oi = None if object_index is None else int(object_index)
    engine = _engine(scene.to_mjcf(), gripper, config, oi, impl, _Ref((scene,)))
    bs = int(batch_size or default_batch_size(len(rows), impl))
    _check_batch_memory(engine, bs)
    d0 = engine.data(bs)
    inputs = (np.asarray(grasps.position[rows], np.float32), np.asarray(grasps.rotation[rows], np.float32),
              np.asarray(scales[rows], np.float32), lift_directions(config, grasps.rotation[rows]).astype(np.float32))
    recorded_at = np.searchsorted(rows, recorded)                   # positions among the valid trials
    parts, steps = [], {}
    with progress(len(rows), "trials") as bar:
        for start in range(0, len(rows), bs):
            chunk = [a[start:start + bs] for a in inputs]
            k = len(chunk[0])
            chunk = padded(chunk, bs)
            mine = (recorded_at >= start) & (recorded_at < start + k)
            slots = np.where(mine, recorded_at - start, 0).astype(np.int32)            # others: unused slots
            state, risen, overflow, snapshots = jax.device_get(
                engine.rollout(engine.m, d0, *(jnp.asarray(a) for a in chunk), jnp.asarray(slots)))
            parts.append((state, risen, overflow, k))
            steps.update({int(recorded[r]): _trace_steps(snapshots, r) for r in np.flatnonzero(mine)})
            bar.update(k)
    state, risen, overflow = joined(parts)
    full_lists = int(np.count_nonzero(state.most_contacts >= MJX_MAX_CONTACTS))
    if impl == "jax" and full_lists:
        warnings.warn(f"{full_lists} MJX trials filled the contact list ({MJX_MAX_CONTACTS} contacts, "
                      "trials.model.MJX_MAX_CONTACTS): contacts beyond it were dropped", stacklevel=2)
    warn_dropped(overflow)
    fields = outcome_fields(engine.schedule, engine.rules, state, risen)
    for key, value in fields.items():
        out[key][rows] = value
    return with_traces(Outcomes(**out, engine=f"mjx-{impl}"), steps, config, engine.layout.gripper_body)


def padded(chunk: list, size: int) -> list:
    """A chunk's input arrays (leading axis k <= ``size``) padded to the static batch ``size`` by
    repeating their first row (the padding's results are dropped)."""
    return [np.concatenate([a, np.repeat(a[:1], size - len(a), 0)]) for a in chunk]


def joined(parts: list) -> tuple:
    """(rules' state, risen, overflow) of all the trials of ``parts``: per chunk (state, risen,
    overflow, k) on the host, of which the first k rows are trials and the rest padding."""
    states = [TrialState(*(np.asarray(v)[:k] for v in state)) for state, _, _, k in parts]
    return (TrialState(*(np.concatenate(v) for v in zip(*states))),
            np.concatenate([np.asarray(r)[:k] for _, r, _, k in parts]),
            np.concatenate([np.asarray(o)[:k] for _, _, o, k in parts]))


def _trace_steps(snapshots, r: int) -> TraceSteps:
    """The :class:`~mjxgrasp.trials.trace.TraceSteps` of slot ``r`` of a rollout's snapshots
    (host arrays, leading axes steps and slots): the steps it was live, the contacts it kept."""
    live, obj, tcp, gripper, objects, count, pos, force, qpos, sealed, gap = (np.asarray(a)[:, r] for a in snapshots)
    n = int(np.count_nonzero(live))                   # live from the start until its result was decided
    used = np.arange(pos.shape[1])[None, :] < count[:n, None]
    return TraceSteps(obj[:n], tcp[:n], gripper[:n], objects[:n], count[:n], pos[:n][used], force[:n][used],
                      qpos[:n], sealed[:n], gap[:n])

