"""Helpers shared by the benchmarks (:mod:`mjxgrasp.bench.suction`, :mod:`mjxgrasp.bench.render`).

Needs only jax (no mujoco, no rerun), so every benchmark module can import it.
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time
from typing import Callable, NamedTuple, Sequence

import jax

__all__ = ["median_seconds", "timed_first_call", "device_name", "cpu_name", "cpu_label", "ratio_cell",
           "Column", "format_table"]


def median_seconds(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time (s) of ``repeats`` calls of ``fn`` (which must block until its work is done)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def timed_first_call(fn: Callable[[], object]) -> float:
    """Wall time (s) of one call of ``fn``: for a jitted function, compilation plus one run."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def device_name() -> str:
    """The kind of JAX's default device ("cpu", "NVIDIA H100 80GB HBM3", ...)."""
    d = jax.devices()[0]
    return str(getattr(d, "device_kind", "") or d.platform)


def cpu_name() -> str:
    """The CPU model ("model name" of /proc/cpuinfo where there is one), or "" if unknown."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or ""


def cpu_label() -> str:
    """The device cell of a CPU baseline row: "cpu (N cores)"."""
    return f"cpu ({os.cpu_count()} cores)"


def ratio_cell(ratio: float) -> str:
    """A speed ratio as "12.3x", or "-" when it is not finite."""
    return ("%.1fx" % ratio) if math.isfinite(ratio) else "-"


class Column(NamedTuple):
    """One column of :func:`format_table`: header, width, ``"<"`` or ``">"``, and the cell text of a row."""

    header: str
    width: int
    align: str
    cell: Callable[[dict], str]


def format_table(rows: Sequence[dict], columns: Sequence[Column]) -> str:
    """Rows as a fixed-width text table: a header line, a rule, one line per row.

    Cells are joined by one space; text wider than its column widens that line; trailing
    spaces are dropped (a last column of width 0 holds free text such as notes).
    """
    head = " ".join(f"{c.header:{c.align}{c.width}}" for c in columns).rstrip()
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(" ".join(f"{c.cell(r):{c.align}{c.width}}" for c in columns).rstrip())
    return "\n".join(lines)
