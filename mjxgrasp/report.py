"""Plain-text tables for the command line."""

from __future__ import annotations

import numpy as np

from .grasps import GraspSet

__all__ = ["count_line", "grasp_table", "markdown_table", "outcome_table", "table"]


def table(headers: list[str], rows: list[list]) -> str:
    """Right-aligned monospace table."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def markdown_table(headers: list[str], rows: list[list]) -> str:
    """A GitHub-flavoured Markdown table (``|`` in cells escaped)."""
    def line(cells):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    return "\n".join([line(headers), line(["---"] * len(headers))] + [line(r) for r in rows])


def grasp_table(grasps: GraspSet, segmentation: np.ndarray | None = None, max_rows: int = 20) -> str:
    """Ranked grasps: score, position (mm), approach, pixel and, with a segmentation, the object id."""
    g = grasps.compact()
    headers = ["rank", "score", "x mm", "y mm", "z mm", "approach", "u", "v"]
    if segmentation is not None:
        headers.append("object")
    rows = []
    for i in range(min(len(g), max_rows)):
        u, v = (int(round(x)) for x in g.uv[i])
        row = [i, f"{g.score[i]:.4f}", *(f"{1000 * x:.1f}" for x in g.position[i]),
               "(" + ", ".join(f"{a:+.2f}" for a in g.approach[i]) + ")", u, v]
        if segmentation is not None:
            row.append(int(segmentation[v, u]))
        rows.append(row)
    return table(headers, rows) + f"\n{g.n_valid} grasps ({grasps.frame} frame)"


def outcome_table(grasps: GraspSet, outcomes, max_rows: int = 20) -> str:
    """Grasps with their trial outcomes, in the order given: label, the trial's object ("-" for
    none), time held (s), slip (mm), peak force (N) and, with robustness copies, the fraction of
    copies held."""
    headers = ["row", "score", "x mm", "y mm", "z mm", "label", "object", "held s", "slip mm", "peak N"]
    robust = outcomes.robustness is not None
    if robust:
        headers.append("robust")
    rows = []
    names = outcomes.names
    for i in np.flatnonzero(grasps.valid)[:max_rows]:
        obj = int(outcomes.object[i])
        row = [i, f"{grasps.score[i]:.4f}", *(f"{1000 * x:.1f}" for x in grasps.position[i]), names[i],
               obj if obj >= 0 else "-", f"{outcomes.time_held[i]:.2f}", f"{1000 * outcomes.slip[i]:.1f}", f"{outcomes.peak_force[i]:.1f}"]
        if robust:
            row.append(f"{outcomes.robustness[i]:.2f}")
        rows.append(row)
    return table(headers, rows) + "\n" + count_line(outcomes)


def count_line(outcomes) -> str:
    """``"n trials: a held, b dropped, c invalid (reason: k, ...)"``."""
    from .outcomes import REASONS

    counts = outcomes.counts()
    codes, n = np.unique(outcomes.reason[outcomes.reason > 0], return_counts=True)
    reasons = sorted((REASONS[c], int(k)) for c, k in zip(codes, n))
    detail = f" ({', '.join(f'{r}: {k}' for r, k in reasons)})" if reasons else ""
    return f"{len(outcomes)} trials: " + ", ".join(f"{v} {k}" for k, v in counts.items()) + detail
