"""Table 2 metrics of a coupled trial: |f_h_la| RMS, attenuation and jitter in dB, i_r saturation.

Pure numpy/scipy, time series in, numbers out::

    attenuation_db(f, f_ref) = 20 log10 sqrt(mean|f|^2 / mean|f_ref|^2)   (uniform samples)
    jitter = |f| - lowpass(|f|)    (zero-phase Butterworth, JITTER_CUTOFF_HZ)

The definitions the paper leaves open, and the assumptions: docs/design/metrics.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from exo4_description.errors import InputError
from numpy.typing import ArrayLike, NDArray
from scipy import signal

__all__ = [
    "JITTER_CUTOFF_HZ", "JITTER_ORDER", "I_R_LIMIT", "SATURATION_TOL", "XZ_PLANE",
    "Circle", "force_magnitude", "rms", "mean_square", "attenuation_db", "lowpass",
    "jitter", "jitter_db", "saturation_fraction", "resample_uniform", "fit_circle",
    "circle_distance", "tracking_error",
]

Vec = NDArray[np.float64]

JITTER_CUTOFF_HZ = 2.0   # Hz. ASSUMPTION (docs/design/metrics.md): 12x the 0.16 Hz trial
JITTER_ORDER = 2         # Butterworth order; doubled in effect by the forward-backward pass
I_R_LIMIT = 10.0         # V, |i_r| saturation [paper Sec. 7, rig.yaml drives v_c_max]
SATURATION_TOL = 0.01    # V, ~2 LSB of a 12-bit +/-10 V analog set value [ESCON]. ASSUMPTION
XZ_PLANE = (0, 2)        # the KUKA circle lies in the base X-Z plane [paper Sec. 7]


def _series(x: ArrayLike, name: str, *, min_len: int = 1) -> Vec:
    """A finite 1-D float64 series of at least `min_len` samples, or InputError."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise InputError(f"{name}: expected a 1-D series, got shape {arr.shape}")
    if arr.size < min_len:
        raise InputError(f"{name}: expected at least {min_len} samples, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite values")
    return arr


def _points(x: ArrayLike, name: str, *, min_len: int = 1) -> Vec:
    """A finite (N, 3) float64 array of points or vectors, or InputError."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"{name}: expected shape (N, 3), got {arr.shape}")
    if arr.shape[0] < min_len:
        raise InputError(f"{name}: expected at least {min_len} samples, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite values")
    return arr


def _magnitudes(f: ArrayLike, name: str) -> Vec:
    """|f| of (N, 3) force vectors, or an (N,) series that already holds magnitudes."""
    arr = np.asarray(f, dtype=np.float64)
    if arr.ndim == 1:
        mag = _series(arr, name)
        if np.any(mag < 0):
            raise InputError(f"{name}: magnitudes must be >= 0")
        return mag
    return force_magnitude(arr)


def force_magnitude(f: ArrayLike) -> Vec:
    """|f_h_la| of each sample: (N, 3) N -> (N,) N.  Frame independent (a rotation keeps it)."""
    return np.asarray(np.linalg.norm(_points(f, "f"), axis=1), dtype=np.float64)


def mean_square(x: ArrayLike) -> float:
    """mean(x^2) of a uniformly sampled series (the power behind the paper's sums)."""
    arr = _series(x, "x")
    return float(np.mean(arr * arr))


def rms(x: ArrayLike) -> float:
    """Root mean square of a uniformly sampled series, in its own unit."""
    return math.sqrt(mean_square(x))


def attenuation_db(f: ArrayLike, f_ref: ArrayLike) -> float:
    """|f_h_la|_dB of Sec. 7: 20 log10 sqrt(mean|f|^2 / mean|f_ref|^2).

    `f`, `f_ref`: (N, 3) force vectors or (N,) magnitudes, each uniformly sampled; the
    two may differ in length (means replace the paper's equal-window sums, see the module
    docstring).  Negative = `f` is smaller than the reference.  Doubling `f` adds
    20 log10 2 = 6.02 dB.
    """
    p = mean_square(_magnitudes(f, "f"))
    p_ref = mean_square(_magnitudes(f_ref, "f_ref"))
    if p_ref <= 0.0:
        raise InputError("f_ref: the reference is identically zero; attenuation is undefined")
    if p <= 0.0:
        raise InputError("f: the signal is identically zero; its level in dB is -inf")
    return 10.0 * math.log10(p / p_ref)


def lowpass(x: ArrayLike, *, fs: float, cutoff: float = JITTER_CUTOFF_HZ,
            order: int = JITTER_ORDER) -> Vec:
    """Zero-phase Butterworth low-pass of a uniformly sampled series (forward-backward).

    `fs` Hz sample rate, `cutoff` Hz (-6 dB after the two passes), `order` per pass.
    """
    if not (math.isfinite(fs) and fs > 0):
        raise InputError(f"fs: expected a sample rate > 0 Hz, got {fs}")
    if not (math.isfinite(cutoff) and 0 < cutoff < fs / 2):
        raise InputError(f"cutoff: expected 0 < cutoff < fs/2 = {fs / 2} Hz, got {cutoff}")
    if order < 1:
        raise InputError(f"order: expected >= 1, got {order}")
    sos = signal.butter(order, cutoff, btype="low", fs=fs, output="sos")
    # sosfiltfilt pads by odd extension; it needs more samples than its pad length.
    padlen = 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))
    arr = _series(x, "x", min_len=padlen + 1)
    return np.asarray(signal.sosfiltfilt(sos, arr), dtype=np.float64)


