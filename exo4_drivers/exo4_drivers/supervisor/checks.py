"""The supervisor's sample checks and the operator actions of their refusals.

Every raw sample runs the sample checks (`SAMPLE_CHECKS`, each one a named function, in
order: the first failing one names the trip): non-finite q/dq/tau_L, joint range (Table
C4, plus a margin: the protective stop at the range end), joint velocity (joints.dq_max)
and joint torque (the rated torque).  The node's raw-signal checks (`ChannelMonitor`, the
encoder and stamp checks) are `RAW_CHECKS`.  `OPERATOR_ACTION`: what the operator must do
before the next ~/enable, by the cause that refuses it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..trips import (
    EMERGENCY_STOP,
    ENCODER_INVALID,
    JOINT_RANGE,
    JOINT_TORQUE,
    JOINT_VELOCITY,
    NON_FINITE_SENSOR,
    SENSOR_FROZEN,
    SENSOR_OUT_OF_RANGE,
    SENSOR_STALE,
    Trip,
)

if TYPE_CHECKING:
    from .params import SupervisorParams

__all__ = ["Vec", "SampleCheck", "run_checks", "first", "SAMPLE_CHECKS", "RAW_CHECKS",
           "ALL_CHECKS", "OPERATOR_ACTION", "operator_action"]

Vec = NDArray[np.float64]

SampleCheck = Callable[["SupervisorParams", Vec, Vec, Vec], Trip | None]


def run_checks(p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> Trip | None:
    """The first failing enabled sample check (SAMPLE_CHECKS order), or None."""
    for name, check in SAMPLE_CHECKS.items():
        if name in p.checks:
            cause = check(p, q, dq, tau_L)
            if cause is not None:
                return cause
    return None


def first(mask: NDArray[np.bool_]) -> int:
    """Index of the first True in `mask`."""
    return int(np.argmax(mask))


def _check_finite(p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> Trip | None:
    for label, arr, unit in (("q", q, "rad"), ("dq", dq, "rad/s"), ("tau_L", tau_L, "Nm")):
        bad = ~np.isfinite(arr)
        if bad.any():
            j = first(bad)
            return Trip(NON_FINITE_SENSOR, float(arr[j]), unit, j, detail=label)
    return None


def _check_range(p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> Trip | None:
    bad = (q < p.q_min - p.range_margin) | (q > p.q_max + p.range_margin)
    if bad.any():
        j = first(bad)
        return Trip(JOINT_RANGE, float(q[j]), "rad", j,
                    detail=f"range [{p.q_min[j]:.4f}, {p.q_max[j]:.4f}] rad "
                           f"+/- {p.range_margin:g}")
    return None


def _check_velocity(p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> Trip | None:
    bad = np.abs(dq) > p.dq_trip
    if bad.any():
        j = first(bad)
        return Trip(JOINT_VELOCITY, float(dq[j]), "rad/s", j, detail=f"limit {p.dq_trip[j]:g}")
    return None


def _check_torque(p: SupervisorParams, q: Vec, dq: Vec, tau_L: Vec) -> Trip | None:
    bad = np.abs(tau_L) > p.tau_trip
    if bad.any():
        j = first(bad)
        return Trip(JOINT_TORQUE, float(tau_L[j]), "Nm", j, detail=f"limit {p.tau_trip[j]:g}")
    return None


# Order matters: the first failing check names the trip (non-finite before range, ...).
SAMPLE_CHECKS: Mapping[str, SampleCheck] = {
    NON_FINITE_SENSOR: _check_finite,
    JOINT_RANGE: _check_range,
    JOINT_VELOCITY: _check_velocity,
    JOINT_TORQUE: _check_torque,
}


# The node's raw-signal checks (ChannelMonitor, encoder counts, stamps); they reach the
# supervisor as `raw_cause` or `sensor_fault`.  NON_FINITE_SENSOR is always on.
RAW_CHECKS = (SENSOR_OUT_OF_RANGE, SENSOR_FROZEN, SENSOR_STALE, ENCODER_INVALID)
ALL_CHECKS = (*SAMPLE_CHECKS, *RAW_CHECKS)


# What the operator must do before the next ~/enable, by the cause that refuses it.
OPERATOR_ACTION: Mapping[str, str] = {
    EMERGENCY_STOP: "release the emergency stop (button, or emergency_stop False), then "
                    "call ~/enable",
    JOINT_RANGE: "with the drives off, move the joint back towards its range by hand "
                 "(a recovery enable takes it from up to recovery_margin outside), then "
                 "call ~/enable",
    JOINT_VELOCITY: "the arm is still moving: wait until it is at rest, then call ~/enable",
    JOINT_TORQUE: "a joint is loaded beyond its rated torque: relieve it (the wearer's "
                  "push, an obstacle, the arm resting on an end stop), then call ~/enable",
    NON_FINITE_SENSOR: "check the sensor and its cabling; ~/enable once its readings are "
                       "valid",
    SENSOR_OUT_OF_RANGE: "check the sensor and its cabling (or relieve an overloaded "
                         "support); ~/enable once its readings are in range",
    SENSOR_FROZEN: "check the sensor and its cabling; ~/enable once it reads again",
    SENSOR_STALE: "check the data acquisition (samples do not advance); ~/enable once "
                  "they do",
    ENCODER_INVALID: "check the encoder and its cabling; ~/enable once the counts are "
                     "valid",
}


def operator_action(name: str) -> str:
    """What to do about a cause named `name` before calling ~/enable again."""
    return OPERATOR_ACTION.get(name, "remove the cause, then call ~/enable")
