"""Small input checks shared by the pure cores (they raise InputError / ConfigError)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError, InputError

__all__ = ["all_finite", "as_vector", "frozen_array", "positive_vector"]


def all_finite(arr: NDArray[np.float64]) -> bool:
    """Whether every element of a small 1-D float array is finite.

    A sum of Python floats is non-finite whenever an element is, and costs a seventh of
    np.isfinite(arr).all() for (4,); a finite sum settles it, an overflowing one falls
    back to the exact check.
    """
    return math.isfinite(sum(arr.tolist())) or bool(np.isfinite(arr).all())


def as_vector(value: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    """Return `value` as a finite float64 vector of length `n`, or raise InputError."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected numbers of shape ({n},), got {value!r}") from exc
    if arr.shape != (n,):
        raise InputError(f"{name}: expected shape ({n},), got {arr.shape}")
    if not all_finite(arr):
        raise InputError(f"{name}: expected finite values, got {arr.tolist()}")
    return arr


def frozen_array(value: ArrayLike | Sequence[float], shape: tuple[int, ...],
                 name: str) -> NDArray[np.float64]:
    """A read-only float64 copy of `value` with the given shape (ConfigError otherwise)."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected numbers of shape {shape}, got {value!r}") from exc
    if arr.shape != shape:
        raise ConfigError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: expected finite values, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def positive_vector(value: ArrayLike | Sequence[float], n: int, name: str, *,
                    allow_zero: bool = False) -> NDArray[np.float64]:
    """A read-only vector of `n` values that are > 0 (or >= 0 with allow_zero)."""
    arr = frozen_array(value, (n,), name)
    bad = arr < 0 if allow_zero else arr <= 0
    if np.any(bad):
        rule = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name}: every value must be {rule}, got {arr.tolist()}")
    return arr