def jitter(x: ArrayLike, *, fs: float, cutoff: float = JITTER_CUTOFF_HZ,
           order: int = JITTER_ORDER) -> Vec:
    """The jitter of a series: x minus its zero-phase low-pass (docs/design/metrics.md)."""
    arr = _series(x, "x")
    return arr - lowpass(arr, fs=fs, cutoff=cutoff, order=order)


def jitter_db(f: ArrayLike, f_ref: ArrayLike, *, fs: float, fs_ref: float | None = None,
              cutoff: float = JITTER_CUTOFF_HZ, order: int = JITTER_ORDER) -> float:
    """|f_h_la|_jitter_dB of Sec. 7: `attenuation_db` of the jitters of |f| and |f_ref|.

    `f`, `f_ref` as in `attenuation_db`, sampled at `fs` and `fs_ref` (default `fs`) Hz.
    """
    j = jitter(_magnitudes(f, "f"), fs=fs, cutoff=cutoff, order=order)
    j_ref = jitter(_magnitudes(f_ref, "f_ref"), fs=fs if fs_ref is None else fs_ref,
                   cutoff=cutoff, order=order)
    return attenuation_db(np.abs(j), np.abs(j_ref))


def saturation_fraction(i_r: ArrayLike, *, limit: float | ArrayLike = I_R_LIMIT,
                        tol: float = SATURATION_TOL) -> float:
    """Share of samples (0..1) in which any |i_r_j| >= limit_j - tol.

    `i_r`: (N, n) V, uniformly sampled (then the share is a share of time); `limit` V, one
    value or one per joint (n,).
    """
    arr = np.asarray(i_r, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(f"i_r: expected shape (N, n) with N, n >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError("i_r: expected finite values")
    lim = np.broadcast_to(np.asarray(limit, dtype=np.float64), (arr.shape[1],)) \
        if np.ndim(limit) in (0, 1) and np.size(limit) in (1, arr.shape[1]) else None
    if lim is None:
        raise InputError(f"limit: expected one value or {arr.shape[1]}, got {limit!r}")
    if not (np.all(lim > 0) and 0 <= tol < float(np.min(lim))):
        raise InputError(f"limit, tol: expected limit > 0 and 0 <= tol < limit, got "
                         f"{limit!r}, {tol}")
    return float(np.mean(np.any(np.abs(arr) >= lim - tol, axis=1)))


def resample_uniform(t: ArrayLike, x: ArrayLike, *, fs: float,
                     t_start: float | None = None,
                     t_stop: float | None = None) -> tuple[Vec, Vec]:
    """Linear interpolation of samples (t, x) onto a uniform grid at `fs` Hz.

    `t` (N,) s strictly increasing; `x` (N,) or (N, m).  The grid runs from `t_start`
    (default t[0]) in steps of 1/fs up to `t_stop` (default t[-1]), both inside [t[0], t[-1]]
    (no extrapolation).  Returns (t_u (K,), x_u (K,) or (K, m)).
    """
    tt = _series(t, "t", min_len=2)
    if np.any(np.diff(tt) <= 0):
        raise InputError("t: expected strictly increasing sample times")
    xx = np.asarray(x, dtype=np.float64)
    if xx.ndim not in (1, 2) or xx.shape[0] != tt.size:
        raise InputError(f"x: expected shape ({tt.size},) or ({tt.size}, m), got {xx.shape}")
    if not np.all(np.isfinite(xx)):
        raise InputError("x: expected finite values")
    if not (math.isfinite(fs) and fs > 0):
        raise InputError(f"fs: expected a sample rate > 0 Hz, got {fs}")
    lo = tt[0] if t_start is None else float(t_start)
    hi = tt[-1] if t_stop is None else float(t_stop)
    if not tt[0] <= lo < hi <= tt[-1]:
        raise InputError(f"t_start, t_stop: expected {tt[0]} <= t_start < t_stop <= {tt[-1]}, "
                         f"got {lo}, {hi}")
    # The grid's step is 1/fs exactly; a round-off of half a step must not add a point.
    n = int(math.floor((hi - lo) * fs + 1e-9)) + 1
    t_u = lo + np.arange(n, dtype=np.float64) / fs
    if xx.ndim == 1:
        return t_u, np.interp(t_u, tt, xx)
    cols = [np.interp(t_u, tt, xx[:, j]) for j in range(xx.shape[1])]
    return t_u, np.stack(cols, axis=1)


@dataclass(frozen=True)
class Circle:
    """A reference circle: centre (3,) m in base, radius m, in the plane of two base axes."""

    center: Vec
    radius: float
    plane: tuple[int, int] = XZ_PLANE

    def __post_init__(self) -> None:
        c = np.array(self.center, dtype=np.float64)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InputError(f"Circle.center: expected 3 finite values, got {self.center!r}")
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise InputError(f"Circle.radius: expected > 0 m, got {self.radius}")
        a, b = self.plane
        if not (a in (0, 1, 2) and b in (0, 1, 2) and a != b):
            raise InputError(f"Circle.plane: expected two different axes of 0..2, got "
                             f"{self.plane}")
        c.setflags(write=False)
        object.__setattr__(self, "center", c)

    @property
    def normal_axis(self) -> int:
        """The base axis normal to the circle's plane."""
        return 3 - self.plane[0] - self.plane[1]

    def points(self, n: int = 200) -> Vec:
        """`n` points around the circle, (n, 3) m, for plotting."""
        phi = np.linspace(0.0, 2.0 * np.pi, n)
        p = np.tile(self.center, (n, 1))
        p[:, self.plane[0]] += self.radius * np.cos(phi)
        p[:, self.plane[1]] += self.radius * np.sin(phi)
        return p


def fit_circle(x: ArrayLike, *, plane: tuple[int, int] = XZ_PLANE) -> Circle:
    """Least-squares circle through points x (N, 3) m, in the plane of two base axes.

    Algebraic (Kasa) fit of u^2 + v^2 + D u + E v + F = 0 in the plane's coordinates; the
    centre's normal coordinate is the points' mean.  Needs >= 3 non-collinear points.
    """
    pts = _points(x, "x", min_len=3)
    a, b = plane
    u, v = pts[:, a], pts[:, b]
    A = np.column_stack([u, v, np.ones_like(u)])
    rhs = -(u * u + v * v)
    sol, _, rank, _ = np.linalg.lstsq(A, rhs, rcond=None)
    if rank < 3:
        raise InputError("x: the points are collinear in the circle's plane; no circle fits")
    D, E, F = sol
    cu, cv = -D / 2.0, -E / 2.0
    r2 = cu * cu + cv * cv - F
    if not r2 > 0:
        raise InputError("x: no real circle fits these points")
    center = np.zeros(3)
    center[a], center[b] = cu, cv
    normal = 3 - a - b
    center[normal] = float(np.mean(pts[:, normal]))
    return Circle(center=center, radius=math.sqrt(r2), plane=plane)


def circle_distance(x: ArrayLike, circle: Circle) -> Vec:
    """Exact 3-D distance (N,) m of each point x (N, 3) m to the circle (Fig. 15's error).

    d = sqrt((rho - R)^2 + h^2), rho the in-plane distance to the centre, h the offset
    along the plane's normal.
    """
    pts = _points(x, "x") - circle.center
    a, b = circle.plane
    rho = np.hypot(pts[:, a], pts[:, b])
    h = pts[:, circle.normal_axis]
    return np.asarray(np.hypot(rho - circle.radius, h), dtype=np.float64)


def tracking_error(x: ArrayLike, x_ref: ArrayLike) -> Vec:
    """|x - x_ref| (N,) m of two time-aligned (N, 3) position series."""
    a, b = _points(x, "x"), _points(x_ref, "x_ref")
    if a.shape != b.shape:
        raise InputError(f"x, x_ref: expected equal shapes, got {a.shape} and {b.shape}")
    return np.asarray(np.linalg.norm(a - b, axis=1), dtype=np.float64)
