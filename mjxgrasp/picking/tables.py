"""The picking evaluation's tables: top-1 / top-3 success with 95% Wilson intervals, processing time,
and the papers' numbers beside ours; Markdown and CSV.

The papers' numbers (:func:`paper_numbers`): the food-handling paper (seed 002) on a real robot,
100 picking cycles per setting, an RTX 3090: its method 94% top-1 at ~280 ms (top-3 97-98%,
Sect. 5); without ray casting 77% top-1 at ~170 ms; without pruning 97% top-3 (Table 2); c = 0.7
83% top-1 (Table 3; the page of the seed text does not give Table 3's other cells). The template
paper (seed 001): 87% of 95 grasps on 38 unseen objects with a PR2, beside a template ranker.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from ..datasets.agreement import wilson
from ..files import write_text
from .config import PAPER_SETTINGS, MethodSpec
from .protocol import Cycle

__all__ = ["Row", "rows", "markdown", "write_csv", "paper_numbers", "category_rates"]


@dataclass(frozen=True)
class Row:
    """One method's results: ``top1`` / ``top3`` successes of ``cycles``, their Wilson intervals,
    processing time (ms: median, 25th and 75th percentile; NaN without image processing) and
    the papers' numbers (``paper``: text, empty where the papers have none)."""

    method: str
    cycles: int
    top1: int
    top3: int
    top1_interval: tuple
    top3_interval: tuple
    ms_median: float
    ms_p25: float
    ms_p75: float
    paper: str


def paper_numbers(spec: MethodSpec) -> str:
    """The papers' reported numbers for a row like ``spec`` (module docstring), as text."""
    if spec.kind == "ranker" and "templat" in spec.name.lower():
        return "87% of 95 (seed 001, PR2)"
    if spec.kind != "suction":
        return ""
    s, p = spec.heuristic, PAPER_SETTINGS
    same = {k: getattr(s, k) == getattr(p, k) for k in ("A", "c", "T", "ray_check", "prune")}
    if all(same.values()):
        return "top-1 94%, top-3 97-98%, ~280 ms"
    differs = [k for k, v in same.items() if not v]
    if differs == ["ray_check"]:
        return "top-1 77%, ~170 ms"
    if differs == ["prune"]:
        return "top-3 97%"
    if differs == ["c"] and abs(s.c - 0.7) < 1e-9:
        return "top-1 83%"
    return ""


def rows(cycles: list[Cycle], specs, attempts: int) -> list[Row]:
    """One :class:`Row` per method spec, in order, from its cycles."""
    out = []
    for spec in specs:
        mine = [c for c in cycles if c.method == spec.name]
        n = len(mine)
        top1 = sum(c.success_at == 1 for c in mine)
        top3 = sum(1 <= c.success_at <= min(3, attempts) for c in mine)
        ms = np.array([c.seconds for c in mine], float) * 1e3
        ms = ms[np.isfinite(ms)]
        q = np.percentile(ms, [50, 25, 75]) if len(ms) else np.full(3, np.nan)
        out.append(Row(spec.name, n, top1, top3, wilson(top1, n), wilson(top3, n), *map(float, q), paper_numbers(spec)))
    return out


def _rate(k: int, n: int, interval) -> str:
    if n == 0:
        return "-"
    return f"{100 * k / n:.1f}% [{100 * interval[0]:.1f}, {100 * interval[1]:.1f}]"


def _ms(row: Row) -> str:
    if not np.isfinite(row.ms_median):
        return "-"
    return f"{row.ms_median:.1f} ({row.ms_p25:.1f}-{row.ms_p75:.1f})"


HEADERS = ["method", "cycles", "top-1 [95% CI]", "top-3 [95% CI]", "ms per cycle: median (IQR)", "paper"]


def markdown(table: list[Row], device: str | None = None) -> str:
    """The rows as a Markdown table; ``device``: named in the time column's header."""
    from ..report import markdown_table

    headers = HEADERS[:4] + [HEADERS[4] + (f", {device}" if device else "")] + HEADERS[5:]
    return markdown_table(headers, [[r.method, f"{r.cycles:,}", _rate(r.top1, r.cycles, r.top1_interval),
                                 _rate(r.top3, r.cycles, r.top3_interval), _ms(r), r.paper or "-"] for r in table])


def write_csv(path, table: list[Row]) -> None:
    """The rows as CSV: counts, rates and interval bounds as fractions, milliseconds."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["method", "cycles", "top1", "top1_rate", "top1_low", "top1_high", "top3", "top3_rate", "top3_low",
                "top3_high", "ms_median", "ms_p25", "ms_p75", "paper"])
    for r in table:
        w.writerow([r.method, r.cycles, r.top1, r.top1 / max(r.cycles, 1), *r.top1_interval, r.top3,
                    r.top3 / max(r.cycles, 1), *r.top3_interval, r.ms_median, r.ms_p25, r.ms_p75, r.paper])
    write_text(path, buf.getvalue())


def category_rates(cycles: list[Cycle], names) -> dict[str, dict[str, tuple[int, int]]]:
    """``{method: {category: (top-1 successes, cycles)}}`` for the methods ``names``: each cycle
    counted under the name of the object its first attempt acted on ("nothing" where it touched
    none or the method proposed nothing)."""
    out = {name: {} for name in names}
    for c in cycles:
        first = c.attempts[0] if c.attempts else None
        cat = first.name if first is not None and first.object >= 0 else "nothing"
        k, n = out[c.method].get(cat, (0, 0))
        out[c.method][cat] = (k + (c.success_at == 1), n + 1)
    return out
