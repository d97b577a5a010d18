"""SISO rational transfer functions: the algebra used to build eqs. (10)-(18) and (C.1)-(C.3).

A frozen `TransferFunction` in s (``dt is None``) or z (``dt`` = t_s), coefficients highest
power first: products, quotients, sums, frequency responses, the DC gain, `bilinear`
(Tustin, s = (2/t_s)(z - 1)/(z + 1)) and `zoh`.  Why these two: docs/design/transfer_function.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from .errors import ParameterError

__all__ = ["TransferFunction"]

Vec = NDArray[np.float64]


def _coefficients(value: ArrayLike, name: str) -> Vec:
    arr = np.atleast_1d(np.asarray(value, dtype=np.float64)).copy()
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(f"{name}: expected a 1-D coefficient array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}: coefficients must be finite, got {arr.tolist()}")
    nonzero = np.flatnonzero(arr)
    arr = arr[nonzero[0]:] if nonzero.size else np.zeros(1)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, init=False)
class TransferFunction:
    """H = num / den, coefficients highest power first; continuous when ``dt is None``."""

    num: Vec
    den: Vec
    dt: float | None

    def __init__(self, num: ArrayLike, den: ArrayLike, dt: float | None = None):
        n = _coefficients(num, "num")
        d = _coefficients(den, "den")
        if not np.any(d):
            raise ParameterError("den: the denominator must not be zero")
        if dt is not None and not (math.isfinite(dt) and dt > 0):
            raise ParameterError(f"dt: expected a sampling time > 0 or None, got {dt}")
        # Normalise so that the leading denominator coefficient is 1.
        n = n / d[0]
        d = d / d[0]
        n.setflags(write=False)
        d.setflags(write=False)
        object.__setattr__(self, "num", n)
        object.__setattr__(self, "den", d)
        object.__setattr__(self, "dt", None if dt is None else float(dt))

    # -- construction ------------------------------------------------------------
    @classmethod
    def gain(cls, k: float, dt: float | None = None) -> TransferFunction:
        """A static gain k."""
        return cls(np.array([k]), np.array([1.0]), dt)

    @classmethod
    def s(cls) -> TransferFunction:
        """The Laplace variable s (improper; only for building products)."""
        return cls(np.array([1.0, 0.0]), np.array([1.0]))

    # -- algebra -------------------------------------------------------------------
    def _check(self, other: TransferFunction) -> None:
        if self.dt != other.dt:
            raise ParameterError(f"cannot combine transfer functions with dt={self.dt} "
                                 f"and dt={other.dt}")

    def _coerce(self, other: TransferFunction | float) -> TransferFunction:
        if isinstance(other, TransferFunction):
            self._check(other)
            return other
        return TransferFunction.gain(float(other), self.dt)

    def __mul__(self, other: TransferFunction | float) -> TransferFunction:
        o = self._coerce(other)
        return TransferFunction(np.polymul(self.num, o.num), np.polymul(self.den, o.den), self.dt)

    __rmul__ = __mul__

    def __truediv__(self, other: TransferFunction | float) -> TransferFunction:
        o = self._coerce(other)
        if not np.any(o.num):
            raise ParameterError("division by a zero transfer function")
        return TransferFunction(np.polymul(self.num, o.den), np.polymul(self.den, o.num), self.dt)

    def __rtruediv__(self, other: float) -> TransferFunction:
        return self._coerce(other) / self

    def __add__(self, other: TransferFunction | float) -> TransferFunction:
        o = self._coerce(other)
        return TransferFunction(np.polyadd(np.polymul(self.num, o.den),
                                           np.polymul(o.num, self.den)),
                                np.polymul(self.den, o.den), self.dt)

    __radd__ = __add__

    def __neg__(self) -> TransferFunction:
        return TransferFunction(-self.num, self.den, self.dt)

    def __sub__(self, other: TransferFunction | float) -> TransferFunction:
        return self + (-self._coerce(other))

    def __rsub__(self, other: float) -> TransferFunction:
        return self._coerce(other) - self

    def inverse(self) -> TransferFunction:
        """1 / H."""
        return TransferFunction.gain(1.0, self.dt) / self

    # -- properties ----------------------------------------------------------------
    @property
    def relative_degree(self) -> int:
        """deg(den) - deg(num); >= 0 means proper."""
        return (self.den.size - 1) - (self.num.size - 1)

    @property
    def is_proper(self) -> bool:
        """True when deg(num) <= deg(den)."""
        return self.relative_degree >= 0

    def poles(self) -> NDArray[np.complex128]:
        """Roots of the denominator."""
        return np.roots(self.den).astype(np.complex128)

    def zeros(self) -> NDArray[np.complex128]:
        """Roots of the numerator."""
        return np.roots(self.num).astype(np.complex128)

    @property
    def dc_gain(self) -> float:
        """H(0) (continuous) or H(1) (discrete)."""
        x = 0.0 if self.dt is None else 1.0
        d = np.polyval(self.den, x)
        if d == 0:
            raise ParameterError("the DC gain is infinite (pole at DC)")
        return float(np.polyval(self.num, x) / d)

    def freqresp(self, w: ArrayLike) -> NDArray[np.complex128]:
        """H(j w) (continuous) or H(exp(j w dt)) (discrete), w in rad/s."""
        wv = np.asarray(w, dtype=np.float64)
        x = 1j * wv if self.dt is None else np.exp(1j * wv * self.dt)
        return np.asarray(np.polyval(self.num, x) / np.polyval(self.den, x))

    def to_lti(self) -> signal.TransferFunction:
        """The scipy.signal equivalent (``dlti`` when discrete)."""
        if self.dt is None:
            return signal.TransferFunction(self.num, self.den)
        return signal.TransferFunction(self.num, self.den, dt=self.dt)

    def z_inverse_coefficients(self) -> tuple[Vec, Vec]:
        """(b, a) of a proper discrete H as b0 + b1 z^-1 + ..., a0 = 1, equal length."""
        if self.dt is None:
            raise ParameterError("z_inverse_coefficients needs a discrete transfer function")
        if not self.is_proper:
            raise ParameterError("a discrete filter must be proper (causal)")
        n = self.den.size
        b = np.concatenate([np.zeros(n - self.num.size), self.num])
        return b, self.den.copy()

    # -- discretisation ------------------------------------------------------------
    def bilinear(self, t_s: float) -> TransferFunction:
        """Tustin equivalent, by exact substitution s = (2/t_s) (z-1)/(z+1)."""
        if self.dt is not None:
            raise ParameterError("bilinear: already discrete")
        order = max(self.num.size, self.den.size) - 1
        c = 2.0 / t_s
        zm1 = np.array([1.0, -1.0])
        zp1 = np.array([1.0, 1.0])

        def substitute(p: Vec) -> Vec:
            out = np.zeros(order + 1)
            deg = p.size - 1
            for i, coeff in enumerate(p):
                k = deg - i  # power of s
                term = coeff * c**k * np.polymul(_power(zm1, k), _power(zp1, order - k))
                out = np.polyadd(out, term)
            return np.asarray(out, dtype=np.float64)

        return TransferFunction(substitute(self.num), substitute(self.den), t_s)

    def zoh(self, t_s: float) -> TransferFunction:
        """Zero-order-hold equivalent (exact for a piecewise-constant input)."""
        if self.dt is not None:
            raise ParameterError("zoh: already discrete")
        if not self.is_proper:
            raise ParameterError("zoh: the transfer function must be proper")
        A, B, C, D = signal.tf2ss(self.num, self.den)
        Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), t_s, method="zoh")
        num, den = signal.ss2tf(Ad, Bd, Cd, Dd)
        num = np.asarray(num, dtype=np.float64).ravel().copy()
        if self.relative_degree > 0:
            # A strictly proper H(s) has no feedthrough; keep b0 exactly zero.
            num[0] = 0.0
        return TransferFunction(num, den, t_s)


def _power(p: Vec, k: int) -> Vec:
    out = np.array([1.0])
    for _ in range(k):
        out = np.polymul(out, p)
    return out
