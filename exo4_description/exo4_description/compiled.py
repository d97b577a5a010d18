"""`njit` for the compiled kernels of the 1 kHz path (numba, pinned in requirements.txt).

Without numba, `COMPILED` is False and `njit` returns the function unchanged, so a kernel
still runs (slowly) as plain Python; the cores then choose their numpy path instead.
Which kernels exist and what they were measured to save: docs/realtime_loop.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["COMPILED", "njit"]

try:
    from numba import njit as _numba_njit
    COMPILED = True
except ImportError:  # pragma: no cover - numba is pinned
    _numba_njit = None  # type: ignore[assignment]
    COMPILED = False


def njit(fn: Callable[..., Any]) -> Callable[..., Any]:
    """numba.njit(cache=True) when available (compiled on first call, cached on disk)."""
    if _numba_njit is None:  # pragma: no cover
        return fn
    return _numba_njit(cache=True)(fn)  # type: ignore[no-any-return]
