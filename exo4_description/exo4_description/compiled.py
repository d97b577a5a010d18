"""`njit` for the compiled kernels of the 1 kHz path (numba, pinned in requirements.txt).

Without numba, `COMPILED` is False and `njit` returns the function unchanged, so a kernel
still runs (slowly) as plain Python; the cores then choose their numpy path instead.
Which kernels exist and what they were measured to save: docs/realtime_loop.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["COMPILED", "njit"]

_numba_njit: Callable[..., Any] | None = None
try:
    from numba import njit as _numba_import
    _numba_njit = _numba_import
except ImportError:  # pragma: no cover - numba is pinned
    pass
COMPILED = _numba_njit is not None


def njit(fn: Callable[..., Any]) -> Callable[..., Any]:
    """numba.njit(cache=True) when available (compiled on first call, cached on disk)."""
    if _numba_njit is None:  # pragma: no cover
        return fn
    compiled: Callable[..., Any] = _numba_njit(cache=True)(fn)
    return compiled
