"""How a ranker is judged on held-out objects: ROC AUC of its scores against the labels, calibration
of its probabilities, and top-1 / top-3 held rates of the candidates it puts first.
"""

from __future__ import annotations

import numpy as np

from .._checks import fail
from ..datasets.agreement import wilson

__all__ = ["roc_auc", "calibration", "top_k", "TOP_K"]

#: The seeds' selection protocol: the best candidate, then up to two more.
TOP_K = (1, 3)


def _check(scores, held):
    scores, held = np.asarray(scores, np.float64), np.asarray(held, bool)
    if scores.shape != held.shape or scores.ndim != 1:
        fail("scores", f"one score per label ({held.shape})", f"shape {scores.shape}")
    return scores, held


def roc_auc(scores, held) -> float:
    """The probability that a held row scores above a failed one (ties count half): the area under
    the ROC curve, by the Mann-Whitney U statistic on mid-ranks; NaN without both classes."""
    scores, held = _check(scores, held)
    n_pos, n_neg = int(held.sum()), int((~held).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="stable")
    ranks = np.empty(len(scores))
    sorted_scores = scores[order]
    start = 0
    while start < len(scores):                                     # mid-ranks of tied scores
        stop = start + 1
        while stop < len(scores) and sorted_scores[stop] == sorted_scores[start]:
            stop += 1
        ranks[order[start:stop]] = (start + stop - 1) / 2 + 1
        start = stop
    return float((ranks[held].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def calibration(probability, held, bins: int = 10) -> dict:
    """Reliability of predicted P(held): per equal-width bin of ``probability`` in [0, 1] its count,
    mean prediction and held rate; ``ece``: the count-weighted mean |held rate - mean prediction|
    (expected calibration error)."""
    p, held = _check(probability, held)
    if np.any((p < 0) | (p > 1)) or not np.all(np.isfinite(p)):
        fail("probability", "probabilities in [0, 1]", f"values from {p.min()} to {p.max()}")
    index = np.minimum((p * bins).astype(np.int64), bins - 1)
    count = np.bincount(index, minlength=bins)
    mean = np.bincount(index, weights=p, minlength=bins) / np.maximum(count, 1)
    rate = np.bincount(index, weights=held.astype(np.float64), minlength=bins) / np.maximum(count, 1)
    ece = float(np.sum(count * np.abs(rate - mean)) / max(len(p), 1))
    return {"edges": np.linspace(0, 1, bins + 1), "count": count, "mean_prediction": mean, "held_rate": rate,
            "ece": ece}


def top_k(scores, held, groups, k: int) -> tuple[int, int, tuple[float, float]]:
    """Over the groups (a picking scene: a unit's candidates), whether one of the ``k`` best-scored
    rows of each was held: ``(successes, groups, 95% Wilson interval)``; ties keep the row order."""
    scores, held = _check(scores, held)
    groups = np.asarray(groups)
    successes, n = 0, 0
    for g in np.unique(groups):
        mine = np.flatnonzero(groups == g)
        best = mine[np.argsort(-scores[mine], kind="stable")[:k]]
        successes += int(held[best].any())
        n += 1
    return successes, n, wilson(successes, n)
