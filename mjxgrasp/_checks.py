"""Argument checks that raise ``ValueError`` naming the argument, what was expected and what was given."""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["fail", "flag", "positive_number", "odd_int", "int_at_least", "nonnegative_int", "float_array",
           "bool_array"]


def fail(name: str, expected: str, got) -> None:
    """Raise ``ValueError("<name>: expected <expected>, got <got>")``."""
    raise ValueError(f"{name}: expected {expected}, got {got}")


def _describe(x) -> str:
    if isinstance(x, np.ndarray):
        return f"array of shape {x.shape} and dtype {x.dtype}"
    return repr(x)


def flag(name: str, value) -> bool:
    """``True`` or ``False`` (a Python or NumPy bool), as ``bool``."""
    if not isinstance(value, (bool, np.bool_)):
        fail(name, "True or False", _describe(value))
    return bool(value)


def positive_number(name: str, value) -> float:
    """A finite real number > 0, as ``float``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) or value <= 0:
        fail(name, "a finite number > 0", _describe(value))
    return float(value)


def odd_int(name: str, value, minimum: int) -> int:
    """An odd integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum or value % 2 == 0:
        fail(name, f"an odd integer >= {minimum}", _describe(value))
    return int(value)


def int_at_least(name: str, value, minimum: int) -> int:
    """An integer >= ``minimum`` (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        fail(name, f"an integer >= {minimum}", _describe(value))
    return int(value)


def nonnegative_int(name: str, value) -> int:
    """An integer >= 0."""
    return int_at_least(name, value, 0)


def float_array(name: str, value, shape: tuple, dtype=np.float32) -> np.ndarray:
    """A finite floating or integer array of ``shape`` (``None`` entries match any size), as ``dtype``."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu" or arr.ndim != len(shape) or any(
            s is not None and s != a for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        fail(name, f"a real array of shape {want}", _describe(arr))
    if not np.all(np.isfinite(arr)):
        fail(name, "finite values", f"{int(np.sum(~np.isfinite(arr)))} non-finite entries")
    return arr.astype(dtype)


def bool_array(name: str, value, shape: tuple) -> np.ndarray:
    """A boolean array of exactly ``shape``."""
    arr = np.asarray(value)
    if arr.dtype != np.bool_ or arr.shape != tuple(shape):
        fail(name, f"a bool array of shape {tuple(shape)}", _describe(arr))
    return arr
