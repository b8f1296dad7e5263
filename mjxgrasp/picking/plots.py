"""The picking evaluation's figures (matplotlib, PNG): success against processing time per method,
and top-1 success per object category."""

from __future__ import annotations

import numpy as np

from ..datasets.agreement import wilson
from ..files import atomic_path
from ..review.plots import pyplot

__all__ = ["write_success_vs_time", "write_success_by_category"]


def _save(fig, path) -> None:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")


def write_success_vs_time(table, path, device: str) -> None:
    """Top-1 (filled) and top-3 (open) success with their 95% intervals against the median
    processing time per cycle (log axis; the interquartile range as horizontal bars), one colour per
    method; methods without image processing (random, oracle) drawn as horizontal lines."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    colours = plt.cm.tab20(np.linspace(0, 1, max(len(table), 2)))
    timed = [r.ms_median for r in table if np.isfinite(r.ms_median)]
    for r, colour in zip(table, colours):
        if not r.cycles:
            continue
        top1, top3 = r.top1 / r.cycles, r.top3 / r.cycles
        if not np.isfinite(r.ms_median):
            ax.axhline(100 * top1, color=colour, linestyle=":", label=f"{r.method} (top-1, no image processing)")
            continue
        xerr = [[r.ms_median - r.ms_p25], [r.ms_p75 - r.ms_median]]
        for rate, interval, face in ((top1, r.top1_interval, colour), (top3, r.top3_interval, "none")):
            yerr = np.maximum(0.0, [[100 * (rate - interval[0])], [100 * (interval[1] - rate)]])   # rounding
            ax.errorbar(r.ms_median, 100 * rate, xerr=xerr, yerr=yerr, fmt="o", color=colour, mfc=face, capsize=3,
                        label=r.method if face is colour else None)
    if timed:
        ax.set_xscale("log")
        ax.set_xlim(0.7 * min(r.ms_p25 for r in table if np.isfinite(r.ms_p25)),
                    1.4 * max(r.ms_p75 for r in table if np.isfinite(r.ms_p75)))
    ax.set(xlabel=f"processing time per cycle, ms (log; median, IQR; {device})", ylabel="success %",
           title="success (top-1 filled, top-3 open; 95% Wilson) vs processing time")
    ax.legend(fontsize=7, loc="lower right", ncol=2)
    _save(fig, path)
    plt.close(fig)


def write_success_by_category(rates: dict, path) -> None:
    """Grouped bars: each method's top-1 success per object category (the object of the cycle's
    first attempt), with 95% Wilson intervals."""
    plt = pyplot()
    methods = list(rates)
    categories = sorted({c for r in rates.values() for c in r})
    fig, ax = plt.subplots(figsize=(max(8, 0.9 * len(categories) * max(1, len(methods)) ** 0.5), 5))
    width = 0.8 / max(len(methods), 1)
    colours = plt.cm.tab20(np.linspace(0, 1, max(len(methods), 2)))
    x = np.arange(len(categories))
    for k, (method, colour) in enumerate(zip(methods, colours)):
        counts = [rates[method].get(c, (0, 0)) for c in categories]
        rate = np.array([s / n if n else np.nan for s, n in counts])
        intervals = np.array([wilson(s, n) for s, n in counts])
        err = np.maximum(0.0, np.stack([rate - intervals[:, 0], intervals[:, 1] - rate]))
        ax.bar(x + (k - (len(methods) - 1) / 2) * width, 100 * rate, width, yerr=100 * np.nan_to_num(err),
               color=colour, label=method, capsize=1.5)
    ax.set_xticks(x, categories, rotation=30, ha="right")
    ax.set(ylabel="top-1 success %", ylim=(0, 105), title="top-1 success per object category (first attempt's object)")
    ax.legend(fontsize=6, ncol=3, loc="lower left")
    _save(fig, path)
    plt.close(fig)
