"""Progress bars for long work (trials, labelling), on standard error, shown only past a few seconds.

``MJXGRASP_PROGRESS=0`` in the environment turns them off (for logs and batch jobs that
report their own progress).
"""

from __future__ import annotations

import os

__all__ = ["PROGRESS_DELAY", "progress"]

#: Seconds of work before a bar appears: short calls print nothing.
PROGRESS_DELAY = 2.0


def progress(total: int, what: str):
    """A ``tqdm`` bar over ``total`` items named ``what`` (e.g. "trials"), cleared when it closes;
    use it as a context manager and ``update(k)`` it."""
    from tqdm import tqdm

    off = os.environ.get("MJXGRASP_PROGRESS", "1").strip().lower() in ("0", "false", "no", "off")
    return tqdm(total=total, unit=what.removesuffix("s"), desc=what, delay=PROGRESS_DELAY,
                leave=False, disable=off, dynamic_ncols=True)
