"""Where a job's units run: this process over every local JAX device, or a Ray cluster.

An executor maps :func:`work` over units and yields each :class:`UnitOutput` as it completes (in
any order); the job (:mod:`mjxgrasp.jobs.run`) commits each to the dataset folder at once, so the
folder's writing overlaps the next units' work and a kill loses only units in flight.

- :class:`LocalExecutor`: one worker thread per local JAX device (every GPU of a machine; CPU
  devices with ``XLA_FLAGS=--xla_force_host_platform_device_count=N``), each running its units with
  that device as JAX's default (rendering, candidate kernels, MJX rollouts); one device: in order.
- :class:`RayExecutor` (``pip install mjxgrasp[ray]``): one Ray task per unit, with a GPU where the
  cluster has them, retried on worker failure (``max_retries``); the driver writes the folder, the
  workers write their recordings to it (a shared directory on a multi-node cluster).
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from .._checks import int_at_least
from ..workers import FORK_GUARD
from .config import JobConfig
from .units import Unit

__all__ = ["EXECUTORS", "LocalExecutor", "RayExecutor", "UnitOutput", "make_executor", "work"]

@dataclass
class UnitOutput:
    """What one unit gives the job: its rows (pyarrow Table), its scene's MJCF, whether it was
    recorded, seconds in all and per stage (scene, candidates, rollouts, recording), the device it
    ran on; or ``error`` (the unit failed; nothing else set)."""

    unit: Unit
    table: object = None
    mjcf: str | None = None
    recorded: bool = False
    seconds: float = 0.0
    device: str = ""
    engine: str | None = None
    stages: dict | None = None
    error: str | None = None


_UNIT_ERRORS = (ValueError, OSError, RuntimeError)      # a scene, source or trial that cannot be built


def _failed(unit: Unit, e: Exception, device: str) -> UnitOutput:
    return UnitOutput(unit, error=f"{type(e).__name__}: {e}", device=device)


def prepare(unit: Unit, config: JobConfig, device: str = "", structure: bool = False):
    """:func:`mjxgrasp.jobs.units.prepare_unit` (with its ``structure``), or the unit's failure as a :class:`UnitOutput`."""
    from .units import prepare_unit

    try:
        return prepare_unit(unit, config, structure=structure)
    except _UNIT_ERRORS as e:
        return _failed(unit, e, device)


def finish(prepared, config: JobConfig, out: Path, backend: str | None, workers: int | None,
           device: str = "") -> UnitOutput:
    """Label a prepared unit, record it where the config asks, and make its :class:`UnitOutput`."""
    from .recordings import TRIALS
    from .units import label_unit

    if isinstance(prepared, UnitOutput):                    # it failed while being prepared
        return prepared
    recorded = prepared.unit.index < config.recordings
    try:
        result = label_unit(prepared, config, backend=backend, workers=workers, record=TRIALS if recorded else 0)
    except _UNIT_ERRORS as e:
        return _failed(prepared.unit, e, device)
    return _output(result, config, out, device)


def finish_together(prepared: list, config: JobConfig, out: Path, device: str = "") -> list[UnitOutput]:
    """:func:`finish` for several prepared units at once, in their order: those of one gripper and
    scene structure share the world engine's batches (:func:`mjxgrasp.jobs.units.label_units`); a
    unit that failed while being prepared stays failed, one to record runs alone (MJX), and an error
    of a shared batch fails each of its units."""
    from .units import label_units

    def together(p) -> bool:
        return not isinstance(p, UnitOutput) and p.unit.index >= config.recordings

    shared = [p for p in prepared if together(p)]
    outputs = {p.unit.index: finish(p, config, out, "mjx", None, device) for p in prepared if not together(p)}
    try:
        results = label_units(shared, config)
    except _UNIT_ERRORS as e:
        outputs.update({p.unit.index: _failed(p.unit, e, device) for p in shared})
    else:
        outputs.update({r.unit.index: _output(r, config, out, device) for r in results})
    return [outputs[p.unit.index] for p in prepared]


def _output(result, config: JobConfig, out: Path, device: str) -> UnitOutput:
    """A labelled unit's :class:`UnitOutput`: its rows and scene, recorded where the config asks."""
    from .recordings import record_unit
    from .shards import unit_table

    unit = result.unit
    recorded = unit.index < config.recordings
    t_record = time.perf_counter()
    with FORK_GUARD.section():                                  # another device's runner may fork a pool
        if recorded:
            (out / "recordings").mkdir(exist_ok=True)
            record_unit(out / "recordings" / f"{unit.id}.rrd", result, config.noise)
        table, mjcf = unit_table(result), result.scene.to_mjcf()
    stages = {**result.stages, "recording": time.perf_counter() - t_record}
    return UnitOutput(unit, table, mjcf, recorded, sum(stages.values()), device,
                      result.outcomes.engine if result.outcomes is not None else None, stages)


