"""The per-joint current loop: DOB-based DLTC for n CCDC drives, eqs. (10)-(18), (25).

One `step(tau_L, dq, q_r, q)` per tick t_s gives the current reference i_r in V::

    tau_Lm = tau_L/eta,  omega_m = eta dq,  tau_r = c(z) eta (q_r - q)       (18), (25)
    dob_dltc:  i_r = N_Dc_f(z) tau_Lm + (h_c/k_t) tau_e*,  tau_e* = tau_r - d_hat
    sltc:      i_r = (h_c/k_t) (q_Dc(z) tau_Lm + tau_r)
    none:      i_r = (h_c/k_t) tau_r
    i_r saturated at +/- v_c_max

Modes, bumpless switching, restart fades and discretisation: docs/design/current_loop.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from exo4_description.validate import all_finite
from numpy.typing import ArrayLike, NDArray

from exo4_description import DriveParams

from .dltc import DynamicLoadTorqueCompensator, q_dc
from .dob import DisturbanceObserver
from .drive_model import DriveModel
from .errors import ControlInputError, ParameterError
from .filterbank import FilterBank
from .kernels import COMPILED, MODE_IDS, current_loop_tick, warm_up
from .params import MODES, CurrentLoopParams
from .position_control import LeadDesign, PositionController
from .transfer_function import TransferFunction

__all__ = ["CurrentLoop"]

Vec = NDArray[np.float64]
BoolVec = NDArray[np.bool_]


class CurrentLoop:
    """DOB-based DLTC current loop of eq. (25) for n drives (n = 4 on the rig)."""

    def __init__(self, drives: Sequence[DriveParams], params: CurrentLoopParams, *,
                 t_s: float, soft_start_time: float = 0.0, kernel: bool | None = None):
        """kernel: run ticks as one compiled call (default: when numba is installed);
        False = the numpy reference path."""
        if not isinstance(params, CurrentLoopParams):
            raise ParameterError(f"expected CurrentLoopParams, got {type(params).__name__}")
        if len(drives) == 0:
            raise ParameterError("CurrentLoop: need at least one drive")
        self._t_s = float(t_s)
        if not (math.isfinite(soft_start_time) and soft_start_time >= 0):
            raise ParameterError(f"soft_start_time: expected a finite value >= 0 s, got "
                                 f"{soft_start_time}")
        self._soft_decay = 0.0 if soft_start_time == 0 else \
            math.exp(-self._t_s / soft_start_time)
        self.models = tuple(DriveModel.from_params(d, t_s=self._t_s) for d in drives)
        n = len(self.models)
        self._n = n
        self._eta = np.array([m.eta for m in self.models])
        self._inv_eta = 1.0 / self._eta
        self._hk = np.array([m.sltc_gain for m in self.models])     # V/Nm, h_c/k_t
        self._inv_hk = 1.0 / self._hk
        self._v_max = np.array([m.v_c_max for m in self.models])
        self._neg_v_max = -self._v_max
        # Inputs, rows tau_L, dq, q_r, q: the new sample and the last good values.
        self._raw = np.zeros((4, n))
        self._good = np.zeros((4, n))
        self._fin = np.ones((4, n), dtype=bool)
        self._tau_L, self._dq, self._q_r, self._q = self._good
        # The banks' inputs x = [tau_Lm, e_m, omega_m] = S @ good.ravel(): one product.
        S = np.zeros((3 * n, 4 * n))
        idx = np.arange(n)
        S[idx, idx] = self._inv_eta                    # tau_Lm = tau_L/eta
        S[n + idx, 2 * n + idx] = self._eta            # e_m = eta (q_r - q)
        S[n + idx, 3 * n + idx] = -self._eta
        S[2 * n + idx, n + idx] = self._eta            # omega_m = eta dq
        self._S = S
        self._x = np.zeros(3 * n)
        self._y = np.zeros(3 * n)
        self._tau_Lm, self._e_m, self._omega = self._x[:n], self._x[n:2 * n], self._x[2 * n:]
        self._i_dltc, self._tau_r, self._g_o_omega = (self._y[:n], self._y[n:2 * n],
                                                      self._y[2 * n:])
        self._q_o_tau = np.zeros(n)
        self._tau_Lf = np.zeros(n)                # Nm motor side, q_Dc tau_Lm (SLTC)
        self._d_hat = np.zeros(n)
        self._i_cmd = np.zeros(n)
        self._i_out = np.zeros(n)
        self._tau_app = np.zeros(n)
        self._bump = np.zeros(n)
        self._valid = np.ones(n, dtype=bool)
        self._saturated = np.zeros(n, dtype=bool)
        self._has_output = False
        self._needs_init = True
        self._transfer_pending = False
        self._tau_hold_m = np.zeros(n)            # Nm motor side, restart load torque
        self._hold_w = 0.0                        # its weight in the cross-fade
        self._hold_mask = np.zeros(n, dtype=bool)
        self._hold_step = np.zeros(n)
        self._kernel = COMPILED if kernel is None else bool(kernel and COMPILED)
        if self._kernel:
            warm_up()        # compile (or load from the cache) now, not in the first tick
        self._build(params)

    # -- construction ---------------------------------------------------------------
    def _build(self, params: CurrentLoopParams) -> None:
        omega_n = np.array([m.omega_n for m in self.models])
        params.validate_for(self._t_s, omega_n)
        self._params = params
        self._mode = params.mode
        self.dltc = DynamicLoadTorqueCompensator(self.models, params.omega_c, t_s=self._t_s)
        self.dob = DisturbanceObserver(self.models, params.omega_oc_per_omega_n * omega_n,
                                       t_s=self._t_s)
        self.position = PositionController(self.models, bandwidth=params.position_bandwidth,
                                           phase_margin_deg=params.position_phase_margin_deg,
                                           t_s=self._t_s,
                                           load_inertia=(params.position_load_inertia
                                                         if any(params.position_load_inertia)
                                                         else None),     # all 0: drive alone
                                           rolloff=params.position_rolloff)
        # One bank for everything fed by measurements (N_Dc_f, c, Q_o G_T^-1), run in a
        # single DF2T step; the Q_o on the applied torque is the DOB's own strictly
        # proper bank, updated after the saturation.
        self._bank = FilterBank.from_transfer_functions(
            self.dltc.discrete + self.position.discrete + self.dob.g_o_discrete)
        self._q_o_bank = self.dob.torque_bank
        # --- SLTC (Fig. 11): q_Dc on tau_Lm, for the static gain h_c/k_t (dltc docstring).
        self._sltc_bank = FilterBank.from_transfer_functions(self.dltc.filter_discrete)
        self._inv_k_n = np.array([1.0 / m.k_n for m in self.models])
        T = params.mode_transfer_time
        self._bump_decay = 0.0 if T == 0 else math.exp(-self._t_s / T)
        self._restart_decay = self._bump_decay   # of the running restart fade
        self._soft_fade_dob = False
        b, q = self._bank, self._q_o_bank
        self._kernel_arrays = (b._b0, b._b1, b._a1, b._z, q._b1, q._a1, q._z)
        sb = self._sltc_bank
        self._sltc_arrays = (sb._b0, sb._b1, sb._a1, sb._z)

    # -- properties -------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of drives."""
        return self._n

    @property
    def t_s(self) -> float:
        """s, sampling time."""
        return self._t_s

    @property
    def params(self) -> CurrentLoopParams:
        """The parameters in use (mode included)."""
        return self._params

    @property
    def mode(self) -> str:
        """dob_dltc | sltc | none."""
        return self._mode

    @property
    def saturated(self) -> BoolVec:
        """(n,) True where the last i_r hit +/- v_c_max."""
        return self._saturated.copy()

    @property
    def input_valid(self) -> BoolVec:
        """(n,) False where the last step had a non-finite input for that joint."""
        return self._valid.copy()

    @property
    def d_hat(self) -> Vec:
        """(n,) Nm motor side, the last DOB estimate (eq. 15)."""
        return self._d_hat.copy()

    @property
    def tau_r(self) -> Vec:
        """(n,) Nm motor side, the last position-controller torque (eq. 18)."""
        return self._tau_r.copy()

    @property
    def i_dltc(self) -> Vec:
        """(n,) V, the last DLTC term N_Dc_f tau_Lm."""
        return self._i_dltc.copy()

    @property
    def designs(self) -> tuple[LeadDesign, ...]:
        """The c(s) gains of every joint."""
        return self.position.designs

    @property
    def omega_oc(self) -> Vec:
        """(n,) rad/s DOB filter cut-offs."""
        return self.dob.omega_oc.copy()

    # -- transfer functions (for tests and figures) -------------------------------------
    def transfer_functions(self, joint: int) -> dict[str, TransferFunction]:
        """Continuous g_A, g_B, g_T, n_Dc, q_Dc, N_Dc_f, q_o, g_o, c of one joint."""
        m = self.models[joint]
        return {"g_A": m.g_A(), "g_B": m.g_B(), "g_T": m.g_T(), "n_Dc": m.n_Dc(),
                "q_Dc": q_dc(self._params.omega_c), "N_Dc_f": self.dltc.continuous[joint],
                "q_o": self.dob.q_o[joint], "g_o": self.dob.g_o[joint],
                "c": self.position.continuous[joint]}

    def discrete_filters(self, joint: int) -> dict[str, TransferFunction]:
        """The discrete filters actually run: N_Dc_f, g_o (Tustin), q_o (ZOH), c (Tustin),
        q_Dc (Tustin, the SLTC's input filter)."""
        return {"N_Dc_f": self.dltc.discrete[joint], "g_o": self.dob.g_o_discrete[joint],
                "q_o": self.dob.q_o_discrete[joint], "c": self.position.discrete[joint],
                "q_Dc": self.dltc.filter_discrete[joint]}

    # -- commands ---------------------------------------------------------------------
    def reset(self, q: ArrayLike, tau_hold: ArrayLike | None = None, *,
              soft: bool = False) -> None:
        """Re-initialise from the measured state: filters start in steady state next step.

        tau_hold (n,) Nm at the output shaft, optional: the load torque the compensators
        start from instead of the measured one, cross-faded to the measurement (module
        docstring).  A non-finite element is ignored (that joint starts from tau_L).
        soft: a restart after a stop; the fade runs with soft_start_time instead of
        mode_transfer_time (when the constructor was given one).
        """
        qv = self._vector(q, "q")
        self._restart_decay = self._soft_decay if soft and self._soft_decay > 0.0 \
            else self._bump_decay
        self._soft_fade_dob = soft and self._soft_decay > 0.0
        if tau_hold is None:
            self._hold_w = 0.0
        else:
            th = self._vector(tau_hold, "tau_hold")
            fin = np.isfinite(th)
            self._tau_hold_m[:] = np.where(fin, th, 0.0) * self._inv_eta
            self._hold_mask = fin
            self._hold_w = 1.0       # also fades c(z) in (`step`), even if no joint holds
        np.copyto(self._q, qv, where=np.isfinite(qv))
        np.copyto(self._q_r, self._q)
        self._tau_L.fill(0.0)
        self._dq.fill(0.0)
        self._bump.fill(0.0)
        self._saturated.fill(False)
        self._needs_init = True
        self._transfer_pending = False
        self._has_output = False

    def set_mode(self, mode: str) -> None:
        """Switch dob_dltc | sltc | none bumplessly (docs/design/current_loop.md)."""
        if mode not in MODES:
            raise ParameterError(f"current_loop.mode: expected one of {MODES}, got {mode!r}")
        if mode == self._mode:
            return
        self._mode = mode
        self._params = _replace(self._params, mode=mode)
        self._transfer_pending = self._has_output

    def set_params(self, params: CurrentLoopParams) -> None:
        """Rebuild the filters for new design parameters, bumplessly (filters restart in
        steady state of the next inputs; the step in i_r is faded out)."""
        if not isinstance(params, CurrentLoopParams):
            raise ParameterError(f"expected CurrentLoopParams, got {type(params).__name__}")
        self._build(params)
        self._needs_init = True
        self._transfer_pending = self._has_output

    # -- the tick ---------------------------------------------------------------------
    def _vector(self, value: ArrayLike, name: str) -> Vec:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (self._n,):
            raise ControlInputError(f"CurrentLoop.{name}: expected shape ({self._n},), "
                                    f"got {arr.shape}")
        return arr

    def step(self, tau_L: ArrayLike, dq: ArrayLike, q_r: ArrayLike, q: ArrayLike) -> Vec:
        """(n,) V, i_r for load torques tau_L (Nm, output shaft), dq (rad/s), q_r, q (rad)."""
        raw, good, fin = self._raw, self._good, self._fin
        raw[0] = self._vector(tau_L, "tau_L")
        raw[1] = self._vector(dq, "dq")
        raw[2] = self._vector(q_r, "q_r")
        raw[3] = self._vector(q, "q")
        if self._kernel and not self._needs_init:
            b0, b1, a1, z, qb1, qa1, qz = self._kernel_arrays
            self._hold_w, bad = current_loop_tick(
                raw, good, fin, self._valid, self._S, self._x, self._y, self._tau_hold_m,
                self._hold_mask, self._hold_w, self._bump_decay, b0, b1, a1, z, qb1, qa1, qz,
                self._d_hat, self._i_cmd, self._i_out, self._tau_app, self._bump,
                self._saturated, self._hk, self._inv_hk, self._v_max, MODE_IDS[self._mode],
                self._transfer_pending, *self._sltc_arrays, self._tau_Lf, self._restart_decay,
                self._soft_fade_dob)
            if bad:
                self._needs_init = True
            self._transfer_pending = False
            self._has_output = True
            return self._i_out.copy()
        np.isfinite(raw, out=fin)
        np.copyto(good, raw, where=fin)
        np.all(fin, axis=0, out=self._valid)
        np.matmul(self._S, good.ravel(), out=self._x)
        w = self._hold_w                     # restart weight: tau_hold in, c(z) out
        if w > 0.0:
            tau, step = self._tau_Lm, self._hold_step
            np.subtract(self._tau_hold_m, tau, out=step)
            step *= w
            np.add(tau, step, out=tau, where=self._hold_mask)
            self._hold_w = 0.0 if w < 1e-9 else w * self._restart_decay
        if self._needs_init:
            self._bank.set_steady(self._x)
            self._q_o_bank.set_steady(self._omega * self._inv_k_n)
            self._sltc_bank.set_steady(self._tau_Lm)
            self._needs_init = False
        self._bank.step(self._x, self._y)
        self._sltc_bank.step(self._tau_Lm, self._tau_Lf)
        if w > 0.0 and self._restart_decay > 0.0:
            self._tau_r *= 1.0 - w
        d = self._d_hat
        np.subtract(self._g_o_omega, self._q_o_bank.output(self._q_o_tau), out=d)  # (15)
        if w > 0.0 and self._restart_decay > 0.0 and self._soft_fade_dob:
            d *= 1.0 - w
        i = self._i_cmd
        if self._mode == "dob_dltc":
            np.subtract(self._tau_r, d, out=i)
            i *= self._hk
            i += self._i_dltc
        elif self._mode == "sltc":
            np.add(self._tau_r, self._tau_Lf, out=i)
            i *= self._hk
        else:
            np.multiply(self._tau_r, self._hk, out=i)
        if self._transfer_pending:
            np.subtract(self._i_out, i, out=self._bump)
            self._transfer_pending = False
        if self._bump_decay > 0.0:
            i += self._bump
            self._bump *= self._bump_decay
        else:
            self._bump.fill(0.0)
        out = self._i_out
        np.minimum(i, self._v_max, out=out)
        np.maximum(out, self._neg_v_max, out=out)
        np.not_equal(out, i, out=self._saturated)
        if not all_finite(out):
            # Cannot happen with finite inputs and stable filters; never emit NaN anyway.
            bad = ~np.isfinite(out)
            out[bad] = 0.0
            self._saturated[bad] = False
            self._valid[bad] = False
            self._needs_init = True
        # The DOB sees the torque applied beyond the DLTC term (after saturation).
        np.subtract(out, self._i_dltc, out=self._tau_app)
        self._tau_app *= self._inv_hk
        self._q_o_bank.update(self._tau_app)
        self._has_output = True
        return out.copy()


def _replace(params: CurrentLoopParams, **changes: Any) -> CurrentLoopParams:
    from dataclasses import replace
    return replace(params, **changes)
