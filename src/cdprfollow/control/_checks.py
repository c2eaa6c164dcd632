"""Argument checks shared by the laws, the batch law and the command limits.

Each check raises a :class:`~cdprfollow.errors.ModelError` with a one-line message naming the
function and the argument.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdprfollow.errors import ModelError

Array = NDArray[np.float64]


def _matrix(func: str, name: str, value: ArrayLike) -> Array:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != 2:
        raise ModelError(f"{func}: {name} must be a 2-D matrix, got shape {a.shape}")
    return a


def _first_bad(a: Array) -> str:
    bad = np.argwhere(~np.isfinite(a))[0]
    return f"{a[tuple(bad)]!r} at index {tuple(int(i) for i in bad)}"


def _require_finite(func: str, name: str, a: Array) -> None:
    if not np.all(np.isfinite(a)):
        raise ModelError(f"{func}: {name} must be finite, got {_first_bad(a)}")


def _gain(func: str, name: str, value: float) -> float:
    try:
        g = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{func}: {name} must be a real number > 0, got {value!r}") from None
    if not (g > 0.0 and math.isfinite(g)):
        raise ModelError(f"{func}: {name} must be finite and > 0, got {value!r}")
    return g


def _rtol(func: str, value: float) -> float:
    try:
        r = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{func}: rtol must be a real number in [0, 1), got {value!r}") from None
    if not 0.0 <= r < 1.0:
        raise ModelError(f"{func}: rtol must be in [0, 1) (relative singular-value threshold), "
                         f"got {value!r}")
    return r


def _damping(func: str, value: float) -> float:
    try:
        d = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{func}: damping must be a real number >= 0, got {value!r}") from None
    if not (d >= 0.0 and math.isfinite(d)):
        raise ModelError(f"{func}: damping must be finite and >= 0, got {value!r}")
    return d


def _check_pair(func: str, j_name: str, j: Array, e_name: str, e: Array, m: int) -> None:
    if j.ndim != 2 or j.shape[0] < 1 or j.shape[1] != m:
        raise ModelError(f"{func}: {j_name} must have shape (k, {m}) with k >= 1 (one column "
                         f"per cable), got {j.shape}")
    if e.shape != (j.shape[0],):
        raise ModelError(f"{func}: {e_name} must have shape ({j.shape[0]},) to match "
                         f"{j_name} {j.shape}, got {e.shape}")
