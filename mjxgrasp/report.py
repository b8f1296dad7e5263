"""Plain-text tables for the command line."""

from __future__ import annotations

import numpy as np

from .grasps import GraspSet

__all__ = ["table", "grasp_table"]


def table(headers: list[str], rows: list[list]) -> str:
    """Right-aligned monospace table."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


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
