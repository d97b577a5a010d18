"""`njit` for the compiled kernels of the 1 kHz path (numba, pinned in requirements.txt).

Without numba, `COMPILED` is False and `njit` returns the function unchanged, so a kernel
still runs (slowly) as plain Python; the cores then choose their numpy path instead.
Which kernels exist and what they were measured to save: docs/design/realtime-loop.md.

numba's disk cache checks only the source file of the cached function, so a kernel
would keep the compiled code of a function it calls from another file after that file
changed.  The kernels made here are cached with a stamp over their own file and the
files of every compiled function they call, transitively (`kernel_sources`).
"""

from __future__ import annotations

import hashlib
import inspect
from collections.abc import Callable
from types import ModuleType
from typing import Any

__all__ = ["COMPILED", "njit", "kernel_sources"]

_numba_njit: Callable[..., Any] | None = None
try:
    from numba import njit as _numba_import
    from numba.core import caching as _caching
    _numba_njit = _numba_import
except ImportError:  # pragma: no cover - numba is pinned
    pass
COMPILED = _numba_njit is not None
_MARK = "_exo4_kernel"


def kernel_sources(fn: Callable[..., Any]) -> list[str]:
    """The source files of `fn` and of the compiled functions it calls, transitively."""
    files: set[str] = set()
    todo, seen = [fn], set()
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        files.add(inspect.getfile(f))
        names = f.__code__.co_names
        for name in names:
            obj = f.__globals__.get(name)
            found: list[Any] = [getattr(obj, n, None) for n in names] \
                if isinstance(obj, ModuleType) else [obj]
            todo += [o.py_func for o in found if hasattr(o, "py_func")]
    return sorted(files)


class _DependencyStamp:
    """A cache locator mixin: the stamp hashes every file in kernel_sources."""

    def __init__(self, py_func: Any, py_file: str) -> None:
        super().__init__(py_func, py_file)  # type: ignore[call-arg]
        self._sources = kernel_sources(py_func)

    def get_source_stamp(self) -> str:
        h = hashlib.sha256()
        for path in self._sources:
            with open(path, "rb") as f:
                h.update(f.read())
        return h.hexdigest()

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> Any:
        if not getattr(py_func, _MARK, False):
            return None
        return super().from_function(py_func, py_file)  # type: ignore[misc]


def _install_locators() -> None:
    """Put a dependency-stamped twin in front of each of numba's file-backed locators."""
    bases = (_caching.UserProvidedCacheLocator, _caching.InTreeCacheLocator,
             _caching.UserWideCacheLocator)
    classes = _caching.CacheImpl._locator_classes
    if any(issubclass(c, _DependencyStamp) for c in classes):
        return
    out: list[Any] = []
    for c in classes:
        if c in bases:
            out.append(type(f"Exo4{c.__name__}", (_DependencyStamp, c), {}))
        out.append(c)
    classes[:] = out


if COMPILED:
    _install_locators()


def njit(fn: Callable[..., Any]) -> Callable[..., Any]:
    """numba.njit(cache=True) when available (compiled on first call, cached on disk)."""
    if _numba_njit is None:  # pragma: no cover
        return fn
    setattr(fn, _MARK, True)
    compiled: Callable[..., Any] = _numba_njit(cache=True)(fn)
    return compiled
