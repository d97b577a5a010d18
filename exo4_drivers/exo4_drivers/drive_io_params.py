"""drive_io's parameters: each declared once on DriveIoSettings (exo4_description.params),
the frozen DriveIoParams the node's cores take, and the cross-field rules."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from exo4_description.params import ANY_LENGTH, check_fields, param
from exo4_description.ros.params import NodeSettings, ParamSpec, ParamValue, specs_of
from numpy.typing import NDArray

from exo4_description import params as declared
from exo4_description.config import N_JOINTS, RigConfig, load_rig

from .encoders import EncoderParams
from .errors import DriversConfigError
from .loop_host import HostParams, HostSettings
from .supervisor import ALL_CHECKS, ChannelCheckParams, SupervisorParams
from .torque_sensing import TorqueCalibration
from .trips import SENSOR_FROZEN, SENSOR_OUT_OF_RANGE

__all__ = ["BACKEND_NAMES", "WATCHDOG_MAX", "DriveIoSettings", "DriveIoParams",
           "parameter_specs", "cross_rules"]

Vec = NDArray[np.float64]

WATCHDOG_MAX = 512      # control periods, the largest watchdog_periods
BACKEND_NAMES = ("topic", "daq", "canopen")  # drive_io_node.BACKENDS


@dataclass(frozen=True)
class DriveIoSettings(NodeSettings):
    """drive_io's parameters, each declared once (exo4_description.params), with the
    shared node settings (t_s, diagnostics_period)."""

    backend: str = param(str, unit="-", default="topic", choices=BACKEND_NAMES, description=(
        "hardware backend: 'topic' = the simulated rig over hw/joint_raw, hw/drive_command, "
        "hw/drive_enable; 'daq' = the rig's I/O (placeholder, refuses to start); 'canopen' = "
        "CiA 402 drives and a CiA 401 module (canopen_config; it publishes hw/support_raw)"))
    canopen_config: str = param(str, unit="path", default="", description=(
        "backend canopen: its configuration file (buses, node IDs, EDS, objects, "
        "scalings); '' = the installed config/canopen.yaml"))
    auto_enable: bool = param(bool, unit="bool", default=True, description=(
        "enable the drives at start-up (the watchdog arms on the first command); false on "
        "the rig, where ~/enable is called"))
    watchdog_periods: int = param(int, unit="control periods", rig="drivers.watchdog_periods",
                                  bounds=(1, WATCHDOG_MAX), runtime=True, description=(
                                      "a raw sample more than this many periods after the one "
                                      "the last accepted command answered stops the drives"))
    command_timeout: float = param(unit="s", default=0.5, bounds=(0.0, 10.0), runtime=True,
                                   description="wall-clock backstop: a sample waiting this "
                                   "long for its command trips the watchdog (lockstep with a "
                                   "dead controller); 0 = off")
    sample_timeout: float = param(unit="s", default=0.0, bounds=(0.0, 10.0), runtime=True,
                                  description="no raw sample for this long while enabled "
                                  "trips sensor_stale (steady clock); 0 = off, the default, "
                                  "because a paused simulation stops the samples too")
    velocity_cutoff: float = param(unit="rad/s", rig="drivers.velocity_cutoff", rule=">= 0",
                                   bounds=(0.0, 1.0e5), runtime=True, description="cut-off of "
                                   "the first-order low-pass on the dq difference estimate; "
                                   "0 = unfiltered")
    v_c_max: Vec = param(shape=N_JOINTS, unit="V", rig="drives.v_c_max", rule="> 0",
                         runtime=True, description="|i_r| saturation per joint, at most the "
                         "drive's analog input range v_c_max (Sec. 7)")
    checks: tuple[str, ...] = param(str, ANY_LENGTH, unit="-", default=tuple(ALL_CHECKS),
                                    choices=tuple(ALL_CHECKS), runtime=True, description=(
                                        "enabled checks (trip names); non-finite counts/volts "
                                        "are always refused"))
    range_margin: float = param(unit="rad", default=0.0, bounds=(0.0, 0.5), runtime=True,
                                description="joint_range trips this far outside the Table "
                                "C4 range")
    soft_wall: float = param(unit="rad", rig="joints.soft_wall", bounds=(0.0, 0.5),
                             runtime=True, description="width of the soft walls ahead of each "
                             "end of the Table C4 range: i_r towards the end is scaled to 0 "
                             "at the end (rig.yaml joints.soft_wall_deg); 0 = off")
    frozen_samples: int = param(int, unit="samples", rig="drivers.frozen_samples",
                                bounds=(0, 100_000), runtime=True, description=(
                                    "sensor_frozen: a torque-sensor channel bit-identical for "
                                    "this many samples while another changes; 0 = off"))
    analog_range: float = param(unit="V", rig="drivers.analog_range", bounds=(0.1, 100.0),
                                runtime=True, description="sensor_out_of_range: torque-sensor "
                                "volts at or beyond +/- this")
    dq_trip: Vec = param(shape=N_JOINTS, unit="rad/s", rig="joints.dq_max",
                         bounds=(1e-3, 100.0), runtime=True,
                         description="joint_velocity trips above |dq| (rig.yaml joints.dq_max)")
    tau_trip: Vec = param(shape=N_JOINTS, unit="Nm", rig="joints.tau_rated",
                          bounds=(1e-3, 1000.0), runtime=True,
                          description="joint_torque trips above |tau_L| (Table C4 rated torque)")
    enable_settle_periods: int = param(int, unit="control periods", default=2, bounds=(0, 100),
                                       runtime=True, description=(
                                           "after ~/enable the first this many samples are "
                                           "answered with zero and commands answering them "
                                           "are ignored, so that the controllers have seen "
                                           "hw/drive_enable go True before a command is "
                                           "applied (the edge and joint_states are different "
                                           "topics, with no order between them)"))
    protective_hold_periods: int = param(int, unit="control periods", default=100,
                                         bounds=(0, 1_000_000), runtime=True, description=(
                                             "a protective stop blocks re-enable for this many "
                                             "periods (its sender repeats it while the cause "
                                             "lasts)"))
    torque_gain: Vec = param(shape=N_JOINTS, unit="Nm/V", rig="torque_sensors.gain",
                             bounds=(1e-6, 1.0e4), description="torque sensor gain, "
                             "tau_L = gain (v - offset)")
    torque_offset: Vec = param(shape=N_JOINTS, unit="V", rig="torque_sensors.offset",
                               bounds=(-10.0, 10.0),
                               description="torque sensor output at zero torque")

    def __post_init__(self) -> None:
        check_fields(self, DriversConfigError, "drive_io")


def parameter_specs(rig: RigConfig | None = None) -> tuple[ParamSpec, ...]:
    """drive_io's parameters (declared on DriveIoSettings and loop_host.HostSettings)."""
    rig = rig if rig is not None else load_rig()
    return specs_of(DriveIoSettings, rig) + specs_of(HostSettings, rig)


