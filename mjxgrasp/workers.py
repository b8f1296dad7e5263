"""Worker processes that end with the process that started them.

:func:`process_pool` gives a ``ProcessPoolExecutor`` (forked where the platform can, so that
workers need no ``__main__`` guard in the caller's script) whose workers end within about a second
when their parent ends, however it ends: a ``SIGKILL`` of the parent gives its pool no chance to
shut down, and without this its workers were re-parented to init and ran their blocks on for
minutes. Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, the kernel's own notice; every POSIX system
(macOS included): a daemon thread in each worker that checks once a second whether the worker
has been re-parented. (Windows is not a supported platform: there the check is skipped.)

Forking while another thread of this process is inside a BLAS call can deadlock that call:
OpenBLAS stops its thread pool at a fork, under the running call's feet (a labelling job hung
this way in ``numpy.matmul`` while its other thread started a pool). :data:`FORK_GUARD` keeps them
apart: :func:`process_pool` forks inside ``FORK_GUARD.forking()``, which waits until no thread is
inside a ``FORK_GUARD.section()``; threads that do host work beside a thread that may start pools
(:mod:`mjxgrasp.jobs.executors`) run it inside sections, which wait while a fork is under way.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

__all__ = ["FORK_GUARD", "ForkGuard", "default_workers", "die_with_parent", "process_pool"]

#: Seconds between a worker's checks that its parent is alive.
PARENT_CHECK_INTERVAL = 1.0
_PR_SET_PDEATHSIG = 1            # linux/prctl.h


class ForkGuard:
    """Forks exclude sections, sections exclude forks; sections run side by side (module docstring)."""

    def __init__(self):
        self._cond = threading.Condition()
        self._inside = 0
        self._forking = False

    @contextmanager
    def section(self):
        """Host work that must not see a fork of this process (BLAS calls)."""
        with self._cond:
            self._cond.wait_for(lambda: not self._forking)
            self._inside += 1
        try:
            yield
        finally:
            with self._cond:
                self._inside -= 1
                self._cond.notify_all()

    @contextmanager
    def forking(self):
        """Forking this process: waits until no section runs."""
        with self._cond:
            self._cond.wait_for(lambda: not self._forking and self._inside == 0)
            self._forking = True
        try:
            yield
        finally:
            with self._cond:
                self._forking = False
                self._cond.notify_all()


#: The process's guard (module docstring).
FORK_GUARD = ForkGuard()


def default_workers() -> int:
    """Every core this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def die_with_parent(parent: int) -> None:
    """End this process when ``parent`` (its parent's pid when it started) ends (module docstring)."""
    if os.name != "posix":
        return
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):
            pass                                     # the thread below still watches
    if os.getppid() != parent:                       # the parent ended before the notice was set
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(PARENT_CHECK_INTERVAL)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="mjxgrasp-parent-watch", daemon=True).start()


def _start_worker(parent: int, initializer, initargs) -> None:
    die_with_parent(parent)
    if initializer is not None:
        initializer(*initargs)


def process_pool(workers: int, initializer=None, initargs: tuple = ()) -> ProcessPoolExecutor:
    """A pool of ``workers`` started processes that die with this one, each running
    ``initializer(*initargs)`` first. Forked where the platform can: the workers must then run no
    JAX (JAX's warning about forking a multithreaded process is silenced, since they do not)."""
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_start_worker,
                               initargs=(os.getpid(), initializer, initargs))
    with FORK_GUARD.forking(), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*fork.*", category=RuntimeWarning)
        for _ in range(workers):                   # start the workers now, inside the filter and the guard
            pool.submit(int)
    return pool
