"""Joint position controller c(s) = k_d (tau_1 s + 1)/(tau_2 s + 1) of eq. (18), optional roll-off.

tau_r = c(s) eta (q_r - q), motor side, designed on g_f = g_T/s with g_zoh = 1/(1 + s t_s/2)::

    tau_1 = tau_A
    tau_2 = tan(90 deg - PM - atan(omega_gc t_s/2)) / omega_gc
    k_d   from |L(j omega_gc)| = 1

The design rule and the roll-off 1/(tau_f s + 1): docs/design/position_control.md.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .drive_model import DriveModel
from .errors import ParameterError
from .filterbank import FilterBank
from .transfer_function import TransferFunction

__all__ = ["LeadDesign", "design_lead", "with_load_inertia", "PositionController"]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class LeadDesign:
    """Gains of one c(s) (eq. 18) and the crossover/margin they were designed for."""

    k_d: float               # Nm/rad (motor side)
    tau_1: float             # s
    tau_2: float             # s
    omega_gc: float          # rad/s
    phase_margin_deg: float  # deg
    tau_f: float = 0.0       # s, the roll-off's time constant (0 = none)

    def __post_init__(self) -> None:
        for key in ("k_d", "tau_1", "tau_2", "omega_gc"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"lead design: {key} must be finite and > 0, got {value}")
        if not (math.isfinite(self.tau_f) and self.tau_f >= 0):
            raise ParameterError(f"lead design: tau_f must be finite and >= 0, got {self.tau_f}")

    def transfer_function(self) -> TransferFunction:
        """c(s) = k_d (tau_1 s + 1)/((tau_2 s + 1)(tau_f s + 1))."""
        den = np.polymul([self.tau_2, 1.0], [self.tau_f, 1.0]) if self.tau_f else [self.tau_2, 1.0]
        return TransferFunction([self.k_d * self.tau_1, self.k_d], den)


def design_lead(model: DriveModel, *, bandwidth: float, phase_margin_deg: float,
                rolloff: float = 0.0) -> LeadDesign:
    """The lead of eq. (18) for one drive by the rule in docs/design/position_control.md
    (rolloff rad/s, 0 = none)."""
    if not (math.isfinite(bandwidth) and bandwidth > 0):
        raise ParameterError(f"position_bandwidth: expected > 0 rad/s, got {bandwidth}")
    if not (math.isfinite(phase_margin_deg) and 0 < phase_margin_deg < 90):
        raise ParameterError("position_phase_margin_deg: expected 0 < PM < 90 deg, got "
                             f"{phase_margin_deg}")
    if not (math.isfinite(rolloff) and (rolloff == 0 or rolloff > bandwidth)):
        raise ParameterError(f"position_rolloff: expected 0 (none) or above the crossover "
                             f"{bandwidth} rad/s, got {rolloff}")
    w = bandwidth
    tau_f = 1.0 / rolloff if rolloff else 0.0
    zoh_lag = math.atan(w * model.t_s / 2.0)
    lag = math.pi / 2 - math.radians(phase_margin_deg) - zoh_lag - math.atan(w * tau_f)
    if lag <= 0:
        raise ParameterError(
            f"position controller: a phase margin of {phase_margin_deg} deg at "
            f"{bandwidth} rad/s leaves no room for the lead's pole after the "
            f"{math.degrees(zoh_lag):.1f} deg of the sample-and-hold and the "
            f"{math.degrees(math.atan(w * tau_f)):.1f} deg of the roll-off; lower one of them")
    tau_2 = math.tan(lag) / w
    zoh_gain = 1.0 / math.hypot(1.0, w * model.t_s / 2.0)
    k_d = w * math.hypot(1.0, w * tau_2) * math.hypot(1.0, w * tau_f) / (model.k_n * zoh_gain)
    return LeadDesign(k_d=k_d, tau_1=model.tau_A, tau_2=tau_2, omega_gc=w,
                      phase_margin_deg=float(phase_margin_deg), tau_f=tau_f)


def with_load_inertia(model: DriveModel, inertia: float) -> DriveModel:
    """The drive model carrying a link of `inertia` kg m^2 at its output (added to j_g)."""
    if not (math.isfinite(inertia) and inertia >= 0):
        raise ParameterError(f"load inertia: expected >= 0 kg m^2, got {inertia}")
    params = dataclasses.replace(model.params, j_g=model.params.j_g + inertia)
    return DriveModel.from_params(params, t_s=model.t_s)


class PositionController:
    """The bank of c(z) (Tustin): tau_r = c eta (q_r - q), motor-side Nm.

    load_inertia: kg m^2 per drive at the output, the link inertia each c(s) is designed
    for on top of the drive's (None: none, the design on g_f = g_T/s alone); rolloff:
    rad/s, 0 = none (docs/design/position_control.md).
    """

    def __init__(self, models: Sequence[DriveModel], *, bandwidth: float,
                 phase_margin_deg: float, t_s: float,
                 load_inertia: Sequence[float] | None = None, rolloff: float = 0.0):
        self.models = tuple(models)
        self.t_s = float(t_s)
        loads = [0.0] * len(self.models) if load_inertia is None else list(load_inertia)
        if len(loads) != len(self.models):
            raise ParameterError(f"position_load_inertia: expected {len(self.models)} values "
                                 f"(one per drive), got {len(loads)}")
        self.design_models = tuple(with_load_inertia(m, j) for m, j in zip(self.models, loads,
                                                                           strict=True))
        self.designs = tuple(design_lead(m, bandwidth=bandwidth,
                                         phase_margin_deg=phase_margin_deg, rolloff=rolloff)
                             for m in self.design_models)
        self.continuous = tuple(d.transfer_function() for d in self.designs)
        self.discrete = tuple(tf.bilinear(self.t_s) for tf in self.continuous)
        self.bank = FilterBank.from_transfer_functions(self.discrete)

    def step(self, e_m: Vec, out: Vec | None = None) -> Vec:
        """(n,) Nm motor-side torque for the motor-side position errors e_m = eta (q_r - q)."""
        return self.bank.step(e_m, out)

    def set_steady(self, e_m: Vec) -> None:
        """Start from the steady state of the present error (output k_d e_m at once)."""
        self.bank.set_steady(e_m)
