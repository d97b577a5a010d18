"""Frozen, validated parameter objects of the planner and the current loop.

`PlannerParams.from_rig(rig)` and `CurrentLoopParams.from_rig(rig)` build the
defaults from config/rig.yaml (`planner`, `current_loop`).  Every constructor checks
lengths, finiteness and signs and raises `ParameterError` (a `ControlError`) with
the field, the rule and the value.  Checks that need the sampling time (cut-offs
below the Nyquist rate) are done by `validate_for(t_s)`, which the cores call.

Run-time changes are blended, not stepped: `PlannerParams.pack()` flattens the
gains into one vector, and the planner interpolates linearly between two packed
vectors over the blend time (`blend`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Self

import numpy as np
from exo4_description.params import check_fields, param
from numpy.typing import ArrayLike, NDArray

from exo4_description import RigConfig
from exo4_description import params as declared

from .errors import ParameterError

__all__ = ["PlannerParams", "CurrentLoopParams", "MODES", "blend"]

Vec = NDArray[np.float64]
MODES = ("dob_dltc", "sltc", "none")


def _scalar(value: Any, name: str, rule: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(x):
        raise ParameterError(f"{name}: expected a finite number, got {x}")
    if (rule == "> 0" and x <= 0) or (rule == ">= 0" and x < 0):
        raise ParameterError(f"{name}: must be {rule}, got {x}")
    return x


def _nyquist(t_s: float) -> float:
    if not (math.isfinite(t_s) and t_s > 0):
        raise ParameterError(f"t_s: expected a sampling time > 0 s, got {t_s}")
    return math.pi / t_s


@dataclass(frozen=True)
class PlannerParams:
    """Gains of the planner, eqs. (4), (6), (8), (22)-(24), each declared once (`param`).

    Vectors are per task axis (3,) in base, or per joint (4,).
    """

    m_vd: Vec = param(shape=3, unit="kg", rig="planner.m_vd", rule="> 0", bounds=(1e-3, 1e3),
                      runtime=True, description="desired mass M_vd of the lower-arm support "
                      "impedance, eq. (4), per base axis")
    b_vd: Vec = param(shape=3, unit="N s/m", rig="planner.b_vd", rule=">= 0",
                      bounds=(0.0, 1e5), runtime=True, description="desired damping B_vd "
                      "per base axis, eq. (4) (rig.yaml: b_vd_per_m_vd m_vd)")
    k_vd: Vec = param(shape=3, unit="N/m", rig="planner.k_vd", rule=">= 0", bounds=(0.0, 1e6),
                      runtime=True, description="desired stiffness K_vd per base axis, "
                      "eq. (4)")
    k_hat_s_la: Vec = param(shape=3, unit="N/m", rig="planner.k_hat_s_la", rule="> 0",
                            bounds=(1.0, 1e6), runtime=True, description="stiffness estimate "
                            "K_hat_s_la of the lower-arm support springs, eq. (22), per axis "
                            "of lower_arm_support")
    k_f: Vec = param(shape=3, unit="N/N", rig="planner.k_f", rule=">= 0", bounds=(0.0, 1e3),
                     runtime=True, description="upper-arm force controller gain K_f, eq. (6)")
    f_hd_ua: Vec = param(shape=3, unit="N", rig="planner.f_hd_ua", bounds=(-500.0, 500.0),
                         runtime=True, description="desired upper-arm force f_hd_ua, eq. (6), "
                         "in upper_arm_support")
    m_xi: Vec = param(shape=4, unit="kg m^2", rig="planner.m_xi", rule="> 0",
                      bounds=(1e-5, 1e3), runtime=True, description="null-space mass M_xi "
                      "of eq. (8) per joint")
    b_xi: Vec = param(shape=4, unit="N m s/rad", rig="planner.b_xi", rule=">= 0",
                      bounds=(0.0, 1e4), runtime=True, description="null-space damping B_xi "
                      "of eq. (8) per joint")
    human_acc_cutoff: float = param(unit="rad/s", rig="planner.human_acc_cutoff", rule="> 0",
                                    bounds=(0.1, math.inf), below_nyquist=True, runtime=True,
                                    description="cut-off of the x_hat_h_la velocity/"
                                    "acceleration filter, eq. (23), below pi/t_s")
    jacobian_damping: float = param(unit="m", rig="planner.jacobian_damping", rule="> 0",
                                    bounds=(1e-6, 1.0), runtime=True, description="damped "
                                    "least-squares lambda of J_v_la^+ near singularities")

    def __post_init__(self) -> None:
        check_fields(self, ParameterError, "planner")

    @classmethod
    def from_rig(cls, rig: RigConfig, **overrides: Any) -> PlannerParams:
        """Defaults from rig.yaml `planner` (b_vd = b_vd_per_m_vd m_vd), with overrides."""
        return declared.from_rig(cls, rig, ParameterError, "planner", **overrides)

    def validate_for(self, t_s: float) -> None:
        """Raise ParameterError if the filter cut-off is at or above the Nyquist rate."""
        nyq = _nyquist(t_s)
        if self.human_acc_cutoff >= nyq:
            raise ParameterError(
                f"planner.human_acc_cutoff: {self.human_acc_cutoff} rad/s is at or above the "
                f"Nyquist rate pi/t_s = {nyq:.1f} rad/s")

    # -- packing for blending --------------------------------------------------------
    @classmethod
    def layout(cls) -> dict[str, slice]:
        """Where each field sits in `pack()`."""
        return declared.layout(cls)

    def pack(self) -> Vec:
        """All gains as one flat vector (see `layout`)."""
        return declared.pack(self)

    @classmethod
    def unpack(cls, vector: ArrayLike) -> Self:
        """Inverse of `pack` (validates)."""
        return declared.unpack(cls, vector)


def blend(start: PlannerParams, end: PlannerParams, alpha: float) -> PlannerParams:
    """(1 - alpha) start + alpha end, alpha clipped to [0, 1] (validated result)."""
    a = min(max(float(alpha), 0.0), 1.0)
    return type(start).unpack((1.0 - a) * start.pack() + a * end.pack())


@dataclass(frozen=True)
class CurrentLoopParams:
    """Design choices of the current loop, eqs. (13), (17), (18), (25).

    `VALID` declares the ranges over which the discretised loops are verified stable
    (exo4_control/test/test_ctl_stability.py); `validate_for` refuses values outside
    them and any cut-off at or above the Nyquist rate.
    """

    mode: str = "dob_dltc"                 # dob_dltc | sltc | none
    omega_c: float = 314.16                # rad/s DLTC filter cut-off, eq. (13)
    omega_oc_per_omega_n: float = 0.2      # omega_oc / omega_n, eq. (17), Sec. 4.3.1
    position_bandwidth: float = 62.8       # rad/s crossover of c(s), eq. (18)
    position_phase_margin_deg: float = 60.0  # deg
    # kg m^2 per drive at the output: the link inertia c(s) is designed for, on top of the
    # drive's own (eq. 18); () or all zeros = none, the paper's design on g_f = g_T/s alone
    # (then any number of drives; otherwise one value per drive).
    position_load_inertia: tuple[float, ...] = ()
    # rad/s roll-off pole of c(s) (exo4_control.position_control), 0 = none as in eq. (18);
    # otherwise above position_bandwidth and below the Nyquist rate.
    position_rolloff: float = 0.0
    # ASSUMPTION (not in rig.yaml): a mode change's step in i_r is faded out over this
    # time constant (bumpless transfer).
    mode_transfer_time: float = field(default=0.05)  # s

    # Ranges verified by the stability tests (at t_s = 1 ms; fractions of the Nyquist
    # rate where that is what limits them).  (low, high), inclusive.  omega_c's upper
    # end is a fraction of the Nyquist rate (1000 rad/s = 0.32 pi/t_s at 1 ms) and
    # scales with it at other t_s (`SCALES_WITH_NYQUIST`).
    VALID: ClassVar[dict[str, tuple[float, float]]] = {
        "omega_c": (10.0, 1000.0),                  # rad/s
        "omega_oc_per_omega_n": (0.02, 20.0),
        "position_bandwidth": (2.0, 200.0),         # rad/s
        "position_phase_margin_deg": (30.0, 80.0),  # deg
    }
    SCALES_WITH_NYQUIST: ClassVar[tuple[str, ...]] = ("omega_c",)
    VALID_AT_T_S: ClassVar[float] = 1e-3        # s, the t_s the VALID figures are for

    @classmethod
    def valid_range(cls, name: str, t_s: float) -> tuple[float, float]:
        """VALID[name] at the sampling time t_s (upper end scaled where it is a share of
        the Nyquist rate)."""
        low, high = cls.VALID[name]
        if name in cls.SCALES_WITH_NYQUIST:
            high *= cls.VALID_AT_T_S / t_s
        return low, high

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError(f"current_loop.mode: expected one of {MODES}, got {self.mode!r}")
        for name in ("omega_c", "omega_oc_per_omega_n", "position_bandwidth",
                     "position_phase_margin_deg"):
            object.__setattr__(self, name, _scalar(getattr(self, name),
                                                   f"current_loop.{name}", "> 0"))
        if isinstance(self.position_load_inertia, str | bytes) or not hasattr(
                self.position_load_inertia, "__iter__"):
            raise ParameterError("current_loop.position_load_inertia: expected one number per "
                                 f"drive, got {self.position_load_inertia!r}")
        object.__setattr__(self, "position_load_inertia", tuple(
            _scalar(v, "current_loop.position_load_inertia", ">= 0")
            for v in self.position_load_inertia))
        object.__setattr__(self, "mode_transfer_time",
                           _scalar(self.mode_transfer_time, "current_loop.mode_transfer_time",
                                   ">= 0"))
        object.__setattr__(self, "position_rolloff",
                           _scalar(self.position_rolloff, "current_loop.position_rolloff",
                                   ">= 0"))

    @classmethod
    def from_rig(cls, rig: RigConfig, *, design: str | None = None,
                 **overrides: Any) -> CurrentLoopParams:
        """Defaults from rig.yaml `current_loop`, or its named `design` ("arm" = the
        defaults, "paper" = `paper_design`), with overrides."""
        c = rig.current_loop
        values: dict[str, Any] = dict(
            mode=c.mode, omega_c=c.omega_c, omega_oc_per_omega_n=c.omega_oc_per_omega_n,
            position_bandwidth=c.position_bandwidth,
            position_phase_margin_deg=c.position_phase_margin_deg,
            position_load_inertia=tuple(c.position_load_inertia.tolist()),
            position_rolloff=c.position_rolloff)
        if design is not None:
            values.update(c.design(design))
        known = {f.name for f in fields(cls)}
        unknown = set(overrides) - known
        if unknown:
            raise ParameterError(f"current_loop: unknown parameter(s) {sorted(unknown)}; "
                                 f"known: {sorted(known)}")
        values.update(overrides)
        return cls(**values)

    def validate_for(self, t_s: float, omega_n: ArrayLike | None = None) -> None:
        """Raise ParameterError for a cut-off at/above Nyquist or outside `VALID`."""
        nyq = _nyquist(t_s)
        cutoffs = {"omega_c": self.omega_c, "position_bandwidth": self.position_bandwidth}
        if omega_n is not None:
            w_oc = self.omega_oc_per_omega_n * np.asarray(omega_n, dtype=float)
            cutoffs["omega_oc"] = float(np.max(w_oc))
        if self.position_rolloff:
            cutoffs["position_rolloff"] = self.position_rolloff
        for name, value in cutoffs.items():
            if value >= nyq:
                raise ParameterError(f"current_loop.{name}: {value:g} rad/s is at or above the "
                                     f"Nyquist rate pi/t_s = {nyq:.1f} rad/s")
        if self.position_rolloff and self.position_rolloff <= self.position_bandwidth:
            raise ParameterError(
                f"current_loop.position_rolloff: {self.position_rolloff:g} rad/s must be 0 "
                f"(none) or above position_bandwidth = {self.position_bandwidth:g} rad/s")
        for name in self.VALID:
            low, high = self.valid_range(name, t_s)
            value = getattr(self, name)
            if not low <= value <= high:
                raise ParameterError(
                    f"current_loop.{name}: {value:g} is outside the range verified stable "
                    f"[{low:g}, {high:g}]")
