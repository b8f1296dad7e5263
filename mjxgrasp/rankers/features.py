"""What the learned stability ranker sees of a candidate (seed 000, step F): its template raster,
the geometry the template shows, its source's score and the gripper's parameters.

:class:`FeatureSpec` fixes the vector (its ``names``; a model file keeps its spec, and a model is
only used with features of the same spec). Per candidate, from its template
(:mod:`mjxgrasp.kernels.templates`, pooled ``pool`` x ``pool`` cells):

- ``raster``: per pooled cell the mean height over the reach and the share of each cell type
  (surface, background, empty, occluded);
- ``geometry``: the visible face around the grasp: the surface cells' area (m^2), their extents
  along the template's x (the closing axis) and y (m), the height spread (m) of the surface cells
  under the gripper's footprint (a cup's disc, a jaw's pads' span) and the share of that
  footprint on the surface; ``aperture_margin``: a jaw's stroke minus the surface's extent along
  the closing axis (m; 0 for a cup); ``seal_margin``: a cup's lip tolerance minus the height spread
  under its disc (m; 0 for a jaw);
- ``score``: the source's own score, and which source (one-hot over :data:`SOURCES`);
- ``gripper``: a cup's diameter (m) and vacuum (100 kPa), a jaw's stroke (m) and force (100 N),
  and which kind (1 cup, 0 jaw).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._checks import fail
from ..grippers import SuctionCup
from ..kernels.templates import SURFACE
from .templates import Templates, TemplateSpec

__all__ = ["SOURCES", "FeatureSpec", "features"]

#: Candidate sources with a one-hot feature each (others: all zeros).
SOURCES = ("suction", "boxes", "uniform")
_GEOMETRY = ("surface_area", "surface_extent_x", "surface_extent_y", "footprint_spread", "footprint_surface",
             "aperture_margin", "seal_margin")
_GRIPPER = ("cup_diameter", "cup_vacuum", "jaw_stroke", "jaw_force", "is_cup")


@dataclass(frozen=True)
class FeatureSpec:
    """The feature vector: templates of ``template`` pooled ``pool`` x ``pool`` cells, then the rest."""

    template: TemplateSpec = field(default_factory=TemplateSpec)
    pool: int = 2

    def __post_init__(self):
        if isinstance(self.pool, bool) or not isinstance(self.pool, int) or self.pool < 1 or self.template.n % self.pool:
            fail("pool", f"a divisor of the template's {self.template.n} cells per side", repr(self.pool))

    @property
    def names(self) -> tuple[str, ...]:
        m = self.template.n // self.pool
        raster = tuple(f"{kind}_{i}_{j}" for i in range(m) for j in range(m)
                       for kind in ("height", "surface", "background", "empty", "occluded"))
        return raster + _GEOMETRY + ("score",) + tuple(f"source_{s}" for s in SOURCES) + _GRIPPER

    def to_dict(self) -> dict:
        return {"template": self.template.to_dict(), "pool": self.pool, "names_sha": _names_hash(self.names)}

    @classmethod
    def from_dict(cls, d: dict) -> "FeatureSpec":
        spec = cls(TemplateSpec(**d["template"]), d["pool"])
        if _names_hash(spec.names) != d.get("names_sha"):
            fail("feature_spec", "the features of this version of mjxgrasp", "a spec whose feature names differ")
        return spec


def _names_hash(names) -> str:
    import hashlib

    return hashlib.sha256("\n".join(names).encode()).hexdigest()[:16]


def _footprint(spec: TemplateSpec, gripper) -> np.ndarray:
    """(n, n) bool: the cells under the gripper: a cup's disc, or a jaw's pads' span (closing axis x
    within half the stroke, y within half the pad width)."""
    c = (np.arange(spec.n) + 0.5 - spec.n / 2) * spec.cell
    y, x = np.meshgrid(c, c, indexing="ij")
    if isinstance(gripper, SuctionCup):
        return np.hypot(x, y) <= gripper.diameter / 2
    return (np.abs(x) <= gripper.stroke / 2) & (np.abs(y) <= gripper.pad[1] / 2)


def features(templates: Templates, spec: FeatureSpec, gripper, score, source) -> np.ndarray:
    """(T, len(spec.names)) float32 features (module docstring) of T templates of grasps by
    ``gripper``; ``score`` (T,) the source's scores, ``source`` (T,) the source names."""
    if templates.spec != spec.template:
        fail("templates", f"templates of the feature spec's {spec.template.to_dict()}", f"{templates.spec.to_dict()}")
    t, n, p = len(templates), spec.template.n, spec.pool
    m = n // p
    heights = templates.heights / spec.template.reach
    pooled = [heights.reshape(t, m, p, m, p).mean(axis=(2, 4))]
    for kind in range(4):
        pooled.append((templates.types == kind).reshape(t, m, p, m, p).mean(axis=(2, 4)))
    raster = np.stack(pooled, axis=-1).reshape(t, -1)
    surface = templates.types == SURFACE
    cell = spec.template.cell
    rows_any, cols_any = surface.any(axis=2), surface.any(axis=1)
    extent_y = rows_any.sum(axis=1) * cell
    extent_x = cols_any.sum(axis=1) * cell
    foot = _footprint(spec.template, gripper)[None]
    under = surface & foot
    top = np.max(np.where(under, templates.heights, -np.inf), axis=(1, 2))
    bottom = np.min(np.where(under, templates.heights, np.inf), axis=(1, 2))
    spread = np.where(under.any(axis=(1, 2)), top - bottom, spec.template.reach)
    share = under.sum(axis=(1, 2)) / max(int(foot.sum()), 1)
    cup = isinstance(gripper, SuctionCup)
    aperture = np.zeros(t) if cup else gripper.stroke - extent_x
    seal = gripper.lip_tolerance - spread if cup else np.zeros(t)
    geometry = np.stack([surface.sum(axis=(1, 2)) * cell ** 2, extent_x, extent_y, spread, share, aperture, seal], 1)
    source = np.asarray(source, object)
    one_hot = np.stack([source == s for s in SOURCES], axis=1).astype(np.float64)
    grip = (np.array([gripper.diameter, gripper.vacuum / 1e5, 0.0, 0.0, 1.0]) if cup
            else np.array([0.0, 0.0, gripper.stroke, gripper.force / 100.0, 0.0]))
    out = np.concatenate([raster, geometry, np.asarray(score, np.float64).reshape(t, 1), one_hot,
                          np.tile(grip, (t, 1))], axis=1)
    return np.nan_to_num(out.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
