"""The plant's values: the noise-free truth of a sample, the raw signals, a snapshot of
the evolving state and the mechanical energy (frozen, shapes checked)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from exo4_description.config import N_JOINTS

from .errors import SimError

__all__ = ["PlantTruth", "RawSensors", "PlantState", "PlantEnergy"]

Vec = NDArray[np.float64]


def _check_shapes(obj: Any, shapes: dict[str, tuple[int, ...]]) -> None:
    for name, shape in shapes.items():
        value = getattr(obj, name)
        if getattr(value, "shape", None) != shape:
            raise SimError(f"{type(obj).__name__}.{name}: expected shape {shape}, "
                           f"got {np.shape(value)}")


_TRUTH_SHAPES: dict[str, tuple[int, ...]] = {
    **{k: (N_JOINTS,) for k in ("q", "dq", "ddq", "tau_L", "i_a", "v_c", "i_r", "tau_h")},
    **{k: (3,) for k in ("f_e_ua", "f_e_la", "f_ua", "f_la", "x_ua", "x_la", "x_h_ua",
                         "x_h_la", "delta_ua", "delta_la")},
}


@dataclass(frozen=True)
class PlantTruth:
    """The noise-free state behind one sample (base frame unless said otherwise).

    NaN marks a support that is not attached (x_h, delta); its forces are zero.
    """

    t: float         # s
    q: Vec           # (4,) rad, D-H angles (eq. 1)
    dq: Vec          # (4,) rad/s
    ddq: Vec         # (4,) rad/s^2, at the sample instant
    tau_L: Vec       # (4,) Nm, what the joint torque sensors measure
    i_a: Vec         # (4,) A armature currents
    v_c: Vec         # (4,) V current-controller outputs
    i_r: Vec         # (4,) V the applied set values (after the 10 V saturation)
    tau_h: Vec       # (4,) Nm, the supports' load torque (both), tau_h_ua + tau_h_la
    f_e_ua: Vec      # (3,) N on the human, in upper_arm_support
    f_e_la: Vec      # (3,) N on the human, in lower_arm_support
    f_ua: Vec        # (3,) N on the human, in base
    f_la: Vec        # (3,) N on the human, in base
    x_ua: Vec        # (3,) m, upper-arm support origin
    x_la: Vec        # (3,) m, lower-arm support origin
    x_h_ua: Vec      # (3,) m, human upper-arm contact
    x_h_la: Vec      # (3,) m, human lower-arm contact
    delta_ua: Vec    # (3,) m, spring deflection R^T (x - x_h) in upper_arm_support
    delta_la: Vec    # (3,) m, in lower_arm_support
    drive_enabled: bool

    def __post_init__(self) -> None:
        _check_shapes(self, _TRUTH_SHAPES)
        # The plant hands over fresh arrays; freezing them (no copy) keeps the value
        # immutable without the cost of 19 copies per sample.
        for name in _TRUTH_SHAPES:
            getattr(self, name).setflags(write=False)

    @classmethod
    def _of_kernel(cls, **fields: Any) -> PlantTruth:
        """Built by the compiled plant from read-only views whose shapes its kernel's
        layout fixes: not re-checked (the checks were a third of its tick)."""
        return _unchecked(cls, fields)


@dataclass(frozen=True)
class RawSensors:
    """One sample of the rig's raw signals (what hw/joint_raw and hw/support_raw carry)."""

    t: float                           # s
    encoder_counts: NDArray[np.int64]  # (4,) motor-shaft counts, q_m = q - q_0
    torque_v: Vec                      # (4,) V joint torque sensors
    support_v: Vec                     # (6,) V force sensors: ua x, y, z, la x, y, z
    truth: PlantTruth

    def __post_init__(self) -> None:
        _check_shapes(self, {"encoder_counts": (N_JOINTS,), "torque_v": (N_JOINTS,),
                             "support_v": (6,)})
        if self.encoder_counts.dtype != np.int64:
            raise SimError(f"RawSensors.encoder_counts: expected int64, got "
                           f"{self.encoder_counts.dtype}")
        for arr in (self.encoder_counts, self.torque_v, self.support_v):
            arr.setflags(write=False)

    @classmethod
    def _of_kernel(cls, **fields: Any) -> RawSensors:
        """As `PlantTruth._of_kernel`: read-only arrays of fixed shapes, not re-checked."""
        return _unchecked(cls, fields)


def _unchecked(cls: type[Any], fields: dict[str, Any]) -> Any:
    """An instance of the frozen dataclass `cls` without __init__ and its checks."""
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


@dataclass(frozen=True)
class PlantState:
    """A snapshot of everything that evolves (`Plant.snapshot`, `Plant.restore`)."""

    substep: int              # sub-steps since reset
    period: int               # control periods since reset
    q: Vec                    # (4,) rad
    dq: Vec                   # (4,) rad/s
    i_a: Vec                  # (4,) A
    v_c: Vec                  # (4,) V
    sat: Vec                  # (4,) -1/0/+1 integrator held at a limit
    i_r: Vec                  # (4,) V the last applied set value
    x_c: Vec                  # (6,) m compliant contacts (ua, la); NaN when stiff
    v_c_contact: Vec          # (6,) m/s
    rng_state: dict[str, Any]
    drive_enabled: bool

    def __post_init__(self) -> None:
        _check_shapes(self, {**{k: (N_JOINTS,) for k in ("q", "dq", "i_a", "v_c", "sat", "i_r")},
                             "x_c": (6,), "v_c_contact": (6,)})
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                arr = value.copy()
                arr.setflags(write=False)
                object.__setattr__(self, f.name, arr)
        object.__setattr__(self, "rng_state", copy.deepcopy(self.rng_state))


@dataclass(frozen=True)
class PlantEnergy:
    """Mechanical energy (J): kinetic incl. rotor and gear, gravity, support springs."""

    kinetic: float
    gravity: float
    springs: float

    @property
    def total(self) -> float:
        """J, the sum."""
        return self.kinetic + self.gravity + self.springs
