"""Rankers fitted on a labelled dataset (:class:`mjxgrasp.Dataset`): each row's template as the
job's candidate source saw it, the split by object, and the template library of the training rows.

A row's view is its unit's scene rendered by the overhead camera with the job's sensor noise and
the unit's seed (as the job's candidate sources and recordings see it); its template is typed
against the object the trial decided on (the ``object`` column), or, where the trial knew none
(a collision at the pre-grasp, no contact), the object whose observed points lie nearest the
grasp point.
"""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import numpy as np

from .._checks import fail
from .library import TemplateLibrary
from .templates import TemplateSpec, Templates, templates_by_object

__all__ = ["LabelledTemplates", "dataset_templates", "labelled_templates", "library_from_dataset", "row_objects",
           "split_by_object"]


def _nearest_segments(frame, grasps, objects: np.ndarray) -> np.ndarray:
    """``objects`` with the -1 of each valid grasp replaced by the segment whose observed points lie
    nearest the grasp."""
    from ..camera import transform_points

    out = objects.copy()
    unknown = np.flatnonzero((out < 0) & grasps.valid)
    if len(unknown) == 0:
        return out
    seg = frame.segmentation[frame.observed]
    points = transform_points(frame.camera.pose, frame.points())[seg >= 0]
    if len(points) == 0:
        return out
    for i in unknown:
        out[i] = seg[seg >= 0][int(np.argmin(np.linalg.norm(points - grasps.position[i], axis=1)))]
    return out


def dataset_templates(dataset, rows=None, spec: TemplateSpec | None = None) -> tuple[Templates, np.ndarray]:
    """One template per row of ``dataset`` (``rows``: indices, default all), at the grasp's own closing
    axis (module docstring); returns ``(templates, rows)`` with ``templates.grasp`` = the position
    in ``rows`` of each template's row."""
    from ..world.noise import DepthNoise

    spec = spec or TemplateSpec()
    rows = np.arange(len(dataset)) if rows is None else np.asarray(rows, np.int64)
    table = dataset.table()
    unit_of = table.column("unit").to_numpy()[rows]
    object_of = table.column("object").to_numpy().astype(np.int64)[rows]
    grasps = dataset.grasps(rows)
    noise = DepthNoise() if dataset.config.noise else None
    parts = []
    for u in np.unique(unit_of):
        mine = unit_of == u
        first = int(rows[np.flatnonzero(mine)[0]])
        scene, unit = dataset.scene(first), dataset.unit(first)
        frame = scene.render_depth(scene.default_camera(), noise=noise, seed=unit.seed)
        subset = grasps.masked(mine)
        objects = _nearest_segments(frame, subset, np.where(mine, object_of, -1))
        parts.append(templates_by_object(frame, subset, objects, spec, rotations=False))
    return Templates.concatenate(parts, spec), rows


def row_objects(dataset) -> np.ndarray:
    """(N,) the object each row's grasp is on: its ``object_hash``, or where the trial knew no object
    (a collision at the pre-grasp, no contact) the hash of the scene's object whose body origin
    lies nearest the grasp point."""
    from ..jobs.shards import object_hash

    table = dataset.table()
    key = np.array(table.column("object_hash").to_pylist(), object)
    unknown = np.flatnonzero(key == "")
    if len(unknown):
        position = dataset.grasps(unknown).position
        for i, p in zip(unknown.tolist(), position):
            scene = dataset.scene(i)
            nearest = int(np.argmin(np.linalg.norm(scene.poses[:, :3] - p, axis=1)))
            key[i] = object_hash(scene.objects[nearest])
    return key


def split_by_object(dataset, validation: float = 0.25, seed: int = 0, rows=None, *,
                    salt: str = "") -> tuple[np.ndarray, np.ndarray]:
    """``(train rows, validation rows)`` of ``rows`` (default all): every row of an object
    (:func:`row_objects`) on one side, never split by row; about ``validation`` of the objects (at
    least one) held out, chosen by a hash of the object, ``seed`` and ``salt`` (stable across
    datasets; another salt splits again, independently)."""
    if not 0 < validation < 1:
        fail("validation", "a fraction between 0 and 1", repr(validation))
    rows = np.arange(len(dataset)) if rows is None else np.asarray(rows, np.int64)
    key = row_objects(dataset)[rows]
    objects = sorted(set(key.tolist()))
    if len(objects) < 2:
        fail("dataset", "rows of at least two objects to split by object", f"{len(objects)} object")
    order = sorted(objects, key=lambda o: hashlib.sha256(f"{salt}{seed}:{o}".encode()).hexdigest())
    held_out = set(order[:max(1, int(round(validation * len(objects))))])
    is_validation = np.array([k in held_out for k in key], bool)
    return rows[~is_validation], rows[is_validation]


class LabelledTemplates(NamedTuple):
    """Rows of one gripper with their templates (T of them, one per row): ``rows`` (T,) the dataset
    row of each template, ``grasps`` the rows' GraspSet (``templates.grasp`` indexes it), ``held``
    (T,) bool, ``gripper`` the gripper they were labelled with."""

    templates: Templates
    rows: np.ndarray
    grasps: object
    held: np.ndarray
    gripper: object

    def subset(self, keep) -> "LabelledTemplates":
        """The templates (and their rows and labels) where ``keep`` (T,) bool."""
        keep = np.asarray(keep, bool)
        return LabelledTemplates(self.templates.take(np.flatnonzero(keep)), self.rows[keep], self.grasps,
                                 self.held[keep], self.gripper)

    def library(self) -> TemplateLibrary:
        """Their template library: held rows as successes, the others (dropped, invalid) as failures."""
        library = TemplateLibrary.empty(self.gripper, self.templates.spec)
        library.add(self.templates, self.grasps, self.held, self.gripper)
        return library


def labelled_templates(dataset, rows=None, spec: TemplateSpec | None = None) -> LabelledTemplates:
    """:func:`dataset_templates` of ``rows`` (default all; of one gripper) with their labels."""
    rows = np.arange(len(dataset)) if rows is None else np.asarray(rows, np.int64)
    table = dataset.table()
    grippers = sorted(set(table.column("gripper").to_numpy(zero_copy_only=False)[rows].tolist()))
    if len(grippers) != 1:
        fail("rows", "rows of one gripper (a library is learnt for one gripper)", f"grippers {grippers}")
    templates, rows = dataset_templates(dataset, rows, spec)
    of_template = rows[templates.grasp]
    held = table.column("label").to_numpy(zero_copy_only=False)[of_template] == "held"
    return LabelledTemplates(templates, of_template, dataset.grasps(rows), held,
                             dataset.unit(int(rows[0])).gripper.build())


def library_from_dataset(dataset, rows=None, spec: TemplateSpec | None = None) -> TemplateLibrary:
    """The template library of ``rows`` (default all) of ``dataset``: held rows as successes, the
    others (dropped, invalid) as failures. The rows must be of one gripper."""
    return labelled_templates(dataset, rows, spec).library()
