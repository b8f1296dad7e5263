"""The plots people look at when they review a labelled dataset, with the numbers behind them.

Each ``*_numbers`` function computes a plot's numbers from the dataset's table (pyarrow, the rows
of :mod:`mjxgrasp.jobs.shards`); :func:`write_plots` draws them as PNG files (matplotlib, the
``review`` extra) into the dataset folder's ``plots/`` and returns the numbers, which the review
recording also logs (:mod:`mjxgrasp.review.recording`):

- ``held_by_score``: per source, the held rate in equal-width bins of the candidate score, with the
  trials per bin (does the ranking mean anything?);
- ``held_by_object``: trials and held rate per object name;
- ``robustness``: the histogram of robustness (jobs with ``perturb``; empty otherwise);
- ``label_mix``: trials per label (held, dropped, invalid by reason) per source x gripper;
- ``engine_agreement`` (given a second dataset of the same config, e.g. the job run on MJX and on
  MuJoCo C): per source x gripper, the fraction of rows (matched by unit and rank) with the same
  outcome, and the trials compared.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..log.review import LABEL_ORDER, OUTCOME_COLORS

__all__ = ["pyplot", "engine_agreement_numbers", "held_by_object_numbers", "held_by_score_numbers", "label_mix_numbers", "outcome_name",
           "robustness_numbers", "write_plots"]

SCORE_BINS = 5


def outcome_name(label: str, reason: str) -> str:
    """"held", "dropped" or "invalid: <reason>" (:data:`mjxgrasp.log.review.LABEL_ORDER`)."""
    return f"{label}: {reason}" if reason else label


def _col(table, name) -> np.ndarray:
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False))


def held_by_score_numbers(table, bins: int = SCORE_BINS) -> dict:
    """{source: {"edges": (bins + 1,), "n": (bins,), "held": (bins,) rates (NaN: empty bin)}}."""
    source, score, held = _col(table, "source"), _col(table, "score").astype(np.float64), _col(table, "label") == "held"
    out = {}
    for s in sorted(set(source)):
        mine = source == s
        lo, hi = float(np.min(score[mine])), float(np.max(score[mine]))
        edges = np.linspace(lo, hi if hi > lo else lo + 1.0, bins + 1)
        which = np.clip(np.searchsorted(edges, score[mine], side="right") - 1, 0, bins - 1)
        n = np.bincount(which, minlength=bins)
        k = np.bincount(which, weights=held[mine], minlength=bins)
        out[s] = {"edges": edges, "n": n, "held": np.where(n > 0, k / np.maximum(n, 1), np.nan)}
    return out


def held_by_object_numbers(table) -> dict:
    """{object name: (trials, held rate)} over the rows with an object ("" = none: left out)."""
    name, held = _col(table, "object_name"), _col(table, "label") == "held"
    return {o: (int(np.sum(name == o)), float(np.mean(held[name == o]))) for o in sorted(set(name)) if o}


def robustness_numbers(table, bins: int = 10) -> dict:
    """{"edges": (bins + 1,) over [0, 1], "counts": (bins,)} of the rows' robustness (null: left out)."""
    values = np.array([v for v in table.column("robustness").to_pylist() if v is not None], np.float64)
    counts, edges = np.histogram(values, bins=bins, range=(0.0, 1.0))
    return {"edges": edges, "counts": counts}


def label_mix_numbers(table) -> dict:
    """{(source, gripper): {outcome name: trials}} (:func:`outcome_name`)."""
    out: dict = {}
    for s, g, lab, why in zip(*(table.column(c).to_pylist() for c in ("source", "gripper", "label", "reason"))):
        mix = out.setdefault((s, g), {})
        name = outcome_name(lab, why)
        mix[name] = mix.get(name, 0) + 1
    return out


def engine_agreement_numbers(table, other) -> dict:
    """{(source, gripper): (rows compared, fraction with the same outcome)} of two tables of one
    config, rows matched by unit and rank (a unit whose candidate counts differ compares the rows
    both have)."""
    def outcomes(t):
        cols = [t.column(c).to_pylist() for c in ("unit", "rank", "source", "gripper", "label", "reason")]
        return {(u, r): (s, g, outcome_name(lab, why)) for u, r, s, g, lab, why in zip(*cols)}

    mine, theirs = outcomes(table), outcomes(other)
    groups: dict = {}
    for key in sorted(set(mine) & set(theirs)):
        s, g, name = mine[key]
        same = groups.setdefault((s, g), [0, 0])
        same[0] += 1
        same[1] += name == theirs[key][2]
    return {k: (n, k_same / n) for k, (n, k_same) in groups.items()}


