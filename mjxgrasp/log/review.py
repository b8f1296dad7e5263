"""Logging a labelled dataset for review: candidates coloured by outcome with a legend, the overview bars.

Entity layout (besides :mod:`mjxgrasp.log`'s)::

    world/units/<unit id>/scene/...        the unit's scene (log_scene)
    world/units/<unit id>/candidates       AnnotationContext: class id i = LABEL_ORDER[i], its colour
                                           and name (the viewer's legend); Arrows3D: the unit's
                                           candidates, class ids = outcome, radius by score, label =
                                           the row (row id, unit, label, reason, score, robustness,
                                           time held)
    overview/<plot>/<series>               BarChart of each review plot's numbers
                                           (mjxgrasp.review.plots, overview_bars), abscissa =
                                           category index
    overview/<plot>/png                    EncodedImage: the plot's PNG
    overview/<plot>/categories             TextDocument: what each abscissa index is
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._checks import fail
from .common import _check_entity, _check_rec, _rerun

__all__ = ["LABEL_ORDER", "OUTCOME_COLORS", "Bars", "log_overview", "log_reviewed_candidates", "overview_bars",
           "review_blueprint"]

#: Outcome names in legend order: held, dropped, then invalid by reason (mjxgrasp.outcomes.REASONS).
LABEL_ORDER = ("held", "dropped", "invalid: collision at pre-grasp", "invalid: no contact", "invalid: unsealed",
               "invalid: unstable simulation", "invalid: still closing")
#: One colour (RGB) per outcome name.
OUTCOME_COLORS = {"held": (40, 170, 70), "dropped": (255, 140, 0), "invalid: collision at pre-grasp": (200, 40, 40),
                  "invalid: no contact": (150, 150, 150), "invalid: unsealed": (140, 80, 200),
                  "invalid: unstable simulation": (30, 30, 30), "invalid: still closing": (120, 90, 40)}
#: Metres: the thinnest and thickest candidate arrow (lowest and highest score of the unit).
RADII = (0.001, 0.004)


def log_reviewed_candidates(rec, entity: str, position: np.ndarray, approach: np.ndarray, outcome: list,
                            score: np.ndarray, text: list, *, length: float = 0.05) -> None:
    """Log N candidates at ``entity``: arrows along ``approach`` (N, 3) ending at ``position`` (N, 3),
    coloured by ``outcome`` (N outcome names of :data:`LABEL_ORDER`, through the entity's
    AnnotationContext: the legend), thicker for a higher ``score`` (N,), labelled ``text`` (N)."""
    rr = _check_rec(rec)
    entity = _check_entity("entity", entity)
    unknown = sorted(set(outcome) - set(LABEL_ORDER))
    if unknown:
        fail("outcome", f"outcome names of {LABEL_ORDER}", repr(unknown[0]))
    rec.log(entity, rr.AnnotationContext([rr.ClassDescription(info=rr.AnnotationInfo(i, name, OUTCOME_COLORS[name]))
                                          for i, name in enumerate(LABEL_ORDER)]), static=True)
    score = np.asarray(score, np.float64)
    lo, hi = (float(np.min(score)), float(np.max(score))) if len(score) else (0.0, 1.0)
    share = (score - lo) / (hi - lo) if hi > lo else np.full(len(score), 0.5)
    vectors = (length * np.asarray(approach, np.float64)).astype(np.float32)
    rec.log(entity, rr.Arrows3D(vectors=vectors, origins=(np.asarray(position) - vectors).astype(np.float32),
                                class_ids=np.array([LABEL_ORDER.index(o) for o in outcome], np.uint16),
                                radii=(RADII[0] + share * (RADII[1] - RADII[0])).astype(np.float32), labels=text))


class Bars(NamedTuple):
    """One bar chart of the overview: ``<entity>/<plot>/<series>``, its values over the
    categories (abscissa index i = ``categories[i]``) and its colour (None: rerun's)."""

    plot: str
    series: str
    values: np.ndarray
    categories: list
    color: tuple | None = None


def overview_bars(numbers: dict) -> list[Bars]:
    """The bar charts of the review plots' ``numbers`` (:func:`mjxgrasp.review.plots.write_plots`'
    first items): ``label_mix`` one chart per outcome over the source x gripper groups,
    ``held_by_object`` the held rate and the trials per object, ``held_by_score`` the held rate
    per score bin of each source, ``engine_agreement`` (where present) the share of the same
    outcome per group, ``robustness`` its histogram."""
    rr = _rerun()
    out = []
    groups = sorted(numbers["label_mix"])
    for name in LABEL_ORDER:
        values = [numbers["label_mix"][g].get(name, 0) for g in groups]
        if any(values):
            out.append(Bars("label_mix", rr.escape_entity_path_part(name), np.asarray(values, np.float64),
                            [f"{s} x {g}" for s, g in groups], OUTCOME_COLORS[name]))
    objects = list(numbers["held_by_object"])
    held = numbers["held_by_object"]
    out.append(Bars("held_by_object", "held_rate", np.array([held[o][1] for o in objects], np.float64), objects,
                    OUTCOME_COLORS["held"]))
    out.append(Bars("held_by_object", "trials", np.array([held[o][0] for o in objects], np.float64), objects))
    for source, d in numbers["held_by_score"].items():
        edges = d["edges"]
        out.append(Bars("held_by_score", rr.escape_entity_path_part(source), np.nan_to_num(d["held"]),
                        [f"{source} score {a:.3g}-{b:.3g}: {n} trials" for a, b, n in zip(edges[:-1], edges[1:], d["n"])],
                        OUTCOME_COLORS["held"]))
    if "engine_agreement" in numbers:
        agreement = numbers["engine_agreement"]
        groups = sorted(agreement)
        out.append(Bars("engine_agreement", "same", np.array([agreement[g][1] for g in groups], np.float64),
                        [f"{s} x {g}: {agreement[(s, g)][0]} trials" for s, g in groups]))
    edges = numbers["robustness"]["edges"]
    out.append(Bars("robustness", "trials", np.asarray(numbers["robustness"]["counts"], np.float64),
                    [f"{a:.1f}-{b:.1f}" for a, b in zip(edges[:-1], edges[1:])]))
    return out


def log_overview(rec, numbers: dict, entity: str = "overview") -> None:
    """Log :func:`overview_bars` of ``numbers`` at ``<entity>/<plot>/<series>`` (BarChart), each plot's
    categories at ``<entity>/<plot>/categories`` (TextDocument)."""
    rr = _check_rec(rec)
    entity = _check_entity("entity", entity)
    for bars in overview_bars(numbers):
        rec.log(f"{entity}/{bars.plot}/{bars.series}", rr.BarChart(bars.values, color=bars.color), static=True)
        rec.log(f"{entity}/{bars.plot}/categories",
                rr.TextDocument("\n".join(f"{i}: {c}" for i, c in enumerate(bars.categories))), static=True)


def review_blueprint(unit_ids, numbers: dict, entity: str = "overview"):
    """Tabs: the overview, a row per review plot of ``numbers`` (as :func:`log_overview` logs
    them): one bar chart view per series (rerun draws the bars of several series over each other,
    so each gets its own), the PNG plot and the categories; then one tab per reviewed unit (its
    scene and candidates in 3-D; its trials are in the unit's own recording)."""
    import rerun.blueprint as rrb

    plots = {}
    for bars in overview_bars(numbers):
        plots.setdefault(bars.plot, []).append(bars.series)

    def row(name, series):
        charts = [rrb.BarChartView(name=f"{name}: {s}", origin=f"/{entity}/{name}/{s}") for s in series]
        return rrb.Horizontal(rrb.Grid(*charts, name=name),
                              rrb.Spatial2DView(name=f"{name} (plot)", origin=f"/{entity}/{name}/png"),
                              rrb.TextDocumentView(name=f"{name}: categories", origin=f"/{entity}/{name}/categories"),
                              column_shares=[2, 2, 1])

    overview = rrb.Vertical(*(row(n, s) for n, s in plots.items()), name="overview")
    units = [rrb.Spatial3DView(name=u, origin="/world", contents=[f"+ /world/units/{u}/**"]) for u in unit_ids]
    return rrb.Blueprint(rrb.Tabs(overview, *units), collapse_panels=False)
