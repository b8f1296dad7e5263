"""Fitting a ranker on a labelled dataset and judging it on held-out objects (``mjxgrasp train-ranker``).

The rows are split **by object** (:func:`mjxgrasp.rankers.fit.split_by_object`): the ranker sees
the training objects only and is judged on the others. On the validation rows: ROC AUC of its
scores against held, and top-1 / top-3 held rates (95% Wilson intervals) when each unit's
validation rows are ordered by the ranker's score, beside the same for the candidates' own score
(the source's ranking the job stored). The scores are those of the executed grasps' own templates
(at their own closing axis): a re-ranking of the grasps that were labelled, so every top-k pick has
a label. The network's probabilities are also judged for calibration (expected calibration error,
the reliability table). Its early stopping uses other objects again: a share of the training
objects (:data:`STOP_FRACTION`), split off the same way.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from .._checks import fail
from .features import FeatureSpec, features
from .fit import labelled_templates, row_objects, split_by_object
from .metrics import TOP_K, calibration, roc_auc, top_k
from .network import NetworkConfig, NetworkRanker, fit_network
from .ranker import TemplateRanker
from .templates import TemplateSpec

__all__ = ["KINDS", "STOP_FRACTION", "train_ranker", "format_report"]

#: Share of the training objects whose rows decide the network's early stopping.
STOP_FRACTION = 0.2

KINDS = ("templates", "network")


def _manifest_hash(dataset) -> str:
    return hashlib.sha256(json.dumps(dataset.manifest, sort_keys=True, default=str).encode()).hexdigest()


def _object_names(dataset, rows) -> list[str]:
    """The names of the objects of ``rows`` (:func:`mjxgrasp.rankers.fit.row_objects`), sorted."""
    table = dataset.table()
    names = dict(zip(table.column("object_hash").to_pylist(), table.column("object_name").to_pylist()))
    keys = row_objects(dataset)[rows]
    return sorted({names.get(k) or k[:8] for k in keys})


def _selection(scores, held, groups) -> dict:
    out = {"auc": roc_auc(scores, held)}
    for k in TOP_K:
        successes, n, interval = top_k(scores, held, groups, k)
        out[f"top{k}"] = {"held": successes, "units": n, "rate": successes / max(n, 1), "interval": list(interval)}
    return out


def train_ranker(dataset, kind: str = "templates", *, gripper: str | None = None, validation: float = 0.25,
                 seed: int = 0, spec: TemplateSpec | None = None, network: NetworkConfig | None = None):
    """Fit a ranker of ``kind`` on ``dataset``'s training objects of ``gripper`` (its name in the
    dataset, e.g. ``"cup30mm"``; needed where the dataset has several); returns ``(ranker, report)``
    (module docstring; the report is also the ranker's ``provenance["validation"]``). ``spec``:
    the templates' sampling; ``network``: the network's training settings (default: seeded with
    ``seed``)."""
    if kind not in KINDS:
        fail("kind", f"one of {KINDS}", repr(kind))
    table = dataset.table()
    names = np.array(table.column("gripper").to_pylist(), object)
    grippers = sorted(set(names.tolist()))
    if gripper is None:
        if len(grippers) != 1:
            fail("gripper", f"one of the dataset's grippers {grippers} (a ranker is fitted per gripper)", "none")
        gripper = grippers[0]
    if gripper not in grippers:
        fail("gripper", f"one of the dataset's grippers {grippers}", repr(gripper))
    train, held_out = split_by_object(dataset, validation, seed)
    train, held_out = train[names[train] == gripper], held_out[names[held_out] == gripper]
    if len(train) == 0 or len(held_out) == 0:
        fail("dataset", f"rows of {gripper} on both sides of the split by object",
             f"{len(train)} training and {len(held_out)} validation rows")
    features_spec = FeatureSpec(spec) if spec is not None else FeatureSpec()
    labelled = labelled_templates(dataset, np.concatenate([train, held_out]), features_spec.template)
    validating = labelled.subset(np.isin(labelled.rows, held_out))
    rows = validating.rows
    if kind == "templates":
        ranker = TemplateRanker(labelled.subset(np.isin(labelled.rows, train)).library())
        scores = ranker.library.scores(validating.templates)
    else:
        ranker = _fit_network(dataset, labelled, train, features_spec, seed, network)
        scores = ranker.predict(_features(validating, features_spec, dataset))
    held = validating.held
    groups = table.column("unit").to_numpy()[rows]
    plain = table.column("score").to_numpy()[rows]
    report = {"kind": kind, "gripper": gripper, "train_rows": int(len(train)), "validation_rows": int(len(rows)),
              "validation_objects": _object_names(dataset, rows),
              "ranker": _selection(scores, held, groups), "plain_score": _selection(plain, held, groups),
              "held_rate": float(held.mean())}
    if kind == "network":
        cal = calibration(scores, held)
        report["calibration"] = {k: np.asarray(v).tolist() if k != "ece" else v for k, v in cal.items()}
        report["training"] = {k: v for k, v in ranker.provenance.pop("history").items() if k != "stop_loss"}
    ranker.provenance.update({"dataset": str(dataset.path), "manifest_sha256": _manifest_hash(dataset), "seed": seed,
                              "validation_fraction": validation, "validation": report})
    return ranker, report


def _features(labelled, spec: FeatureSpec, dataset) -> np.ndarray:
    """The feature rows of ``labelled`` templates."""
    table = dataset.table()
    return features(labelled.templates, spec, labelled.gripper, table.column("score").to_numpy()[labelled.rows],
                    np.array(table.column("source").to_pylist(), object)[labelled.rows])


def _fit_network(dataset, labelled, train, spec: FeatureSpec, seed: int, config) -> NetworkRanker:
    """The network fitted on the ``train`` rows of ``labelled``, stopping early on a share of their
    objects (:data:`STOP_FRACTION`)."""
    fit_rows, stop_rows = split_by_object(dataset, STOP_FRACTION, seed, train, salt="stop:")
    fit, stop = (labelled.subset(np.isin(labelled.rows, r)) for r in (fit_rows, stop_rows))
    params, mean, std, history = fit_network(_features(fit, spec, dataset), fit.held, _features(stop, spec, dataset),
                                             stop.held, config or NetworkConfig(seed=seed))
    return NetworkRanker(params, mean, std, spec, labelled.gripper, {"history": history})


def format_report(report: dict) -> str:
    """The validation report as a few lines of text."""
    def line(name, r):
        cells = [f"AUC {r['auc']:.3f}"] + [
            f"top-{k} {100 * r[f'top{k}']['rate']:.0f}% [{100 * r[f'top{k}']['interval'][0]:.0f}, "
            f"{100 * r[f'top{k}']['interval'][1]:.0f}] of {r[f'top{k}']['units']} units" for k in TOP_K]
        return f"  {name:12s} " + ", ".join(cells)

    lines = [f"{report['kind']} ranker for {report['gripper']}: {report['train_rows']} training rows; "
             f"validation on {report['validation_rows']} rows of {len(report['validation_objects'])} "
             f"held-out objects ({', '.join(report['validation_objects'])}), held rate "
             f"{100 * report['held_rate']:.0f}%",
             line("ranker", report["ranker"]), line("plain score", report["plain_score"])]
    if "calibration" in report:
        cal = report["calibration"]
        lines.append(f"  calibration  ECE {cal['ece']:.3f}; per bin (count, mean P, held rate): " + ", ".join(
            f"{c} {p:.2f} {r:.2f}" for c, p, r in zip(cal["count"], cal["mean_prediction"], cal["held_rate"]) if c))
        t = report["training"]
        lines.append(f"  training     {t['epochs']} epochs, best at epoch {t['best_epoch']} (early stopping)")
    return "\n".join(lines)
