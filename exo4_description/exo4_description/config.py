"""The rig configuration (config/rig.yaml) as frozen, validated parameter objects.

Everything numeric about the rig lives in that one YAML file, each value with its
source.  `load_rig()` parses it once into a `RigConfig`; every array in it is a
read-only copy, so a `RigConfig` can be shared between threads and cores.  Use
`dataclasses.replace` to derive a perturbed rig (the plant simulator does).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from .errors import ConfigError
from .resources import share_file
from .validate import frozen_array, positive_vector

__all__ = [
    "N_JOINTS", "DHRow", "LinkInertia", "JointParams", "DriveParams", "TorqueSensorParams",
    "SupportParams", "PlannerDefaults", "CurrentLoopDefaults", "RigConfig",
    "load_rig", "default_rig_path",
]

N_JOINTS = 4
Vec = NDArray[np.float64]


@dataclass(frozen=True)
class DHRow:
    """One D-H transform A = Rot_z(q[joint]) Trans_z(d) Trans_x(a) Rot_x(alpha) (Table A1)."""

    frame: str
    parent: str
    joint: int
    a: float      # m
    d: float      # m
    alpha: float  # rad

    def __post_init__(self) -> None:
        if not 0 <= self.joint < N_JOINTS:
            raise ConfigError(f"dh row {self.frame}: joint index {self.joint} not in 0..3")
        for key in ("a", "d", "alpha"):
            if not math.isfinite(getattr(self, key)):
                raise ConfigError(f"dh row {self.frame}: {key} is not finite")


@dataclass(frozen=True)
class LinkInertia:
    """A link's mass, centre of gravity and inertia about it, in `frame` (Table A2)."""

    frame: str
    mass: float    # kg
    com: Vec       # (3,) m, in `frame`
    inertia: Vec   # (3, 3) kg m^2 about the CoG, axes of `frame`

    def __post_init__(self) -> None:
        if not self.mass > 0:
            raise ConfigError(f"link {self.frame}: mass must be > 0, got {self.mass}")
        eig = np.linalg.eigvalsh(self.inertia)
        if not np.allclose(self.inertia, self.inertia.T) or eig[0] <= 0:
            raise ConfigError(f"link {self.frame}: inertia must be symmetric positive definite")
        if eig[0] + eig[1] < eig[2] * (1 - 1e-9):
            raise ConfigError(f"link {self.frame}: inertia violates the triangle inequality")


@dataclass(frozen=True)
class JointParams:
    """Table C4 and the supervision limits, one entry per joint."""

    name: tuple[str, ...]
    q_min: Vec             # (4,) rad, D-H convention
    q_max: Vec             # (4,) rad
    tau_rated: Vec         # (4,) Nm at the output shaft
    gear_ratio: Vec        # (4,) eta
    encoder_lines: Vec     # (4,) lines per motor turn
    encoder_quadrature: int
    dq_max: Vec            # (4,) rad/s
    soft_wall: float       # rad

    def __post_init__(self) -> None:
        if np.any(self.q_min >= self.q_max):
            raise ConfigError("joints: every range needs q_min < q_max")

    @property
    def counts_per_rad(self) -> Vec:
        """(4,) encoder counts per radian of the OUTPUT shaft (encoder on the motor)."""
        return self.encoder_lines * self.encoder_quadrature * self.gear_ratio / (2 * np.pi)


