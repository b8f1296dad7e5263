"""The rankers' model files: a ``.npz`` of named arrays and a ``meta`` entry (JSON) with the
model's ``kind``, ``version`` and whatever else it needs to be rebuilt (feature spec, gripper,
provenance). Written through a temporary file (:func:`mjxgrasp.files.atomic_path`)."""

from __future__ import annotations

import json

import numpy as np

from .._checks import fail

__all__ = ["VERSION", "check_kind", "read_model", "write_model"]

#: The model file version every kind writes and reads.
VERSION = 1


def write_model(path, meta: dict, arrays: dict) -> None:
    """Write ``arrays`` and ``meta`` (``version`` added) to ``path``."""
    from ..files import atomic_path

    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, meta=json.dumps({**meta, "version": VERSION}, default=float), **arrays)


def read_model(path, what: str) -> tuple[dict, dict]:
    """``(meta, arrays)`` of a model file; a ValueError naming ``path`` (expected: ``what``) where it
    is none."""
    try:
        with np.load(path) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except (OSError, KeyError, ValueError) as e:
        fail("path", what, f"{str(path)!r}: {e}")
    return meta, arrays


def check_kind(path, meta: dict, kind: str, what: str) -> None:
    """A ValueError naming ``path`` unless ``meta`` is of ``kind`` and :data:`VERSION`."""
    if meta.get("kind") != kind or meta.get("version") != VERSION:
        fail("path", f"{what} of version {VERSION}", f"{str(path)!r}: {meta.get('kind')} {meta.get('version')}")
