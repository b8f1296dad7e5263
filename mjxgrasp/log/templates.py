"""Shape templates (mjxgrasp.rankers) in rerun: each as an image next to its candidate in 3-D.

Entity layout::

    templates/<row>_<k>        Image: template k of grasp row <row>, (n, n, 3) uint8: the cell's
                               type colour (surface green, background red, empty blue, occluded
                               black, as in the template paper's figure), brighter for higher cells
    world/templates            Boxes3D: each template's raster square at its frame (centre the
                               grasp point, in the plane across the heightmap axis), labelled
                               with its row, angle index and score (where given)
"""

from __future__ import annotations

import numpy as np

from .._checks import fail
from ..rotations import matrix_to_quat
from .common import _check_entity, _check_rec
from .geoms import _xyzw

__all__ = ["TYPE_COLORS", "template_image", "log_templates", "templates_blueprint"]

#: RGB per cell type (kernels.templates: surface, background, empty, occluded).
TYPE_COLORS = np.array([(40, 190, 60), (210, 50, 40), (50, 90, 220), (0, 0, 0)], np.float64)


def template_image(heights: np.ndarray, types: np.ndarray, reach: float) -> np.ndarray:
    """(n, n, 3) uint8: the type colours of an (n, n) template, scaled from 40% (the reach's floor)
    to 100% (its top) by height."""
    shade = 0.4 + 0.6 * np.clip((np.asarray(heights) + reach) / (2 * reach), 0.0, 1.0)
    return np.round(TYPE_COLORS[np.asarray(types, np.int64)] * shade[..., None]).astype(np.uint8)


def _names(templates, limit: int) -> list[str]:
    """``<row>_<k>`` of the first ``limit`` templates (k: the angle index within the grasp's templates)."""
    k = np.zeros(len(templates), np.int64)
    for i in range(1, len(templates)):
        k[i] = k[i - 1] + 1 if templates.grasp[i] == templates.grasp[i - 1] else 0
    return [f"{templates.grasp[i]}_{k[i]}" for i in range(min(limit, len(templates)))]


def templates_blueprint(templates, *, entity: str = "templates", limit: int = 32, camera_entity: str | None = None):
    """A layout for a recording of :func:`log_templates`: :func:`mjxgrasp.log.blueprint`'s views (the
    scene in 3-D with the templates' squares) in one tab, a grid of the template images in another."""
    import rerun.blueprint as rrb

    from .common import CAMERA, scene_views

    entity = _check_entity("entity", entity)
    grid = rrb.Grid(*(rrb.Spatial2DView(name=f"template {n}", origin=f"/{entity}/{n}") for n in _names(templates, limit)),
                    name="templates")
    return rrb.Blueprint(rrb.Tabs(scene_views(camera_entity or CAMERA), grid), collapse_panels=False)


def log_templates(rec, templates, scores=None, *, entity: str = "templates", world_entity: str = "world/templates",
                  limit: int = 32) -> None:
    """Log the first ``limit`` of ``templates`` (:class:`mjxgrasp.rankers.templates.Templates`) as
    images at ``<entity>/<row>_<k>`` and their squares at ``world_entity`` (module docstring;
    :func:`templates_blueprint` lays them out); ``scores``: (T,) a ranker's scores, shown in the
    labels."""
    rr = _check_rec(rec)
    from ..rankers.templates import Templates

    if not isinstance(templates, Templates):
        fail("templates", "mjxgrasp.rankers.templates.Templates", type(templates).__name__)
    entity, world_entity = _check_entity("entity", entity), _check_entity("world_entity", world_entity)
    names = _names(templates, limit)
    shown = np.arange(len(names))
    spec = templates.spec
    labels = [f"template {name}" + ("" if scores is None else f": score {scores[i]:.3f}") for i, name in enumerate(names)]
    for i, name, text in zip(shown, names, labels):
        image = template_image(templates.heights[i], templates.types[i], spec.reach)
        rec.log(f"{entity}/{name}", rr.Image(image), rr.TextDocument(text))
    half = spec.n * spec.cell / 2
    rec.log(world_entity, rr.Boxes3D(centers=templates.origin[shown].astype(np.float32),
                                     half_sizes=np.tile([half, half, 0.0005], (len(shown), 1)).astype(np.float32),
                                     quaternions=_xyzw(matrix_to_quat(templates.rotation[shown])), labels=labels))
