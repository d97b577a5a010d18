"""The joint reference planner of Fig. 4: eqs. (3)-(8), (19)-(24), position form.

Per tick, from q, dq and the support forces (on the human, in the support frames)::

    x_hat_h_la = x_la - R_la delta(f^e_h_la)                           (22)
    x_d = x''_d + p,  dx_d = dx''_d + v,  xdd_d = xdd'_d + a           (21), (23)
    xdd_r = xdd_d - M_vd^-1 (R_la f^e_h_la - B_vd de - K_vd e)         (24)
    ddq_r = J^+ (xdd_r - dJ/dt dq) + N xi                              (24), (6), (8)

(p, v, a) filter x_hat_h_la; q_r, dq_r integrate ddq_r (semi-implicit Euler, clamped to
the joint ranges and dq_max).  Anti-windup, restart fade, soft start, bad input and
the compiled kernel: docs/design/planner.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from exo4_description.chain import SupportChain
from exo4_description.compiled import COMPILED
from exo4_description.errors import Exo4Error
from exo4_description.model import ExoModel
from numpy.typing import ArrayLike, NDArray

from .errors import ControlInputError, ParameterError
from .human_estimate import HumanMotionFilter, human_position_estimate
from .impedance import desired_position, reference_task_acceleration
from .nullspace import null_space_acceleration, null_space_torque, resolve_acceleration
from .params import PlannerParams
from .planner_kernel import (
    CONST_SIZE,
    HELD_AFTER,
    OUT_LAYOUT,
    OUT_SIZE,
    STATE_SIZE,
    is_rotation,
    planner_tick,
)

__all__ = ["Planner", "PlannerOutput"]

Vec = NDArray[np.float64]
BoolVec = NDArray[np.bool_]

_SHAPES = {"q_r": (4,), "dq_r": (4,), "ddq_r": (4,), "ddq_task": (4,), "ddq_null": (4,),
           "x_hat_h_la": (3,), "x_la": (3,), "x_d_la": (3,), "dx_hat_h_la": (3,),
           "ddx_hat_h_la": (3,), "e_la": (3,), "de_la": (3,), "xdd_r_la": (3,),
           "f_h_la": (3,), "tau_xi": (4,), "clamped": (4,)}


@dataclass(frozen=True)
class PlannerOutput:
    """One tick of the planner.  Vectors in base (3,) or per joint (4,), SI units."""

    q_r: Vec            # (4,) rad joint reference (for the position controller, eq. 18)
    dq_r: Vec           # (4,) rad/s
    ddq_r: Vec          # (4,) rad/s^2, eq. (24) (before the clamps)
    ddq_task: Vec       # (4,) rad/s^2, J^+ (xdd_r - dJ dq)
    ddq_null: Vec       # (4,) rad/s^2, N xi (J_v_la ddq_null = 0)
    x_hat_h_la: Vec     # (3,) m, eq. (22) raw estimate of the human contact
    dx_hat_h_la: Vec    # (3,) m/s, filter velocity of x_hat_h_la
    ddx_hat_h_la: Vec   # (3,) m/s^2, filter acceleration (eq. 23)
    x_la: Vec           # (3,) m, lower-arm support position
    x_d_la: Vec         # (3,) m, desired position (eq. 21, filtered estimate)
    e_la: Vec           # (3,) m
    de_la: Vec          # (3,) m/s
    xdd_r_la: Vec       # (3,) m/s^2, eq. (24) first line
    f_h_la: Vec         # (3,) N, R_la f^e_h_la, force on the human in base
    tau_xi: Vec         # (4,) Nm, eq. (6)
    sigma_min: float    # m, smallest singular value of J_v_la
    damped: bool        # True when the pseudo-inverse was damped (near-singular)
    clamped: BoolVec    # (4,) True where q_r or dq_r hit a limit this tick (the
    #                     joint ranges, dq_max, or the realizable reference)
    valid: bool         # False: inputs were bad, the last good reference is held

    def __post_init__(self) -> None:
        for name, shape in _SHAPES.items():
            value = getattr(self, name)
            if value.shape != shape:
                raise ControlInputError(f"PlannerOutput.{name}: expected shape {shape}, "
                                        f"got {value.shape}")
            value.setflags(write=False)

    @classmethod
    def _of_tick(cls, **fields: Any) -> PlannerOutput:
        """Built by `Planner.step` from arrays of known shapes: the fields are frozen but
        not re-checked (the per-tick checks cost ~10 % of the planner's tick)."""
        out = object.__new__(cls)
        out.__dict__.update(fields)
        for name in _SHAPES:
            fields[name].setflags(write=False)
        return out

    @classmethod
    def _of_buffer(cls, buf: Vec, clamped: BoolVec, **scalars: Any) -> PlannerOutput:
        """Built by `Planner.step` from planner_tick's packed output: the vector fields are
        views of `buf` (OUT_LAYOUT), frozen once with it."""
        buf.setflags(write=False)
        clamped.setflags(write=False)
        out = object.__new__(cls)
        out.__dict__.update({name: buf[sl] for name, sl in OUT_LAYOUT.items()}, **scalars)
        out.__dict__["clamped"] = clamped
        return out


class Planner:
    """Impedance + null-space reference planner (Fig. 4), one `step` per tick."""

    def __init__(self, model: ExoModel, params: PlannerParams, *, t_s: float,
                 restart_time: float = 0.0, soft_start_mass: float = 0.0,
                 soft_start_time: float = 0.0, kernel: bool | None = None):
        """kernel: each tick as one compiled call, `planner_kernel` (default: when numba
        is installed); False: the numpy code with pinocchio kinematics, its reference."""
        if not isinstance(params, PlannerParams):
            raise ParameterError(f"expected PlannerParams, got {type(params).__name__}")
        if not (math.isfinite(t_s) and t_s > 0):
            raise ParameterError(f"t_s: expected a sampling time > 0 s, got {t_s}")
        params.validate_for(t_s)
        self.model = model
        use_kernel = COMPILED if kernel is None else bool(kernel and COMPILED)
        self._chain = SupportChain(model) if use_kernel else None
        self._t_s = float(t_s)
        self._q_min = np.array(model.q_min)
        self._q_max = np.array(model.q_max)
        self._dq_max = np.array(model.rig.joints.dq_max)
        self._dq_max_list = self._dq_max.tolist()
        self._q_min_list = self._q_min.tolist()
        self._q_max_list = self._q_max.tolist()
        self._layout = type(params).layout()
        self._target = params
        self._p_from = params.pack()
        self._p_to = self._p_from.copy()
        self._p = self._p_from.copy()           # effective (blended) gains
        self._dp = np.zeros_like(self._p)
        self._blend_ticks = 0
        self._blend_k = 0
        g = self._layout
        self._m_vd = self._p[g["m_vd"]]
        self._b_vd = self._p[g["b_vd"]]
        self._k_vd = self._p[g["k_vd"]]
        self._k_hat = self._p[g["k_hat_s_la"]]
        self._i_travel = g["travel_la"].start
        self._i_k_stop = g["k_stop_la"].start
        self._k_f = self._p[g["k_f"]]
        self._f_hd = self._p[g["f_hd_ua"]]
        self._m_xi = self._p[g["m_xi"]]
        self._b_xi = self._p[g["b_xi"]]
        self._i_cut = g["human_acc_cutoff"].start
        self._i_lam = g["jacobian_damping"].start
        self._gidx = np.array([g[name].start for name in (
            "m_vd", "b_vd", "k_vd", "k_hat_s_la", "k_f", "f_hd_ua", "m_xi", "b_xi",
            "jacobian_damping", "travel_la", "k_stop_la")], dtype=np.int64)
        self._filter = HumanMotionFilter(params.human_acc_cutoff, t_s=self._t_s)
        self._zero3 = np.zeros(3)
        self._zero9 = np.zeros(9)
        self._zero4 = np.zeros(4)
        # The kernel's packed state and constants (planner_kernel): q_r and dq_r are views.
        self._state = np.zeros(STATE_SIZE)
        self._q_r = self._state[0:4]
        self._dq_r = self._state[4:8]
        self._q_r[:] = model.mid_range()
        self._const = np.zeros(CONST_SIZE)
        self._started = False                  # the first good tick resets from it
        self._needs_init = True
        self._last: PlannerOutput | None = None
        if not (math.isfinite(restart_time) and restart_time >= 0):
            raise ParameterError(f"restart_time: expected >= 0 s, got {restart_time}")
        self._restart_decay = math.exp(-self._t_s / restart_time) if restart_time > 0 else 0.0
        self._acc_w = 1.0                      # weight of ddq_r (restart fade)
        for name, value in (("soft_start_mass", soft_start_mass),
                            ("soft_start_time", soft_start_time)):
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"{name}: expected a finite value >= 0, got {value}")
        self._soft_mass = float(soft_start_mass)
        self._soft_ticks = int(math.ceil(soft_start_time / self._t_s))
        self._const[:13] = [*self._q_min, *self._q_max, *self._dq_max, self._t_s]
        self._const[13] = self._restart_decay
        self._const[14:] = self._filter.coefficients
        self._unused_out = np.zeros(OUT_SIZE)
        self._unused_clamped = np.zeros(4, dtype=np.bool_)
        if self._chain is not None:                  # compile (or load) the kernel now
            z4 = np.zeros(4)
            self._check_compiled(z4, z4, self._zero3, self._zero3, self._zero9)

    # -- properties -------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """s, sampling time."""
        return self._t_s

    @property
    def params(self) -> PlannerParams:
        """The target parameters (the last ones set)."""
        return self._target

    @property
    def effective_params(self) -> PlannerParams:
        """The gains in use now (between old and target while blending)."""
        return PlannerParams.unpack(self._p)

    @property
    def blending(self) -> bool:
        """True while a `set_params` blend is in progress."""
        return self._blend_k < self._blend_ticks

    @property
    def q_r(self) -> Vec:
        """(4,) rad present joint reference."""
        return self._q_r.copy()

    @property
    def dq_r(self) -> Vec:
        """(4,) rad/s present joint reference velocity."""
        return self._dq_r.copy()

    # -- commands ---------------------------------------------------------------------
    def reset(self, q: ArrayLike, dq: ArrayLike, *, soft: bool = False) -> None:
        """Start (or restart) from the measured state: q_r = q, dq_r = dq (clamped).

        soft: a restart after a stop, with the soft start (docs/design/planner.md)."""
        qv = _vector(q, 4, "q")
        dqv = _vector(dq, 4, "dq")
        if not (np.all(np.isfinite(qv)) and np.all(np.isfinite(dqv))):
            raise ControlInputError(f"Planner.reset: q and dq must be finite, got "
                                    f"q={qv.tolist()}, dq={dqv.tolist()}")
        self._dq_r[:] = np.clip(dqv, -self._dq_max, self._dq_max)
        self._q_r[:] = np.clip(qv, self._q_min, self._q_max)
        self._started = True
        self._needs_init = True
        self._last = None
        self._acc_w = 0.0 if self._restart_decay > 0.0 else 1.0
        if soft and self._soft_mass > 0.0 and self._soft_ticks > 0:
            self._soft_start()

    def _soft_start(self) -> None:
        """Desired mass at soft_start_mass (b_vd/m_vd kept), blended to the target."""
        g = self._layout
        target = self._target.pack()
        start = target.copy()
        m_t = target[g["m_vd"]]
        scale = np.maximum(self._soft_mass / m_t, 1.0)      # never lighter than set
        start[g["m_vd"]] = m_t * scale
        start[g["b_vd"]] = target[g["b_vd"]] * scale
        np.copyto(self._p, start)
        np.copyto(self._p_from, start)
        self._p_to = target
        np.subtract(self._p_to, self._p_from, out=self._dp)
        self._blend_ticks = self._soft_ticks
        self._blend_k = 0

    def set_params(self, params: PlannerParams, *, blend_time: float) -> None:
        """Move every gain linearly to `params` over blend_time seconds (0 = at once)."""
        if not isinstance(params, PlannerParams):
            raise ParameterError(f"expected PlannerParams, got {type(params).__name__}")
        if not (math.isfinite(blend_time) and blend_time >= 0):
            raise ParameterError(f"blend_time: expected >= 0 s, got {blend_time}")
        params.validate_for(self._t_s)
        self._target = params
        np.copyto(self._p_from, self._p)
        self._p_to = params.pack()
        np.subtract(self._p_to, self._p_from, out=self._dp)
        self._blend_ticks = int(math.ceil(blend_time / self._t_s))
        self._blend_k = 0
        if self._blend_ticks == 0:
            np.copyto(self._p, self._p_to)
            self._set_cutoff()

    def _advance_blend(self) -> None:
        self._blend_k += 1
        alpha = min(self._blend_k / self._blend_ticks, 1.0)
        np.multiply(self._dp, alpha, out=self._p)
        self._p += self._p_from
        if alpha >= 1.0:
            np.copyto(self._p, self._p_to)
        if self._dp[self._i_cut] != 0.0:
            self._set_cutoff()

    def _set_cutoff(self) -> None:
        self._filter.set_cutoff(float(self._p[self._i_cut]))
        self._const[14:] = self._filter.coefficients

    # -- the tick ---------------------------------------------------------------------
    def step(self, q: ArrayLike, dq: ArrayLike, f_e_ua: ArrayLike, f_e_la: ArrayLike, *,
             x_ext_la: ArrayLike | None = None, dx_ext_la: ArrayLike | None = None,
             ddx_ext_la: ArrayLike | None = None,
             limited: ArrayLike | None = None) -> PlannerOutput:
        """One tick of eq. (24) and the integration to q_r, dq_r.

        q (4,) rad, dq (4,) rad/s; f_e_ua, f_e_la (3,) N measured forces on the human
        in upper_arm_support / lower_arm_support.  x_ext_la, dx_ext_la, ddx_ext_la: the
        external desired position x''_d_la (m), its velocity (m/s) and the external
        acceleration xdd'_d_la (m/s^2), in base; zero (transparency) by default.
        limited (4,): per joint +1 / -1 / 0, the direction its command was limited in at
        the last applied tick (docs/design/planner.md); None = no joint limited.
        """
        qv = _vector(q, 4, "q")
        dqv = _vector(dq, 4, "dq")
        fua = _vector(f_e_ua, 3, "f_e_ua")
        fla = _vector(f_e_la, 3, "f_e_la")
        xe = self._zero3 if x_ext_la is None else _vector(x_ext_la, 3, "x_ext_la")
        dxe = self._zero3 if dx_ext_la is None else _vector(dx_ext_la, 3, "dx_ext_la")
        ddxe = self._zero3 if ddx_ext_la is None else _vector(ddx_ext_la, 3, "ddx_ext_la")
        lim = self._zero4 if limited is None else np.sign(_vector(limited, 4, "limited"))
        if self._chain is not None:
            ext = self._zero9 if x_ext_la is None and dx_ext_la is None \
                and ddx_ext_la is None else np.concatenate((xe, dxe, ddxe))
            return self._step_compiled(qv, dqv, fua, fla, ext, lim)
        # v.v is finite exactly when every element of v is (squares cannot give inf - inf).
        if not math.isfinite(float(qv @ qv) + float(dqv @ dqv) + float(fua @ fua)
                             + float(fla @ fla) + float(xe @ xe) + float(dxe @ dxe)
                             + float(ddxe @ ddxe)):
            return self._hold()
        try:
            kin = self.model.kinematics(qv, dqv)
        except Exo4Error:
            return self._hold()
        x_la, R, J, dJdq_la, Je_v_ua = (kin.x_la, kin.R_la, kin.J_v_la, kin.dJdq_la,
                                        kin.Je_v_ua)
        if not is_rotation(R):
            return self._hold()
        if not self._started:
            # Never reset: start from this measured state rather than from mid-range.
            self.reset(qv, dqv)
        if self.blending:
            self._advance_blend()

        # Eq. (22) and the x_hat_h filter.
        f_h = R @ fla                                        # (3,) N in base
        x_hat = human_position_estimate(x_la, R, fla, self._k_hat,
                                        travel=float(self._p[self._i_travel]),
                                        k_stop=float(self._p[self._i_k_stop]))
        if not math.isfinite(float(x_hat @ x_hat)):
            return self._hold()
        dx_la = J @ dqv
        if self._needs_init:
            self._filter.reset(x_hat, dx_la)
            self._needs_init = False
        p, v, a = self._filter.step(x_hat)

        # Eqs. (21), (23), (24): impedance law in the linear task space.
        x_d = desired_position(xe, p)
        e = x_d - x_la
        de = dxe + v - dx_la
        xdd_r = reference_task_acceleration(ddxe + a, f_h, e, de, self._m_vd, self._b_vd,
                                            self._k_vd)

        # Eqs. (6), (8): upper-arm force control in the null space.
        tau_xi = null_space_torque(Je_v_ua, self._k_f, self._f_hd, fua)
        xi = null_space_acceleration(tau_xi, dqv, self._m_xi, self._b_xi)

        # Eq. (24): resolution with the exact projector (see nullspace.resolve).
        lam = float(self._p[self._i_lam])
        ddq_task, ddq_null, sigma_min = resolve_acceleration(J, xdd_r - dJdq_la, xi,
                                                             damping=lam)
        ddq_r = ddq_task + ddq_null
        if not math.isfinite(float(ddq_r @ ddq_r)):
            return self._hold()
        if self._acc_w < 1.0:
            ddq_r *= self._acc_w
            self._acc_w = 1.0 - (1.0 - self._acc_w) * self._restart_decay
            if self._acc_w > 1.0 - 1e-9:
                self._acc_w = 1.0

        # Position form: semi-implicit Euler, clamped, realizable (scalar loop: 4 joints).
        T = self._t_s
        q_list, dq_list, flags = [], [], []
        for qr, dqr, acc, vmax, lo, hi, sc, dqj in zip(
                self._q_r.tolist(), self._dq_r.tolist(), ddq_r.tolist(), self._dq_max_list,
                self._q_min_list, self._q_max_list, lim.tolist(), dqv.tolist(), strict=True):
            w = dqr + T * acc
            flag = abs(w) > vmax
            w = min(max(w, -vmax), vmax)
            if sc != 0.0 and sc * (w - dqj) > 0.0:
                w, flag = dqj, True         # the realizable reference (docs/design/planner.md)
            x = qr + T * w
            if x < lo:
                x, flag = lo, True
                w = max(w, 0.0)
            elif x > hi:
                x, flag = hi, True
                w = min(w, 0.0)
            q_list.append(x)
            dq_list.append(w)
            flags.append(flag)
        q_new = np.array(q_list)
        dq_new = np.array(dq_list)
        clamped = np.array(flags)
        self._q_r[:] = q_list
        self._dq_r[:] = dq_list

        out = PlannerOutput._of_tick(
            q_r=q_new, dq_r=dq_new, ddq_r=ddq_r, ddq_task=ddq_task, ddq_null=ddq_null,
            x_hat_h_la=x_hat, dx_hat_h_la=v, ddx_hat_h_la=a, x_la=x_la, x_d_la=x_d, e_la=e,
            de_la=de, xdd_r_la=xdd_r, f_h_la=f_h, tau_xi=tau_xi, sigma_min=sigma_min,
            damped=bool(sigma_min < 2.0 * lam), clamped=clamped, valid=True)
        self._last = out
        return out

    def _step_compiled(self, q: Vec, dq: Vec, f_ua: Vec, f_la: Vec, ext: Vec,
                       limited: Vec) -> PlannerOutput:
        """`step` as one `planner_tick` (a check-only call first while resetting or
        blending, which stay here, so that both happen only on a good tick)."""
        ch = self._chain
        assert ch is not None
        if not self._started or self.blending:
            if not self._check_compiled(q, dq, f_ua, f_la, ext):
                return self._hold()
            if not self._started:
                self.reset(q, dq)
            if self.blending:
                self._advance_blend()
        out = np.empty(OUT_SIZE)
        clamped = np.empty(4, dtype=np.bool_)
        code, sigma_min, acc_w = planner_tick(
            q, dq, f_ua, f_la, ext, ch.const, ch.frame_joint, ch.work, self._p, self._gidx,
            self._const, self._state, out, clamped, self._needs_init, self._acc_w, False,
            limited)
        if code:
            if code == HELD_AFTER:
                self._needs_init = False
            return self._hold()
        self._needs_init = False
        self._acc_w = acc_w
        result = PlannerOutput._of_buffer(
            out, clamped, sigma_min=sigma_min,
            damped=bool(sigma_min < 2.0 * self._p[self._i_lam]), valid=True)
        self._last = result
        return result

    def _check_compiled(self, q: Vec, dq: Vec, f_ua: Vec, f_la: Vec, ext: Vec) -> bool:
        """True when `planner_tick` would not hold before changing anything."""
        ch = self._chain
        assert ch is not None
        code, _, _ = planner_tick(q, dq, f_ua, f_la, ext, ch.const, ch.frame_joint, ch.work,
                                  self._p, self._gidx, self._const, self._state,
                                  self._unused_out, self._unused_clamped, False, 1.0, True,
                                  self._zero4)
        return code == 0

    def _hold(self) -> PlannerOutput:
        """The last good reference, at rest, flagged invalid."""
        self._dq_r.fill(0.0)
        last = self._last
        z3, z4 = np.zeros(3), np.zeros(4)
        if last is None:
            x3 = {name: z3.copy() for name in ("x_hat_h_la", "x_la", "x_d_la")}
            sigma, damped = 0.0, False
        else:
            x3 = {name: getattr(last, name).copy() for name in ("x_hat_h_la", "x_la", "x_d_la")}
            sigma, damped = last.sigma_min, last.damped
        return PlannerOutput(
            q_r=self._q_r.copy(), dq_r=z4.copy(), ddq_r=z4.copy(), ddq_task=z4.copy(),
            ddq_null=z4.copy(), dx_hat_h_la=z3.copy(), ddx_hat_h_la=z3.copy(), e_la=z3.copy(),
            de_la=z3.copy(), xdd_r_la=z3.copy(), f_h_la=z3.copy(), tau_xi=z4.copy(),
            sigma_min=sigma, damped=damped, clamped=np.zeros(4, dtype=bool), valid=False,
            **x3)


def _vector(value: ArrayLike, n: int, name: str) -> Vec:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise ControlInputError(f"Planner.{name}: expected shape ({n},), got {arr.shape}")
    return arr