def work(unit: Unit, config: JobConfig, out: Path, backend: str | None, workers: int | None,
         device: str = "") -> UnitOutput:
    """One unit from start to end (:func:`prepare` then :func:`finish`); ``device``: the JAX device it
    runs on, for the manifest (default: JAX's first)."""
    import jax

    from ..caches import enable_compile_cache

    enable_compile_cache()                                  # a Ray worker's process
    device = device or str(jax.devices()[0])
    return finish(prepare(unit, config, device), config, out, backend, workers, device)


class LocalExecutor:
    """Units over the local JAX devices (module docstring). Per device a pipeline of two threads:
    one prepares the next unit (scene, render, candidate kernels) while the other runs the current
    one's rollouts, so host work overlaps the device's; the job writes each result meanwhile. The
    preparing runs inside :data:`mjxgrasp.workers.FORK_GUARD` sections: the C engine's pools are
    forked between them (a fork during a BLAS call of the other thread can deadlock it)."""

    def __init__(self, devices=None, scenes_per_batch: int = 1):
        import jax

        self.devices = list(jax.local_devices() if devices is None else devices)
        self.scenes_per_batch = int_at_least("scenes_per_batch", scenes_per_batch, 1)

    def map(self, units, config: JobConfig, out: Path, backend, workers):
        import jax

        todo: queue.Queue = queue.Queue()
        for unit in units:
            todo.put(unit)
        done: queue.Queue = queue.Queue()

        def guarded(fn):
            def run(*args):
                try:
                    fn(*args)
                except BaseException as e:                          # surfaces in the job, not lost in a thread
                    done.put(e)
            return run

        @guarded
        def preparer(device, ready):
            with jax.default_device(device):
                while True:
                    try:
                        unit = todo.get_nowait()
                    except queue.Empty:
                        ready.put(None)
                        return
                    with FORK_GUARD.section():                    # no fork of a C-engine pool meanwhile
                        prepared = prepare(unit, config, str(device), structure=self.scenes_per_batch > 1
                                           and unit.index >= config.recordings)   # labelled with others
                    ready.put(prepared)

        @guarded
        def runner(device, ready):
            with jax.default_device(device):
                for batch in _batches(ready, self.scenes_per_batch):
                    outputs = (finish_together(batch, config, out, str(device)) if self.scenes_per_batch > 1
                               else [finish(batch[0], config, out, backend, workers, str(device))])
                    for output in outputs:
                        done.put(output)

        for device in self.devices:
            ready: queue.Queue = queue.Queue(maxsize=self.scenes_per_batch)   # a batch of units prepared ahead
            for role, target in (("prepare", preparer), ("run", runner)):
                threading.Thread(target=target, args=(device, ready), name=f"mjxgrasp-{role}-{device}",
                                 daemon=True).start()
        for _ in range(len(units)):
            item = done.get()
            if isinstance(item, BaseException):
                raise item
            yield item


def _batches(ready: queue.Queue, size: int):
    """Lists of up to ``size`` prepared units from ``ready``, until its closing None."""
    batch = []
    while (item := ready.get()) is not None:
        batch.append(item)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch


class RayExecutor:
    """One Ray task per unit (module docstring). ``address``: a running cluster's (default: the
    ``RAY_ADDRESS`` environment variable, else a local Ray instance on this machine); ``task``:
    what a task runs, :func:`work`'s signature (a wrapper for fault injection)."""

    def __init__(self, address: str | None = None, max_retries: int = 3, task=None):
        try:
            import ray
        except ImportError as e:
            raise ImportError("the ray executor needs ray: pip install mjxgrasp[ray]") from e
        self.ray, self.max_retries, self.task = ray, max_retries, task or work
        if not ray.is_initialized():
            ray.init(address=address, include_dashboard=False, log_to_driver=False)

    def map(self, units, config: JobConfig, out: Path, backend, workers):
        ray = self.ray
        gpus = 1 if ray.cluster_resources().get("GPU", 0) >= 1 else 0
        task = ray.remote(num_gpus=gpus, max_retries=self.max_retries, retry_exceptions=False)(self.task)
        pending = [task.remote(unit, config, out, backend, workers if workers is not None else 1) for unit in units]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])


#: Executor names of ``mjxgrasp label --executor``.
EXECUTORS = ("local", "ray")


def make_executor(name: str, **options):
    """The executor called ``name`` (:data:`EXECUTORS`)."""
    if name == "local":
        return LocalExecutor(**options)
    if name == "ray":
        return RayExecutor(**options)
    from .._checks import fail

    fail("executor", f"one of {EXECUTORS}", repr(name))
