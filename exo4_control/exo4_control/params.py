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
from dataclasses import dataclass
from typing import Any, ClassVar, Self

import numpy as np
from exo4_description.params import ANY_LENGTH, check_fields, param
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
    travel_la: float = param(unit="m", rig="supports.lower_arm.travel", rule="> 0",
                             bounds=(1e-4, 1.0), description="spring travel of the lower-arm "
                             "support before its hard stop, each way, in the inversion of "
                             "eq. (22)")
    k_stop_la: float = param(unit="N/m", rig="supports.lower_arm.k_stop", rule=">= 0",
                             bounds=(0.0, 1e8), description="stiffness the lower-arm "
                             "support's hard stop adds beyond travel_la, in the inversion of "
                             "eq. (22); 0 = no stop, eq. (22) as printed")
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

    mode: str = param(str, unit="-", rig="current_loop.mode", choices=MODES, runtime=True,
                      description="load compensator: dob_dltc (eq. 25), sltc (static "
                      "h_c/k_t, no DOB), none (Fig. 11)")
    omega_c: float = param(unit="rad/s", rig="current_loop.omega_c", rule="> 0",
                           runtime=True, description="DLTC filter cut-off of eq. (13)")
    omega_oc_per_omega_n: float = param(unit="-", rig="current_loop.omega_oc_per_omega_n",
                                        rule="> 0", runtime=True, description="DOB filter "
                                        "cut-off omega_oc of eq. (17) as a fraction of each "
                                        "drive's omega_n")
    position_bandwidth: float = param(unit="rad/s", rig="current_loop.position_bandwidth",
                                      rule="> 0", runtime=True, description="crossover of "
                                      "the position controller c(s) of eq. (18)")
    position_phase_margin_deg: float = param(unit="deg", rule="> 0", runtime=True,
                                             rig="current_loop.position_phase_margin_deg",
                                             description="phase margin of c(s), eq. (18)")
    position_load_inertia: tuple[float, ...] = param(shape=ANY_LENGTH, unit="kg m^2", rule=">= 0",
                                       bounds=(0.0, 10.0), runtime=True,
                                       rig="current_loop.position_load_inertia",
                                       description="link inertia per joint at the output "
                                       "that c(s) is designed for on top of the drive's; "
                                       "all 0 = the drive alone, as in Sec. 4.3.2")
    position_rolloff: float = param(unit="rad/s", rig="current_loop.position_rolloff",
                                    rule=">= 0", below_nyquist=True, runtime=True,
                                    description="roll-off pole of c(s) against encoder "
                                    "quantisation; 0 = none (eq. 18), else above "
                                    "position_bandwidth")
    mode_transfer_time: float = param(unit="s", rig="current_loop.mode_transfer_time",
                                      rule=">= 0", bounds=(0.0, 10.0), runtime=True,
                                      description="time constant over which the i_r step "
                                      "of a mode or design change is faded out (bumpless)")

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
        if isinstance(self.position_load_inertia, str | bytes | float | int):
            raise ParameterError("current_loop.position_load_inertia: expected one number per "
                                 f"drive, got {self.position_load_inertia!r}")
        check_fields(self, ParameterError, "current_loop")

    @classmethod
    def from_rig(cls, rig: RigConfig, *, design: str | None = None,
                 **overrides: Any) -> CurrentLoopParams:
        """Defaults from rig.yaml `current_loop`, or its named `design` ("arm" = the
        defaults, "paper" = `paper_design`), with overrides."""
        values = dict(rig.current_loop.design(design)) if design is not None else {}
        values.update(overrides)
        return declared.from_rig(cls, rig, ParameterError, "current_loop", **values)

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