@dataclass(frozen=True)
class DriveParams:
    """Independent parameters of one CCDC drive (Tables C1, C3), SI units.

    The dependent ones of Table C2 are derived in exo4_control.drive_model.
    """

    r_a: float             # ohm armature resistance
    l_a: float             # H armature inductance
    k_t: float             # Nm/A torque constant
    k_s: float             # rad/s/V speed constant
    j_m: float             # kg m^2 rotor inertia
    i_0: float             # A no-load current
    dq_max_motor: float    # rad/s rotor velocity used for f_m (no-load speed)
    i_a_max_cont: float    # A max. continuous current
    omega_max: float       # rad/s max. motor speed
    j_g: float             # kg m^2 gear inertia at the output
    f_g: float             # Nm s/rad gear viscous friction at the output
    gear_efficiency: float  # plant only
    V_dc: float            # V converter supply
    f_c: float             # Hz converter switching frequency
    v_c_max: float         # V max. control voltage (i_r saturation)
    i_s_max: float         # A sensed current at v_c_max
    k_c: float             # 1/s integral current-controller gain
    eta: float             # gear ratio

    def __post_init__(self) -> None:
        for key, value in self.__dict__.items():
            if not (isinstance(value, float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"drive: {key} must be a finite number > 0, got {value!r}")
        if self.gear_efficiency > 1:
            raise ConfigError(f"drive: gear_efficiency must be <= 1, got {self.gear_efficiency}")

    @property
    def k_r(self) -> float:
        """Converter gain V_dc / v_c_max (rig-data.md assumption)."""
        return self.V_dc / self.v_c_max

    @property
    def h_c(self) -> float:
        """V/A current feedback gain v_c_max / i_s_max."""
        return self.v_c_max / self.i_s_max

    @property
    def t_r(self) -> float:
        """s converter sample time 1/f_c (Table C3)."""
        return 1.0 / self.f_c


@dataclass(frozen=True)
class TorqueSensorParams:
    """Joint torque sensors: tau_L = gain * (v - offset)."""

    gain: Vec        # (4,) Nm/V
    offset: Vec      # (4,) V
    noise_std: Vec   # (4,) V


@dataclass(frozen=True)
class SupportParams:
    """One compliant arm support: 3 decoupled springs with a force sensor each (eq. 19)."""

    frame: str
    k_s: Vec            # (3,) N/m per axis, in `frame`
    travel: float       # m spring travel each way before the hard stop
    k_stop: float       # N/m extra stiffness beyond the travel
    force_gain: Vec     # (3,) N/V
    force_offset: Vec   # (3,) V
    force_limit: float  # N protective-stop limit on |f|
    noise_std: Vec      # (3,) V

    def __post_init__(self) -> None:
        for key in ("travel", "k_stop", "force_limit"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"support {self.frame}: {key} must be > 0")


@dataclass(frozen=True)
class PlannerDefaults:
    """Default planner gains (eqs. 4-8, 22-24)."""

    m_vd: Vec               # (3,) kg
    b_vd_per_m_vd: float    # 1/s
    k_vd: Vec               # (3,) N/m
    k_hat_s_la: Vec         # (3,) N/m
    k_f: Vec                # (3,)
    f_hd_ua: Vec            # (3,) N
    m_xi: Vec               # (4,) kg m^2
    b_xi: Vec               # (4,) Nm s/rad
    human_acc_cutoff: float  # rad/s
    jacobian_damping: float  # m

    @property
    def b_vd(self) -> Vec:
        """(3,) N s/m, b_vd = 40 m_vd (Section 5)."""
        return self.b_vd_per_m_vd * self.m_vd


@dataclass(frozen=True)
class CurrentLoopDefaults:
    """Default current-loop design choices (eqs. 13, 17, 18)."""

    mode: str
    omega_c: float
    omega_oc_per_omega_n: float
    position_bandwidth: float
    position_phase_margin_deg: float

    def __post_init__(self) -> None:
        if self.mode not in ("dob_dltc", "sltc", "none"):
            raise ConfigError(f"current_loop.mode: expected dob_dltc, sltc or none, got {self.mode!r}")


@dataclass(frozen=True)
class RigConfig:
    """The whole rig: kinematics, inertias, joints, drives, sensors, supports, defaults."""

    t_s: float
    gravity: Vec                      # (3,) m/s^2 in base
    dh: tuple[DHRow, ...]
    beta: float                       # rad
    q_0: Vec                          # (4,) rad, eq. (1)
    links: tuple[LinkInertia, ...]
    joints: JointParams
    drives: tuple[DriveParams, ...]   # one per joint
    torque_sensors: TorqueSensorParams
    upper_arm: SupportParams
    lower_arm: SupportParams
    planner: PlannerDefaults
    current_loop: CurrentLoopDefaults
    source: str = ""                  # the file it came from

    def __post_init__(self) -> None:
        if not 0 < self.t_s < 0.1:
            raise ConfigError(f"control.t_s: expected 0 < t_s < 0.1 s, got {self.t_s}")
        if len(self.drives) != N_JOINTS:
            raise ConfigError(f"drives: expected {N_JOINTS}, got {len(self.drives)}")


def default_rig_path() -> Path:
    """The installed config/rig.yaml of exo4_description."""
    return share_file("config", "rig.yaml")


def _get(tree: dict[str, Any], key: str, where: str) -> Any:
    if not isinstance(tree, dict) or key not in tree:
        raise ConfigError(f"{where}: missing key {key!r}")
    return tree[key]


def _parse(raw: dict[str, Any], source: str) -> RigConfig:
    if _get(raw, "schema_version", "rig") != 1:
        raise ConfigError(f"{source}: unsupported schema_version {raw.get('schema_version')}")
    dh = tuple(DHRow(frame=str(r["frame"]), parent=str(r["parent"]), joint=int(r["joint"]),
                     a=float(r["a"]), d=float(r["d"]), alpha=float(r["alpha"]))
               for r in _get(raw, "dh", "rig"))
    links = []
    for entry in _get(raw, "links", "rig"):
        i = entry["inertia"]
        tensor = [[i["xx"], i["xy"], i["xz"]], [i["xy"], i["yy"], i["yz"]],
                  [i["xz"], i["yz"], i["zz"]]]
        links.append(LinkInertia(frame=str(entry["frame"]), mass=float(entry["mass"]),
                                 com=frozen_array(entry["com"], (3,), "links.com"),
                                 inertia=frozen_array(tensor, (3, 3), "links.inertia")))
    j = _get(raw, "joints", "rig")
    rng = np.radians(frozen_array(j["range_deg"], (N_JOINTS, 2), "joints.range_deg"))
    joints = JointParams(
        name=tuple(str(n) for n in j["name"]),
        q_min=frozen_array(rng[:, 0], (N_JOINTS,), "q_min"),
        q_max=frozen_array(rng[:, 1], (N_JOINTS,), "q_max"),
        tau_rated=positive_vector(j["tau_rated"], N_JOINTS, "joints.tau_rated"),
        gear_ratio=positive_vector(j["gear_ratio"], N_JOINTS, "joints.gear_ratio"),
        encoder_lines=positive_vector(j["encoder_lines"], N_JOINTS, "joints.encoder_lines"),
        encoder_quadrature=int(j["encoder_quadrature"]),
        dq_max=positive_vector(j["dq_max"], N_JOINTS, "joints.dq_max"),
        soft_wall=math.radians(float(j["soft_wall_deg"])),
    )
    types = _get(raw, "drive_types", "rig")
    drives = []
    for idx, type_name in enumerate(_get(raw, "drive_of_joint", "rig")):
        spec = {k: float(v) for k, v in _get(types, type_name, "drive_types").items()}
        drives.append(DriveParams(eta=float(joints.gear_ratio[idx]), **spec))
    ts = _get(raw, "torque_sensors", "rig")
    torque = TorqueSensorParams(
        gain=positive_vector(ts["gain"], N_JOINTS, "torque_sensors.gain"),
        offset=frozen_array(ts["offset"], (N_JOINTS,), "torque_sensors.offset"),
        noise_std=positive_vector(ts["noise_std"], N_JOINTS, "torque_sensors.noise_std",
                                  allow_zero=True))

    def support(key: str) -> SupportParams:
        s = _get(_get(raw, "supports", "rig"), key, "supports")
        return SupportParams(
            frame=str(s["frame"]), k_s=positive_vector(s["k_s"], 3, f"{key}.k_s"),
            travel=float(s["travel"]), k_stop=float(s["k_stop"]),
            force_gain=positive_vector(s["force_gain"], 3, f"{key}.force_gain"),
            force_offset=frozen_array(s["force_offset"], (3,), f"{key}.force_offset"),
            force_limit=float(s["force_limit"]),
            noise_std=positive_vector(s["noise_std"], 3, f"{key}.noise_std", allow_zero=True))

    p = _get(raw, "planner", "rig")
    planner = PlannerDefaults(
        m_vd=positive_vector(p["m_vd"], 3, "planner.m_vd"),
        b_vd_per_m_vd=float(p["b_vd_per_m_vd"]),
        k_vd=positive_vector(p["k_vd"], 3, "planner.k_vd", allow_zero=True),
        k_hat_s_la=positive_vector(p["k_hat_s_la"], 3, "planner.k_hat_s_la"),
        k_f=positive_vector(p["k_f"], 3, "planner.k_f", allow_zero=True),
        f_hd_ua=frozen_array(p["f_hd_ua"], (3,), "planner.f_hd_ua"),
        m_xi=positive_vector(p["m_xi"], N_JOINTS, "planner.m_xi"),
        b_xi=positive_vector(p["b_xi"], N_JOINTS, "planner.b_xi", allow_zero=True),
        human_acc_cutoff=float(p["human_acc_cutoff"]),
        jacobian_damping=float(p["jacobian_damping"]))
    c = _get(raw, "current_loop", "rig")
    current = CurrentLoopDefaults(
        mode=str(c["mode"]), omega_c=float(c["omega_c"]),
        omega_oc_per_omega_n=float(c["omega_oc_per_omega_n"]),
        position_bandwidth=float(c["position_bandwidth"]),
        position_phase_margin_deg=float(c["position_phase_margin_deg"]))
    return RigConfig(
        t_s=float(_get(_get(raw, "control", "rig"), "t_s", "control")),
        gravity=frozen_array(_get(raw, "gravity", "rig"), (3,), "gravity"),
        dh=dh, beta=float(_get(raw, "beta", "rig")),
        q_0=frozen_array(_get(raw, "q_0", "rig"), (N_JOINTS,), "q_0"),
        links=tuple(links), joints=joints, drives=tuple(drives), torque_sensors=torque,
        upper_arm=support("upper_arm"), lower_arm=support("lower_arm"),
        planner=planner, current_loop=current, source=source)


@functools.lru_cache(maxsize=8)
def _load_cached(path: str) -> RigConfig:
    try:
        with open(path, encoding="utf-8") as stream:
            raw = yaml.safe_load(stream)
    except OSError as exc:
        raise ConfigError(f"cannot read rig configuration {path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"rig configuration {path} is not valid YAML: {exc}") from exc
    try:
        return _parse(raw, path)
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"rig configuration {path}: malformed entry ({exc!r})") from exc


def load_rig(path: str | Path | None = None) -> RigConfig:
    """Load and validate the rig configuration (the installed one by default).

    Raises ConfigError with the offending key when the file is missing or wrong.
    """
    return _load_cached(str(Path(path) if path is not None else default_rig_path()))
