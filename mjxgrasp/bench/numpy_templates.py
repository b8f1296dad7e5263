"""The template distance in plain NumPy: the baseline of ``mjxgrasp bench templates``.

The same formula as :func:`mjxgrasp.kernels.templates.distance` (its docstring), vectorised over the
library and looped over blocks of candidates.
"""

from __future__ import annotations

import numpy as np

from ..kernels.templates import SURFACE

__all__ = ["pairwise_distances"]


def pairwise_distances(heights_a, types_a, heights_b, types_b, w_surface: float, w_other: float,
                       *, block: int = 16) -> np.ndarray:
    """(N, L) distances of N templates ``a`` (N, n, n) to L templates ``b`` (L, n, n), float32."""
    ha = np.asarray(heights_a, np.float32).reshape(len(heights_a), -1)
    hb = np.asarray(heights_b, np.float32).reshape(len(heights_b), -1)
    sa = np.asarray(types_a).reshape(len(types_a), -1) == SURFACE
    sb = np.asarray(types_b).reshape(len(types_b), -1) == SURFACE
    out = np.empty((len(ha), len(hb)), np.float32)
    for start in range(0, len(ha), block):
        stop = start + block
        surface = sa[start:stop, None, :] | sb[None, :, :]
        weight = np.where(surface, np.float32(w_surface), np.float32(w_other))
        total = np.sum(weight * np.abs(ha[start:stop, None, :] - hb[None, :, :]), axis=-1)
        out[start:stop] = total / np.maximum(surface.sum(axis=-1), 1)
    return out
