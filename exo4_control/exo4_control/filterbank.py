"""Banks of discrete SISO filters, one per joint, run in direct form II transposed.

Per channel (a_0 = 1), with a pre-allocated state (n, m)::

    y_k  = b_0 x_k + z_0
    z_i <- z_{i+1} + b_{i+1} x_k - a_{i+1} y_k,   i = 0..m-1,  z_m = 0

`output()` / `update(x)` split a strictly proper step; `set_steady(x)` starts a bank in
the steady state of x.  Why: docs/design/filterbank.md.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ControlInputError, ParameterError
from .transfer_function import TransferFunction

__all__ = ["FilterBank"]

Vec = NDArray[np.float64]


class FilterBank:
    """n discrete SISO filters advanced together (direct form II transposed)."""

    def __init__(self, b: ArrayLike, a: ArrayLike):
        """b, a: (n, m+1) coefficients in powers of z^-1, a[:, 0] != 0 (normalised here)."""
        bb = np.array(b, dtype=np.float64, ndmin=2)
        aa = np.array(a, dtype=np.float64, ndmin=2)
        if bb.shape != aa.shape or bb.shape[1] < 1:
            raise ParameterError(f"FilterBank: b and a need the same (n, m+1) shape, got "
                                 f"{bb.shape} and {aa.shape}")
        if not (np.all(np.isfinite(bb)) and np.all(np.isfinite(aa))):
            raise ParameterError("FilterBank: coefficients must be finite")
        if np.any(aa[:, 0] == 0):
            raise ParameterError("FilterBank: a[:, 0] must be non-zero")
        bb /= aa[:, :1]
        aa /= aa[:, :1]
        if bb.shape[1] == 1:
            # A static gain: pad to order 1 so that the recursion has a state.
            bb = np.hstack([bb, np.zeros_like(bb)])
            aa = np.hstack([aa, np.zeros_like(aa)])
        self._n, m1 = bb.shape
        self._m = m1 - 1
        self._b = bb
        self._a = aa
        self._b0 = bb[:, 0].copy()
        self._b1 = bb[:, 1:].copy()       # (n, m)
        self._a1 = aa[:, 1:].copy()       # (n, m)
        self._z = np.zeros((self._n, self._m))
        self._t = np.zeros((self._n, self._m))
        self._u = np.zeros((self._n, self._m))
        self._y = np.zeros(self._n)
        self._strictly_proper = bool(np.all(self._b0 == 0.0))
        dc_den = aa.sum(axis=1)
        if np.any(dc_den == 0):
            raise ParameterError("FilterBank: a filter has a pole at z = 1 (no steady state)")
        self._dc = bb.sum(axis=1) / dc_den

    @classmethod
    def from_transfer_functions(cls, tfs: Sequence[TransferFunction]) -> FilterBank:
        """A bank from discrete `TransferFunction`s (one per channel, same dt)."""
        if len(tfs) == 0:
            raise ParameterError("FilterBank: need at least one filter")
        dts = {tf.dt for tf in tfs}
        if None in dts or len(dts) != 1:
            raise ParameterError(f"FilterBank: need discrete filters with one dt, got {dts}")
        pairs = [tf.z_inverse_coefficients() for tf in tfs]
        order = max(b.size for b, _ in pairs)
        b = np.zeros((len(tfs), order))
        a = np.zeros((len(tfs), order))
        for j, (bj, aj) in enumerate(pairs):
            b[j, :bj.size] = bj
            a[j, :aj.size] = aj
        return cls(b, a)

    # -- properties -----------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of channels."""
        return self._n

    @property
    def order(self) -> int:
        """Common order m."""
        return self._m

    @property
    def b(self) -> Vec:
        """(n, m+1) numerator coefficients in z^-1 (a copy)."""
        return self._b.copy()

    @property
    def a(self) -> Vec:
        """(n, m+1) denominator coefficients in z^-1, a[:, 0] = 1 (a copy)."""
        return self._a.copy()

    @property
    def dc_gain(self) -> Vec:
        """(n,) H_j(1)."""
        return self._dc.copy()

    @property
    def strictly_proper(self) -> bool:
        """True when no channel has direct feedthrough."""
        return self._strictly_proper

    @property
    def state(self) -> Vec:
        """(n, m) DF2T state (a copy)."""
        return self._z.copy()

    # -- running ---------------------------------------------------------------------
    def _check(self, x: Vec) -> None:
        if x.shape != (self._n,):
            raise ControlInputError(f"FilterBank: expected input of shape ({self._n},), "
                                    f"got {x.shape}")

    def output(self, out: Vec | None = None) -> Vec:
        """y_k of a strictly proper bank from its state alone (before `update`)."""
        if not self._strictly_proper:
            raise ParameterError("FilterBank.output: the bank has direct feedthrough; "
                                 "use step()")
        y = self._y if out is None else out
        np.copyto(y, self._z[:, 0])
        return y

    def update(self, x: Vec) -> None:
        """Advance a strictly proper bank with input x_k (after `output`)."""
        self._check(x)
        np.copyto(self._y, self._z[:, 0])
        self._advance(x, self._y)

    def step(self, x: Vec, out: Vec | None = None) -> Vec:
        """y_k = H(z) x_k for every channel; advances the state.  Returns `out` if given."""
        self._check(x)
        y = self._y if out is None else out
        np.multiply(self._b0, x, out=y)
        y += self._z[:, 0]
        self._advance(x, y)
        return y

    def _advance(self, x: Vec, y: Vec) -> None:
        t, u = self._t, self._u
        np.multiply(self._b1, x[:, None], out=t)
        np.multiply(self._a1, y[:, None], out=u)
        t -= u
        t[:, :-1] += self._z[:, 1:]
        np.copyto(self._z, t)

    def reset(self) -> None:
        """Zero every state."""
        self._z.fill(0.0)

    def set_steady(self, x: ArrayLike, *, mask: NDArray[np.bool_] | None = None) -> None:
        """Put the channels (all, or those in `mask`) in the steady state of a constant x."""
        xv = np.asarray(x, dtype=np.float64)
        self._check(xv)
        y = self._dc * xv
        # z_i = sum_{j > i} (b_j x - a_j y): reversed cumulative sum of the tail terms.
        terms = self._b1 * xv[:, None] - self._a1 * y[:, None]
        z = np.cumsum(terms[:, ::-1], axis=1)[:, ::-1]
        if mask is None:
            np.copyto(self._z, z)
        else:
            self._z[mask] = z[mask]

    def set_state(self, z: ArrayLike) -> None:
        """Set the DF2T state (n, m) explicitly (for analysis and tests)."""
        zz = np.asarray(z, dtype=np.float64)
        if zz.shape != self._z.shape:
            raise ControlInputError(f"FilterBank.set_state: expected {self._z.shape}, "
                                    f"got {zz.shape}")
        np.copyto(self._z, zz)