def pyplot():
    """matplotlib's pyplot on the Agg backend (files only), or an ImportError saying what to install."""
    try:
        import matplotlib
    except ImportError as e:
        raise ImportError("the review plots need matplotlib: pip install mjxgrasp[review]") from e
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_reliability(calibration: dict, path) -> None:
    """The reliability plot of a ranker's probabilities (:func:`mjxgrasp.rankers.metrics.calibration`'s
    numbers): held rate against mean predicted P(held) per bin, with the diagonal of a calibrated
    model and the rows per bin, as a PNG at ``path``."""
    from ..files import atomic_path

    plt = pyplot()
    count = np.asarray(calibration["count"])
    used = count > 0
    fig, ax = plt.subplots(figsize=(4.5, 4))
    ax.plot([0, 1], [0, 1], color="grey", linestyle="--", label="calibrated")
    ax.plot(np.asarray(calibration["mean_prediction"])[used], np.asarray(calibration["held_rate"])[used], "o-",
            color=np.array(OUTCOME_COLORS["held"]) / 255, label=f"ECE {calibration['ece']:.3f}")
    for x, y, n in zip(np.asarray(calibration["mean_prediction"])[used], np.asarray(calibration["held_rate"])[used],
                       count[used]):
        ax.annotate(str(n), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="mean predicted P(held) (rows per bin)", ylabel="held rate",
           title="reliability")
    ax.legend(loc="upper left")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def write_plots(dataset, folder=None, *, against=None) -> dict:
    """Draw the plots of ``dataset`` (:class:`mjxgrasp.Dataset`) as PNG files in ``folder`` (default
    ``<dataset>/plots``), with ``engine_agreement`` where ``against`` is another dataset of the same
    config; returns {plot name: (numbers, path)}."""
    plt = pyplot()
    from ..files import atomic_path

    folder = Path(dataset.path / "plots" if folder is None else folder)
    folder.mkdir(parents=True, exist_ok=True)
    table = dataset.table()
    numbers = {"held_by_score": held_by_score_numbers(table), "held_by_object": held_by_object_numbers(table),
               "robustness": robustness_numbers(table), "label_mix": label_mix_numbers(table)}
    if against is not None:
        if against.manifest["config_hash"] != dataset.manifest["config_hash"]:
            from .._checks import fail

            fail("against", f"a dataset of the same config (hash {dataset.manifest['config_hash']})",
                 f"{str(against.path)!r} of hash {against.manifest['config_hash']}")
        numbers["engine_agreement"] = engine_agreement_numbers(table, against.table())
    out = {}
    for name, data in numbers.items():
        fig, ax = plt.subplots(figsize=(7.5 if name == "label_mix" else 6, 3.5))
        _DRAW[name](ax, data)
        fig.tight_layout()
        path = folder / f"{name}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=100, format="png")
        plt.close(fig)
        out[name] = (data, path)
    return out


def _draw_held_by_score(ax, data):
    for source, d in data.items():
        centres = 0.5 * (d["edges"][1:] + d["edges"][:-1])
        ax.plot(centres, d["held"], "o-", label=source)
        for x, y, n in zip(centres, d["held"], d["n"]):
            if n:
                ax.annotate(str(n), (x, y), textcoords="offset points", xytext=(0, 5), fontsize=7, ha="center")
    ax.set_xlabel("candidate score (bin centre; numbers: trials per bin)")
    ax.set_ylabel("held rate")
    ax.set_ylim(-0.05, 1.1)
    ax.legend(fontsize=8)
    ax.set_title("held rate against score")


def _draw_held_by_object(ax, data):
    names = list(data)
    ax.bar(names, [data[n][1] for n in names], color="tab:green")
    for i, n in enumerate(names):
        ax.annotate(str(data[n][0]), (i, data[n][1]), textcoords="offset points", xytext=(0, 3), fontsize=7,
                    ha="center")
    ax.set_ylabel("held rate (numbers: trials)")
    ax.set_ylim(0, 1.1)
    ax.tick_params(axis="x", rotation=45, labelsize=7)
    ax.set_title("held rate per object")


def _draw_robustness(ax, data):
    edges = data["edges"]
    ax.bar(0.5 * (edges[1:] + edges[:-1]), data["counts"], width=np.diff(edges), color="tab:blue", edgecolor="white")
    ax.set_xlabel("robustness (fraction of perturbed copies held)")
    ax.set_ylabel("trials")
    ax.set_title("robustness" + ("" if data["counts"].sum() else " (the job did not perturb)"))


def _draw_label_mix(ax, data):
    groups = sorted(data)
    bottom = np.zeros(len(groups))
    for name in LABEL_ORDER:
        values = np.array([data[g].get(name, 0) for g in groups], np.float64)
        if values.any():
            ax.bar([f"{s}\n{g}" for s, g in groups], values, bottom=bottom, label=name,
                   color=np.array(OUTCOME_COLORS[name]) / 255.0)
            bottom += values
    ax.set_ylabel("trials")
    ax.tick_params(axis="x", labelsize=7)
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_title("label mix per source and gripper")


def _draw_engine_agreement(ax, data):
    groups = sorted(data)
    ax.bar([f"{s}\n{g}" for s, g in groups], [data[k][1] for k in groups], color="tab:purple")
    for i, k in enumerate(groups):
        ax.annotate(str(data[k][0]), (i, data[k][1]), textcoords="offset points", xytext=(0, 3), fontsize=7,
                    ha="center")
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("same outcome (numbers: trials)")
    ax.tick_params(axis="x", labelsize=7)
    ax.set_title("agreement between the two datasets' engines")


_DRAW = {"held_by_score": _draw_held_by_score, "held_by_object": _draw_held_by_object,
         "robustness": _draw_robustness, "label_mix": _draw_label_mix, "engine_agreement": _draw_engine_agreement}
