"""Reading .rrd recordings back in tests (rerun-sdk >= 0.41: ``rerun.chunk.RrdReader``)."""

from __future__ import annotations

import numpy as np

VIEW_FIELDS = ("ViewBlueprint:display_name", "ViewBlueprint:space_origin", "ViewBlueprint:class_identifier")


def read_recording(path, *, with_types: bool = True):
    """The last logged value of every component, and the blueprint's views.

    Returns:
      ``(data, views)``: ``data[entity][component]`` is ``(component type, pyarrow scalar)``
      (or the scalar alone without ``with_types``); ``views[view entity]`` maps
      display_name / space_origin / class_identifier to their values.
    """
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    data = {}
    for chunk in reader.store().stream():
        batch = chunk.to_record_batch()
        for field, column in zip(batch.schema, batch.columns):
            md = field.metadata or {}
            if md.get(b"rerun:kind") != b"data":
                continue
            value = column[-1]
            entry = (md[b"rerun:component_type"].decode(), value) if with_types else value
            data.setdefault(chunk.entity_path, {})[md[b"rerun:component"].decode()] = entry
    views = {}
    (blueprint,) = reader.blueprints()
    for chunk in reader.stream(store=blueprint):
        batch = chunk.to_record_batch()
        for name in VIEW_FIELDS:
            if name in batch.schema.names:
                views.setdefault(chunk.entity_path, {})[name.split(":")[1]] = batch.column(name)[-1].as_py()[0]
    return data, views


def as_array(scalar, width):
    """A list-of-fixed-size-list component value as an (N, width) float64 array."""
    return np.asarray(scalar.values.flatten(), np.float64).reshape(-1, width)
