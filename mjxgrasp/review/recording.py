"""A dataset's review recording: the overview plots and its first units' candidates, with a layout made for review.

:func:`write_review` writes one ``.rrd`` (through a temporary file): the overview tab (label mix per
source x gripper, held rate per object and per score bin, robustness; bar charts, their
categories and the PNGs of :func:`mjxgrasp.review.plots.write_plots`) and one tab per reviewed
unit: its scene and its candidates as arrows coloured by outcome with the legend, thicker for a
higher score, each labelled with its row (:func:`mjxgrasp.log.review.log_reviewed_candidates`).
The units' own recordings (``recordings/``, from the job) hold their trials step by step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["REVIEWED_UNITS", "row_text", "write_review"]

#: Units of a dataset that get their own tab (the first, in unit order).
REVIEWED_UNITS = 4


def row_text(table, i: int) -> str:
    """What a reviewer sees of row ``i`` when selecting its candidate."""
    r = {c: table.column(c)[i].as_py() for c in ("unit_id", "source", "gripper", "label", "reason", "score",
                                                 "robustness", "time_held", "object_name")}
    robust = "" if r["robustness"] is None else f", robustness {r['robustness']:.2f}"
    why = f" ({r['reason']})" if r["reason"] else ""
    return (f"row {i} ({r['unit_id']}, {r['source']}, {r['gripper']}): {r['label']}{why}, score {r['score']:.3g}"
            f"{robust}, held {r['time_held']:.2f} s, object {r['object_name'] or '-'}")


def write_review(dataset, path, *, units: int = REVIEWED_UNITS, against=None) -> dict:
    """Write ``dataset``'s review recording to ``path`` (module docstring); ``against``: another
    dataset of the same config (another engine's) to compare outcomes with; returns the plots'
    {name: (numbers, png path)}."""
    from .. import log
    from ..log.review import log_overview, log_reviewed_candidates, review_blueprint
    from .plots import outcome_name, write_plots

    plots = write_plots(dataset, against=against)
    table = dataset.table()
    unit_of_row = table.column("unit").to_numpy()
    reviewed = sorted(set(unit_of_row.tolist()))[:units]
    ids = [f"u{u:05d}" for u in reviewed]
    rr = log.common._rerun()
    numbers = {name: numbers for name, (numbers, _) in plots.items()}
    with log.saved_recording(Path(path), application_id="mjxgrasp-review", layout=review_blueprint(ids, numbers)) as rec:
        log_overview(rec, numbers)
        for name, (_, png) in plots.items():
            rec.log(f"overview/{name}/png", rr.EncodedImage(path=png), static=True)
        for u, uid in zip(reviewed, ids):
            rows = np.flatnonzero(unit_of_row == u)
            log.log_scene(rec, dataset.scene(int(rows[0])), entity=f"world/units/{uid}/scene")
            grasps = dataset.grasps(rows)
            outcome = [outcome_name(table.column("label")[int(i)].as_py(), table.column("reason")[int(i)].as_py())
                       for i in rows]
            log_reviewed_candidates(rec, f"world/units/{uid}/candidates", grasps.position, grasps.approach, outcome,
                                    grasps.score, [row_text(table, int(i)) for i in rows])
    return plots
