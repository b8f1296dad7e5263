"""Output files that are checked before the work and never left half-written.

- :func:`check_output_path`: a path a result can be written to, checked *before* the work that
  produces it (a missing folder, a directory, a read-only or virtual file system, a device are
  each a ValueError naming the argument), so that no result is computed only to be lost.
- :func:`atomic_write` / :func:`write_text` / :func:`write_json`: the file is written to a
  temporary file in the same folder, flushed to disk and renamed over the target (``os.replace``,
  atomic on POSIX and Windows), so an interrupted write (a kill, a full disk) leaves the previous
  file as it was and no partial file under the target's name.

JSON is written strictly (:func:`json_ready`): NaN and infinities become ``null``, which every JSON
reader accepts, where Python's default would write ``NaN``, which is not JSON.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path

from ._checks import fail

__all__ = ["atomic_path", "atomic_write", "check_output_path", "json_ready", "write_json", "write_text"]


def check_output_path(name: str, path) -> Path:
    """``path`` as a Path to which a file can be written, or a ValueError naming ``name``.

    Expected: a new or existing regular file in an existing folder where this process can
    create files (probed by creating and removing a temporary file there, which also catches
    read-only and virtual file systems such as ``/proc``).
    """
    expected = "a writable file path in an existing folder"
    if not isinstance(path, (str, os.PathLike)) or not str(path):
        fail(name, expected, repr(path))
    path = Path(path)
    if path.exists() and not stat.S_ISREG(path.stat().st_mode):
        kind = "a directory" if path.is_dir() else "an existing file that is not a regular file (a device?)"
        fail(name, expected, f"{str(path)!r}, {kind}")
    folder = path.parent
    if not folder.is_dir():
        fail(name, expected, f"{str(path)!r}: the folder {str(folder)!r} does not exist")
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        fail(name, expected, f"{str(path)!r}: cannot create files in {str(folder)!r} ({e.strerror})")
    return path


@contextmanager
def atomic_path(path):
    """A temporary path beside ``path`` to write to; renamed over ``path`` when the block ends
    without an exception, removed otherwise (for writers that take a path, such as rerun's)."""
    path = Path(path)
    # the target's suffix kept last, for writers that insist on it (".rrd", ".npy")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    try:
        yield Path(tmp)
        _sync(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _sync(path) -> None:
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


def atomic_write(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder (module docstring)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def write_text(path, text: str) -> None:
    """:func:`atomic_write` of UTF-8 text."""
    atomic_write(path, text.encode("utf-8"))


def json_ready(value):
    """``value`` with every non-finite float (NaN, inf) replaced by None, recursively through
    dicts, lists and tuples (strict JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value


def write_json(path, payload, *, indent: int = 1) -> None:
    """Write ``payload`` as strict JSON (:func:`json_ready`) with :func:`atomic_write`."""
    write_text(path, json.dumps(json_ready(payload), indent=indent, allow_nan=False))
