"""Full-precision float32 matrix products for traced JAX functions."""

from __future__ import annotations

from functools import wraps

import jax

__all__ = ["full_precision"]


def full_precision(fn):
    """``fn``, traced with float32 matrix products at full precision.

    GPUs otherwise multiply float32 in TF32 (10-bit mantissa). Its ~1e-3 relative error
    moves box extents by a fraction of a millimetre (points could fall outside their box)
    and changes cuts; in MJX it enters the constraint solver's Hessian and line search.
    Apply it inside ``jax.jit`` so that the setting is part of what gets compiled.
    """
    @wraps(fn)
    def traced(*args, **kwargs):
        with jax.default_matmul_precision("highest"):
            return fn(*args, **kwargs)
    return traced
