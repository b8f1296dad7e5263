"""Reading a labelled dataset back: :class:`Dataset` (``mg.Dataset.open(DIR)``).

The rows as a pyarrow Table (:meth:`Dataset.table`, pandas with :meth:`Dataset.to_pandas` where
installed), any rows' grasps as a :class:`mjxgrasp.GraspSet` and outcomes as
:class:`mjxgrasp.Outcomes`, the scene of any row rebuilt from the config (:meth:`Dataset.scene`),
and the per source x gripper summary the job prints.
"""

from __future__ import annotations

import json
from functools import cached_property
from pathlib import Path

import numpy as np

from .._checks import fail
from ..rotations import quat_to_matrix
from .config import JobConfig, config_from_dict
from .shards import schema
from .units import Unit, units

__all__ = ["Dataset"]

MANIFEST = "manifest.json"


class Dataset:
    """A dataset folder written by :func:`mjxgrasp.label` (completed units only)."""

    def __init__(self, path: Path, manifest: dict):
        self.path, self.manifest = path, manifest
        self._scenes: dict = {}                   # unit index -> its rebuilt Scene

    @classmethod
    def open(cls, path) -> "Dataset":
        path = Path(path)
        if not (path / MANIFEST).is_file():
            fail("path", "a dataset folder (with manifest.json)", repr(str(path)))
        try:
            manifest = json.loads((path / MANIFEST).read_text())
        except json.JSONDecodeError as e:
            fail("path", "a dataset folder with a readable manifest.json", f"{str(path)!r}: {e}")
        return cls(path, manifest)

    @cached_property
    def config(self) -> JobConfig:
        return config_from_dict(self.manifest["config"])

    def __len__(self) -> int:
        return sum(u["rows"] for u in self.manifest["units"].values())

    @cached_property
    def _table(self):
        import pyarrow as pa
        import pyarrow.parquet as pq

        shards = [pq.read_table(self.path / self.manifest["units"][uid]["shard"]) for uid in sorted(self.manifest["units"])]
        return pa.concat_tables(shards) if shards else schema().empty_table()

    def table(self):
        """Every row, in unit order, as a pyarrow Table (columns: :mod:`mjxgrasp.jobs.shards`)."""
        return self._table

    def to_pandas(self):
        """:meth:`table` as a pandas DataFrame (needs pandas)."""
        return self._table.to_pandas()

    def _rows(self, rows) -> np.ndarray:
        n = len(self)
        if rows is None:
            return np.arange(n)
        if isinstance(rows, (int, np.integer)) or (np.ndim(rows) and np.asarray(rows).dtype.kind in "iu"):
            bad = [int(r) for r in np.atleast_1d(rows) if not 0 <= int(r) < n]
            if bad:
                fail("row", f"row indices 0 to {n - 1} (the dataset has {n} rows)", repr(bad[0]))
        return np.atleast_1d(np.arange(n)[rows])

    def _columns(self, names, rows) -> list[np.ndarray]:
        idx = self._rows(rows)
        return [self._table.column(n).to_numpy(zero_copy_only=False)[idx] for n in names]

    def grasps(self, rows=None):
        """The :class:`mjxgrasp.GraspSet` (world frame) of ``rows`` (indices, a slice or a mask; default all)."""
        from ..grasps import GraspSet

        cols = self._columns([f"tcp_{a}" for a in ("x", "y", "z", "qw", "qx", "qy", "qz")] +
                             [f"approach_{a}" for a in "xyz"] + ["score"], rows)
        rotation = quat_to_matrix(np.stack(cols[3:7], axis=1))
        return GraspSet(np.stack(cols[:3], axis=1), np.stack(cols[7:10], axis=1), rotation.astype(np.float32),
                        cols[10])

    def outcomes(self, rows=None):
        """The :class:`mjxgrasp.Outcomes` of ``rows`` (robustness where the job perturbed)."""
        from ..outcomes import LABELS, REASONS, Outcomes

        label, reason, held, slip, force, obj, robust, engine = self._columns(
            ["label", "reason", "time_held", "slip", "peak_force", "object", "robustness", "engine"], rows)
        final = np.stack(self._columns([f"final_{a}" for a in ("x", "y", "z", "qw", "qx", "qy", "qz")], rows), axis=1)
        code = {n: i for i, n in enumerate(LABELS)}
        why = {n: i for i, n in enumerate(REASONS)}
        robust = np.array([np.nan if r is None else r for r in robust], np.float64)
        return Outcomes(np.array([code[x] for x in label], np.int8), np.array([why[x] for x in reason], np.int8),
                        held, slip, force, final, obj, robustness=None if np.isnan(robust).all() else robust,
                        engine=engine[0] if len(engine) else None)

    @cached_property
    def _units(self) -> list:
        return units(self.config)

    def unit(self, row: int) -> Unit:
        """The work unit row ``row`` came from."""
        return self._units[int(self._columns(["unit"], row)[0][0])]

    def scene(self, row: int):
        """The :class:`mjxgrasp.Scene` of row ``row``, rebuilt from the config (as the job built it)
        once per unit and kept."""
        unit = self.unit(row)
        if unit.index not in self._scenes:
            self._scenes[unit.index] = unit.build_scene()
        return self._scenes[unit.index]

    def summary(self) -> str:
        """Per source x gripper: units, trials, held, dropped, invalid by reason, mean robustness, unit seconds."""
        from ..report import table

        t = self._table.to_pydict()
        groups: dict = {}
        for info in self.manifest["units"].values():
            g = groups.setdefault((info["source"], info["gripper"]), [0, 0.0])
            g[0] += 1
            g[1] += info["seconds"]
        lines = []
        for (source, gripper), (n_units, seconds) in sorted(groups.items()):
            mine = [i for i, (s, g) in enumerate(zip(t["source"], t["gripper"])) if s == source and g == gripper]
            labels = [t["label"][i] for i in mine]
            reasons: dict = {}
            for i in mine:
                if t["label"][i] == "invalid":
                    reasons[t["reason"][i]] = reasons.get(t["reason"][i], 0) + 1
            robust = [t["robustness"][i] for i in mine if t["robustness"][i] is not None]
            lines.append([source, gripper, n_units, len(mine), labels.count("held"), labels.count("dropped"),
                          ", ".join(f"{r}: {k}" for r, k in sorted(reasons.items())) or "0",
                          f"{np.mean(robust):.2f}" if robust else "-", f"{seconds:.1f}"])
        text = table(["source", "gripper", "units", "trials", "held", "dropped", "invalid", "robustness", "unit s"],
                     lines)
        failed = self.manifest.get("failed", {})
        return text + (f"\n{len(failed)} units failed: " + "; ".join(f"{k}: {v}" for k, v in failed.items())
                       if failed else "")
