"""Nominal model of one current-controlled DC (CCDC) drive: Fig. 6, eqs. (10)-(12), App. C.

`DriveModel.from_params(drive, t_s=...)` derives Table C2 from Tables C1/C3 and gives
the continuous transfer functions of Fig. 6 and eqs. (10), (12), (15), (C.1)-(C.3)::

    n_Dc = g_B/g_A = (2 + t_s s) [s (1 + tau_a s)(2 + t_r s) + 2 K] / (4 k_c k_r k_a k_t)

The blocks, and the corrections to Appendix C: docs/design/drive_model.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from exo4_description import DriveParams

from .errors import ParameterError
from .transfer_function import TransferFunction

__all__ = ["DriveModel"]


@dataclass(frozen=True)
class DriveModel:
    """Table C2 and the continuous transfer functions of one CCDC drive (App. C).

    All quantities are motor side unless the name says otherwise.
    """

    params: DriveParams
    t_s: float            # s, controller sampling time (the ZOH of Fig. 6)
    # Table C2
    k_a: float            # A/V electrical gain 1/r_a
    tau_a: float          # s electrical time constant l_a/r_a
    k_b: float            # V s/rad back EMF constant 1/k_s
    tau_f: float          # Nm motor viscous friction torque i_0 k_t
    f_m: float            # Nm s/rad motor viscous friction coefficient
    k_m: float            # rad/(N m s) motor mechanical gain 1/f_m
    tau_m: float          # s motor mechanical time constant k_m j_m
    f_n: float            # Nm s/rad net viscous friction (motor side)
    j_n: float            # kg m^2 net inertia (motor side)
    k_n: float            # rad/(N m s) net mechanical gain 1/f_n
    tau_n: float          # s net mechanical time constant k_n j_n

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_s) and self.t_s > 0):
            raise ParameterError(f"t_s: expected a sampling time > 0, got {self.t_s}")

    @classmethod
    def from_params(cls, drive: DriveParams, *, t_s: float) -> DriveModel:
        """Derive Table C2 from Tables C1/C3."""
        if not isinstance(drive, DriveParams):
            raise ParameterError(f"expected DriveParams, got {type(drive).__name__}")
        eta2 = drive.eta**2
        k_a = 1.0 / drive.r_a
        tau_a = drive.l_a / drive.r_a
        k_b = 1.0 / drive.k_s
        tau_f = drive.i_0 * drive.k_t
        f_m = tau_f / drive.dq_max_motor
        k_m = 1.0 / f_m
        f_n = f_m + drive.f_g / eta2
        j_n = drive.j_m + drive.j_g / eta2
        k_n = 1.0 / f_n
        return cls(params=drive, t_s=float(t_s), k_a=k_a, tau_a=tau_a, k_b=k_b, tau_f=tau_f,
                   f_m=f_m, k_m=k_m, tau_m=k_m * drive.j_m, f_n=f_n, j_n=j_n, k_n=k_n,
                   tau_n=k_n * j_n)

    # -- Table C3 shorthands ---------------------------------------------------------
    @property
    def eta(self) -> float:
        """Gear ratio."""
        return self.params.eta

    @property
    def k_t(self) -> float:
        """Nm/A torque constant."""
        return self.params.k_t

    @property
    def k_c(self) -> float:
        """1/s integral current-controller gain."""
        return self.params.k_c

    @property
    def k_r(self) -> float:
        """Converter gain V_dc/v_c_max."""
        return self.params.k_r

    @property
    def h_c(self) -> float:
        """V/A current feedback gain."""
        return self.params.h_c

    @property
    def t_r(self) -> float:
        """s converter sample time 1/f_c."""
        return self.params.t_r

    @property
    def v_c_max(self) -> float:
        """V, saturation of i_r."""
        return self.params.v_c_max

    # -- derived loop quantities -------------------------------------------------------
    @property
    def loop_gain(self) -> float:
        """K = h_c k_c k_r k_a, 1/s: the current loop's integral gain."""
        return self.h_c * self.k_c * self.k_r * self.k_a

    @property
    def a(self) -> float:
        """a = 1 + k_a k_b k_t k_n (C.3): the back-EMF damping factor."""
        return 1.0 + self.k_a * self.k_b * self.k_t * self.k_n

    @property
    def tau_A(self) -> float:
        """s, tau_A = (a + K tau_n)/K (C.3, corrected: no extra tau_n below)."""
        return (self.a + self.loop_gain * self.tau_n) / self.loop_gain

    @property
    def k_A(self) -> float:
        """rad/(s V), k_A = k_n k_t/h_c (C.3): DC gain of G_A."""
        return self.k_n * self.k_t / self.h_c

    @property
    def omega_n(self) -> float:
        """rad/s, bandwidth of g_T: 1/tau_A."""
        return 1.0 / self.tau_A

    @property
    def sltc_gain(self) -> float:
        """V/Nm, h_c/k_t: the static load-torque compensator = n_Dc(0)."""
        return self.h_c / self.k_t

    # -- blocks of Fig. 6 --------------------------------------------------------------
    def g_c(self) -> TransferFunction:
        """Current controller k_c/s."""
        return TransferFunction([self.k_c], [1.0, 0.0])

    def g_r(self) -> TransferFunction:
        """PWM converter k_r/(1 + s t_r/2)."""
        return TransferFunction([self.k_r], [self.t_r / 2.0, 1.0])

    def g_a(self) -> TransferFunction:
        """Armature k_a/(1 + tau_a s)."""
        return TransferFunction([self.k_a], [self.tau_a, 1.0])

    def g_m(self) -> TransferFunction:
        """Mechanics k_n/(1 + tau_n s), motor torque -> omega_m."""
        return TransferFunction([self.k_n], [self.tau_n, 1.0])

    def g_zoh(self) -> TransferFunction:
        """Sample-and-hold of the 1 kHz command, 1/(1 + s t_s/2)."""
        return TransferFunction([1.0], [self.t_s / 2.0, 1.0])

    def d_f(self) -> TransferFunction:
        """d_f = 1 + h_c g_c g_r g_a."""
        return 1.0 + self.h_c * self.g_c() * self.g_r() * self.g_a()

    # -- eq. (10) ------------------------------------------------------------------------
    def _characteristic(self) -> TransferFunction:
        """mu (s rho alpha + K) + (a - 1) s rho, rho = 1 + s t_r/2, alpha, mu the lags."""
        s = TransferFunction.s()
        rho = TransferFunction([self.t_r / 2.0, 1.0], [1.0])
        alpha = TransferFunction([self.tau_a, 1.0], [1.0])
        mu = TransferFunction([self.tau_n, 1.0], [1.0])
        K = self.loop_gain
        return mu * (s * rho * alpha + K) + (self.a - 1.0) * s * rho

    def g_A(self) -> TransferFunction:
        """omega_m / i_r (rad/s per V) of Fig. 6 (eq. 10), minimal form.

        g_A = g_zoh (K k_t k_n/h_c) / [mu (s rho alpha + K) + (a - 1) s rho]; the tests
        check it against the raw quotient of the block products.
        """
        gain = self.loop_gain * self.k_t * self.k_n / self.h_c
        return self.g_zoh() * gain / self._characteristic()

    def g_B(self) -> TransferFunction:
        """-omega_m / tau_Lm (rad/s per motor-side Nm) of Fig. 6 (eq. 10), minimal form.

        g_B = k_n (s rho alpha + K) / [mu (s rho alpha + K) + (a - 1) s rho].
        """
        s = TransferFunction.s()
        rho = TransferFunction([self.t_r / 2.0, 1.0], [1.0])
        alpha = TransferFunction([self.tau_a, 1.0], [1.0])
        return self.k_n * (s * rho * alpha + self.loop_gain) / self._characteristic()

    def g_A_block_quotient(self) -> TransferFunction:
        """g_A as the raw (non-minimal) quotient of the Fig. 6 block products."""
        fwd = self.g_zoh() * self.g_c() * self.g_r() * self.g_a() * self.k_t * self.g_m()
        return fwd / (self.d_f() + self.g_m() * self.k_t * self.g_a() * self.k_b)

    def n_Dc(self) -> TransferFunction:
        """Eq. (12)/(C.2), corrected: g_B/g_A in V per motor-side Nm (improper, degree 4)."""
        t_s, t_r, tau_a = self.t_s, self.t_r, self.tau_a
        K = self.loop_gain
        num = [t_s * tau_a * t_r,
               2 * t_s * tau_a + t_s * t_r + 2 * tau_a * t_r,
               2 * t_s + 4 * tau_a + 2 * t_r,
               2 * t_s * K + 4,
               4 * K]
        den = [4 * self.k_c * self.k_r * self.k_a * self.k_t]
        return TransferFunction(num, den)

    def g_T(self) -> TransferFunction:
        """Eq. (C.3), corrected: k_n/(1 + tau_A s), motor torque tau_e* -> omega_m."""
        return TransferFunction([self.k_n], [self.tau_A, 1.0])

    def g_A_second_order(self) -> TransferFunction:
        """G_A without the ZOH, PWM and tau_a s^2 terms (the step before C.3)."""
        K = self.loop_gain
        return TransferFunction([self.k_n * self.k_t * K / self.h_c],
                                [self.tau_n, self.a + K * self.tau_n, K])

