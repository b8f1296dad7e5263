"""Fitting a ranker on a labelled dataset and judging it on held-out objects (``mjxgrasp train-ranker``).

The rows are split **by object** (:func:`mjxgrasp.rankers.fit.split_by_object`): the ranker sees
the training objects only and is judged on the others. On the validation rows: ROC AUC of its
scores against held, and top-1 / top-3 held rates (95% Wilson intervals) when each unit's
validation rows are ordered by the ranker's score, beside the same for the candidates' own score
(the source's ranking the job stored). The scores are those of the executed grasps' own templates
(at their own closing axis): a re-ranking of the grasps that were labelled, so every top-k pick has
a label.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from .._checks import fail
from .fit import dataset_templates, library_from_dataset, split_by_object
from .metrics import TOP_K, roc_auc, top_k
from .ranker import TemplateRanker
from .templates import TemplateSpec

__all__ = ["KINDS", "train_ranker", "format_report"]

KINDS = ("templates",)


def _manifest_hash(dataset) -> str:
    return hashlib.sha256(json.dumps(dataset.manifest, sort_keys=True, default=str).encode()).hexdigest()


def _selection(scores, held, groups) -> dict:
    out = {"auc": roc_auc(scores, held)}
    for k in TOP_K:
        successes, n, interval = top_k(scores, held, groups, k)
        out[f"top{k}"] = {"held": successes, "units": n, "rate": successes / max(n, 1), "interval": list(interval)}
    return out


def train_ranker(dataset, kind: str = "templates", *, gripper: str | None = None, validation: float = 0.25,
                 seed: int = 0, spec: TemplateSpec | None = None):
    """Fit a ranker of ``kind`` on ``dataset``'s training objects of ``gripper`` (its name in the
    dataset, e.g. ``"cup30mm"``; needed where the dataset has several); returns ``(ranker, report)``
    (module docstring; the report is also the ranker's ``provenance["validation"]``)."""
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
    library = library_from_dataset(dataset, train, spec)
    templates, rows = dataset_templates(dataset, held_out, library.spec)
    scores = library.scores(templates)
    held = np.array(table.column("label").to_pylist(), object)[rows] == "held"
    groups = table.column("unit").to_numpy()[rows]
    plain = table.column("score").to_numpy()[rows]
    report = {"kind": kind, "gripper": gripper, "train_rows": int(len(train)), "validation_rows": int(len(rows)),
              "validation_objects": sorted(set(table.column("object_name").to_pylist()[int(r)] or "-" for r in rows)),
              "ranker": _selection(scores, held, groups), "plain_score": _selection(plain, held, groups),
              "held_rate": float(held.mean())}
    provenance = {"dataset": str(dataset.path), "manifest_sha256": _manifest_hash(dataset), "seed": seed,
                  "validation_fraction": validation, "validation": report}
    return TemplateRanker(library, provenance), report


def format_report(report: dict) -> str:
    """The validation report as a few lines of text."""
    def line(name, r):
        cells = [f"AUC {r['auc']:.3f}"] + [
            f"top-{k} {100 * r[f'top{k}']['rate']:.0f}% [{100 * r[f'top{k}']['interval'][0]:.0f}, "
            f"{100 * r[f'top{k}']['interval'][1]:.0f}] of {r[f'top{k}']['units']} units" for k in TOP_K]
        return f"  {name:12s} " + ", ".join(cells)

    return "\n".join([f"{report['kind']} ranker for {report['gripper']}: {report['train_rows']} training rows; "
                      f"validation on {report['validation_rows']} rows of {len(report['validation_objects'])} "
                      f"held-out objects ({', '.join(report['validation_objects'])}), held rate "
                      f"{100 * report['held_rate']:.0f}%",
                      line("ranker", report["ranker"]), line("plain score", report["plain_score"])])