@dataclass(frozen=True)
class DriveIoParams:
    """drive_io's parameters as frozen objects for the cores."""

    t_s: float
    backend: str
    canopen_config: str
    auto_enable: bool
    enable_settle_periods: int
    command_timeout: float
    sample_timeout: float
    diagnostics_period: float
    encoders: EncoderParams
    torque: TorqueCalibration
    supervisor: SupervisorParams
    torque_checks: ChannelCheckParams
    host: HostParams

    @classmethod
    def from_values(cls, values: Mapping[str, ParamValue], *, rig: RigConfig) -> DriveIoParams:
        s = declared.from_values(DriveIoSettings, values)
        for j, (v, drive) in enumerate(zip(s.v_c_max, rig.drives, strict=True)):
            if v > drive.v_c_max:
                raise DriversConfigError(f"v_c_max[{j}]: {v:g} V is above the drive's analog "
                                         f"input range {drive.v_c_max:g} V (rig.yaml)")
        torque_checks = ChannelCheckParams(
            names=tuple(f"tau_L_{n}" for n in rig.joints.name),
            frozen_samples=s.frozen_samples if SENSOR_FROZEN in s.checks else 0,
            analog_range=s.analog_range if SENSOR_OUT_OF_RANGE in s.checks else math.inf)
        return cls(
            t_s=s.t_s, backend=s.backend, canopen_config=s.canopen_config,
            auto_enable=s.auto_enable,
            enable_settle_periods=s.enable_settle_periods, command_timeout=s.command_timeout,
            sample_timeout=s.sample_timeout, diagnostics_period=s.diagnostics_period,
            encoders=EncoderParams.from_rig(rig, velocity_cutoff=s.velocity_cutoff),
            torque=TorqueCalibration(gain=s.torque_gain, offset=s.torque_offset),
            supervisor=SupervisorParams.from_rig(
                rig, watchdog_periods=s.watchdog_periods, range_margin=s.range_margin,
                dq_trip=s.dq_trip, tau_trip=s.tau_trip, v_c_max=s.v_c_max, checks=s.checks,
                soft_wall=s.soft_wall, protective_hold_periods=s.protective_hold_periods),
            torque_checks=torque_checks, host=HostParams.from_values(values))


def cross_rules(values: Mapping[str, ParamValue]) -> str | None:
    """Cross-field rules of drive_io's parameters (a reason, or None)."""
    s = declared.from_values(DriveIoSettings, values)
    window = s.watchdog_periods * s.t_s
    for key, timeout in (("command_timeout", s.command_timeout),
                         ("sample_timeout", s.sample_timeout)):
        if timeout != 0.0 and timeout <= window:
            return (f"{key} = {timeout:g} s must be 0 (off) or longer than the sample "
                    f"watchdog, watchdog_periods * t_s = {window:g} s, which acts first")
    return None
