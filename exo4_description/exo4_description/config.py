"""The rig configuration (config/rig.yaml) as frozen, validated parameter objects.

Everything numeric about the rig lives in that one YAML file, each value with its
source.  `load_rig()` parses it once into a `RigConfig`; every array in it is a
read-only copy, so a `RigConfig` can be shared between threads and cores.  Use
`dataclasses.replace` to derive a perturbed rig (the plant simulator does).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np
import yaml
from numpy.typing import NDArray

from .errors import ConfigError
from .resources import share_file
from .validate import frozen_array, positive_vector

__all__ = [
    "N_JOINTS", "DHRow", "LinkInertia", "JointParams", "DriveParams", "TorqueSensorParams",
    "SupportParams", "PlannerDefaults", "CurrentLoopDefaults", "JointLoopDefaults", "RigConfig",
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
    recovery_margin: float     # rad outside the range a recovery enable accepts
    recovery_fraction: float   # of v_c_max, |i_r| of a joint in recovery
    recovery_dq: float         # rad/s, |dq| limit of a joint in recovery

    def __post_init__(self) -> None:
        if len(self.name) != N_JOINTS or len(set(self.name)) != N_JOINTS:
            raise ConfigError(f"joints.name: expected {N_JOINTS} distinct names, got {self.name}")
        for key in ("q_min", "q_max", "tau_rated", "gear_ratio", "encoder_lines", "dq_max"):
            if np.shape(getattr(self, key)) != (N_JOINTS,):
                raise ConfigError(f"joints.{key}: expected shape ({N_JOINTS},), "
                                  f"got {np.shape(getattr(self, key))}")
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
    restart_time: float      # s, ddq_r fades in over this time constant after a (re)start
    soft_start_mass: float   # kg, desired mass right after a restart after a stop
    soft_start_time: float   # s, its blend to m_vd; current_loop's c(s) fade-in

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
    position_load_inertia: Vec   # (4,) kg m^2 at the output: the link inertia c(s) is designed for
    position_rolloff: float      # rad/s roll-off pole of c(s), 0 = none
    # (name, value) overrides of the keys above: the paper's design (rig.yaml comment)
    paper_design: tuple[tuple[str, Any], ...] = ()

    DESIGNS: ClassVar[tuple[str, ...]] = ("arm", "paper")

    def design(self, name: str) -> tuple[tuple[str, Any], ...]:
        """(name, value) overrides of a named current-loop design: "arm" none (the
        defaults above, c(s) for drive + link), "paper" `paper_design`."""
        if name not in self.DESIGNS:
            raise ConfigError(f"current-loop design: expected one of {self.DESIGNS}, "
                              f"got {name!r}")
        return self.paper_design if name == "paper" else ()

    def __post_init__(self) -> None:
        if self.mode not in ("dob_dltc", "sltc", "none"):
            raise ConfigError("current_loop.mode: expected dob_dltc, sltc or none, "
                              f"got {self.mode!r}")


@dataclass(frozen=True)
class JointLoopDefaults:
    """The joint-level loop (plant sampling, drivers, current loop) of a real-time target,
    as the in-process experiment runner can run it (`exo4_sim.experiments`, --joint-loop):
    its period, which divides control.t_s, and the DLTC cut-off of eq. (13) there."""

    t_s: float
    omega_c: float

    def __post_init__(self) -> None:
        if not (0 < self.t_s and math.isfinite(self.omega_c) and self.omega_c > 0):
            raise ConfigError(f"joint_loop: expected t_s > 0 and omega_c > 0, got "
                              f"{self.t_s}, {self.omega_c}")
        if self.omega_c >= math.pi / self.t_s:
            raise ConfigError(f"joint_loop.omega_c: {self.omega_c:g} rad/s is at or above the "
                              f"Nyquist rate pi/t_s = {math.pi / self.t_s:.1f} rad/s")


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
    joint_loop: JointLoopDefaults
    source: str = ""                  # the file it came from
    # The parsed YAML tree: where a declared parameter's default (exo4_description.params)
    # is read when the typed fields above do not hold its path.
    tree: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def control(self) -> SimpleNamespace:
        """rig.yaml `control` as parsed (so that the path control.t_s reads `t_s`)."""
        return SimpleNamespace(t_s=self.t_s)

    @property
    def supports(self) -> SimpleNamespace:
        """rig.yaml `supports` as parsed (upper_arm, lower_arm), e.g. for a perturbed rig."""
        return SimpleNamespace(upper_arm=self.upper_arm, lower_arm=self.lower_arm)

    def __post_init__(self) -> None:
        if not 0 < self.t_s < 0.1:
            raise ConfigError(f"control.t_s: expected 0 < t_s < 0.1 s, got {self.t_s}")
        ratio = self.t_s / self.joint_loop.t_s
        if not (round(ratio) >= 1 and math.isclose(round(ratio), ratio, rel_tol=1e-9)):
            raise ConfigError(f"joint_loop.t_s: {self.joint_loop.t_s:g} s must divide "
                              f"control.t_s = {self.t_s:g} s")
        if len(self.drives) != N_JOINTS:
            raise ConfigError(f"drives: expected {N_JOINTS}, got {len(self.drives)}")
        if np.shape(self.q_0) != (N_JOINTS,) or np.shape(self.gravity) != (3,):
            raise ConfigError(f"q_0 / gravity: expected shapes ({N_JOINTS},) and (3,), "
                              f"got {np.shape(self.q_0)} and {np.shape(self.gravity)}")
        frames = [row.frame for row in self.dh]
        if len(set(frames)) != len(frames):
            raise ConfigError(f"dh: frame names must be unique, got {frames}")
        link_frames = [link.frame for link in self.links]
        if len(set(link_frames)) != len(link_frames) or not set(link_frames) <= set(frames):
            raise ConfigError(f"links: each frame must be a distinct dh frame, got {link_frames}"
                              f" (dh frames: {frames})")


def default_rig_path() -> Path:
    """The installed config/rig.yaml of exo4_description."""
    return share_file("config", "rig.yaml")


class _Node:
    """A YAML mapping that knows its dotted path, so every error names the key."""

    def __init__(self, tree: Any, where: str) -> None:
        if not isinstance(tree, dict):
            raise ConfigError(f"{where}: expected a mapping, got {type(tree).__name__}")
        self.tree: dict[str, Any] = tree
        self.where = where

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def get(self, key: str) -> Any:
        if key not in self.tree:
            raise ConfigError(f"{self.where or 'rig'}: missing key {key!r}")
        return self.tree[key]

    def node(self, key: str) -> _Node:
        return _Node(self.get(key), self.path(key))

    def nodes(self, key: str) -> list[_Node]:
        items = self.get(key)
        if not isinstance(items, list) or not items:
            raise ConfigError(f"{self.path(key)}: expected a non-empty list")
        return [_Node(item, f"{self.path(key)}[{i}]") for i, item in enumerate(items)]

    def number(self, key: str) -> float:
        value = self.get(key)
        if isinstance(value, str):
            # PyYAML (YAML 1.1) reads `1.0e5` (no exponent sign) as a string, not a float.
            try:
                value = float(value)
            except ValueError:
                raise ConfigError(f"{self.path(key)}: expected a number, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{self.path(key)}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{self.path(key)}: expected a finite number, got {value!r}")
        return float(value)

    def integer(self, key: str) -> int:
        value = self.get(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{self.path(key)}: expected an integer, got {value!r}")
        return value

    def text(self, key: str) -> str:
        value = self.get(key)
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{self.path(key)}: expected a non-empty string, got {value!r}")
        return value

    def array(self, key: str, shape: tuple[int, ...]) -> Vec:
        return frozen_array(self.get(key), shape, self.path(key))

    def positive(self, key: str, n: int, *, allow_zero: bool = False) -> Vec:
        return positive_vector(self.get(key), n, self.path(key), allow_zero=allow_zero)

    def only(self, keys: set[str]) -> None:
        """Reject unknown keys: a misspelt key would otherwise be silently ignored."""
        unknown = sorted(set(self.tree) - keys)
        if unknown:
            raise ConfigError(f"{self.where or 'rig'}: unknown key(s) {unknown}")


def _paper_design(a: _Node) -> tuple[tuple[str, Any], ...]:
    a.only({"omega_c", "position_bandwidth", "position_load_inertia", "position_rolloff"})
    return (("omega_c", a.number("omega_c")),
            ("position_rolloff", a.number("position_rolloff")),
            ("position_bandwidth", a.number("position_bandwidth")),
            ("position_load_inertia",
             tuple(a.positive("position_load_inertia", N_JOINTS, allow_zero=True).tolist())))


_DRIVE_KEYS = tuple(f for f in DriveParams.__dataclass_fields__ if f != "eta")


def _parse(raw: Any, source: str) -> RigConfig:
    root = _Node(raw, "")
    version = root.get("schema_version")
    if version != 1:
        raise ConfigError(f"schema_version: unsupported value {version!r}, expected 1")
    dh = tuple(DHRow(frame=r.text("frame"), parent=r.text("parent"), joint=r.integer("joint"),
                     a=r.number("a"), d=r.number("d"), alpha=r.number("alpha"))
               for r in root.nodes("dh"))
    links = []
    for entry in root.nodes("links"):
        i = entry.node("inertia")
        xx, xy, xz, yy, yz, zz = (i.number(k) for k in ("xx", "xy", "xz", "yy", "yz", "zz"))
        tensor = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]
        links.append(LinkInertia(frame=entry.text("frame"), mass=entry.number("mass"),
                                 com=entry.array("com", (3,)),
                                 inertia=frozen_array(tensor, (3, 3), i.where)))
    j = root.node("joints")
    rng = np.radians(j.array("range_deg", (N_JOINTS, 2)))
    names = j.get("name")
    if not isinstance(names, list) or len(names) != N_JOINTS:
        raise ConfigError(f"joints.name: expected {N_JOINTS} names, got {names!r}")
    quadrature = j.integer("encoder_quadrature")
    if quadrature not in (1, 2, 4):
        raise ConfigError(f"joints.encoder_quadrature: expected 1, 2 or 4, got {quadrature}")
    joints = JointParams(
        name=tuple(str(n) for n in names),
        q_min=frozen_array(rng[:, 0], (N_JOINTS,), "joints.range_deg[:, 0]"),
        q_max=frozen_array(rng[:, 1], (N_JOINTS,), "joints.range_deg[:, 1]"),
        tau_rated=j.positive("tau_rated", N_JOINTS),
        gear_ratio=j.positive("gear_ratio", N_JOINTS),
        encoder_lines=j.positive("encoder_lines", N_JOINTS),
        encoder_quadrature=quadrature,
        dq_max=j.positive("dq_max", N_JOINTS),
        soft_wall=math.radians(j.number("soft_wall_deg")),
        recovery_margin=math.radians(j.number("recovery_margin_deg")),
        recovery_fraction=j.number("recovery_fraction"),
        recovery_dq=j.number("recovery_dq"),
    )
    types = root.node("drive_types")
    drive_of_joint = root.get("drive_of_joint")
    if not isinstance(drive_of_joint, list) or len(drive_of_joint) != N_JOINTS:
        raise ConfigError(f"drive_of_joint: expected {N_JOINTS} drive type names, "
                          f"got {drive_of_joint!r}")
    drives = []
    for idx, type_name in enumerate(drive_of_joint):
        spec = types.node(str(type_name))
        spec.only(set(_DRIVE_KEYS))
        drives.append(DriveParams(eta=float(joints.gear_ratio[idx]),
                                  **{k: spec.number(k) for k in _DRIVE_KEYS}))
    ts = root.node("torque_sensors")
    torque = TorqueSensorParams(
        gain=ts.positive("gain", N_JOINTS),
        offset=ts.array("offset", (N_JOINTS,)),
        noise_std=ts.positive("noise_std", N_JOINTS, allow_zero=True))

    def support(key: str) -> SupportParams:
        s = root.node("supports").node(key)
        return SupportParams(
            frame=s.text("frame"), k_s=s.positive("k_s", 3),
            travel=s.number("travel"), k_stop=s.number("k_stop"),
            force_gain=s.positive("force_gain", 3),
            force_offset=s.array("force_offset", (3,)),
            force_limit=s.number("force_limit"),
            noise_std=s.positive("noise_std", 3, allow_zero=True))

    p = root.node("planner")
    planner = PlannerDefaults(
        m_vd=p.positive("m_vd", 3),
        b_vd_per_m_vd=p.number("b_vd_per_m_vd"),
        k_vd=p.positive("k_vd", 3, allow_zero=True),
        k_hat_s_la=p.positive("k_hat_s_la", 3),
        k_f=p.positive("k_f", 3, allow_zero=True),
        f_hd_ua=p.array("f_hd_ua", (3,)),
        m_xi=p.positive("m_xi", N_JOINTS),
        b_xi=p.positive("b_xi", N_JOINTS, allow_zero=True),
        human_acc_cutoff=p.number("human_acc_cutoff"),
        jacobian_damping=p.number("jacobian_damping"),
        restart_time=p.number("restart_time"),
        soft_start_mass=p.number("soft_start_mass"),
        soft_start_time=p.number("soft_start_time"))
    c = root.node("current_loop")
    current = CurrentLoopDefaults(
        mode=c.text("mode"), omega_c=c.number("omega_c"),
        omega_oc_per_omega_n=c.number("omega_oc_per_omega_n"),
        position_bandwidth=c.number("position_bandwidth"),
        position_phase_margin_deg=c.number("position_phase_margin_deg"),
        position_load_inertia=c.positive("position_load_inertia", N_JOINTS, allow_zero=True),
        position_rolloff=c.number("position_rolloff"),
        paper_design=_paper_design(c.node("paper_design")))
    j = root.node("joint_loop")
    joint_loop = JointLoopDefaults(t_s=j.number("t_s"), omega_c=j.number("omega_c"))
    return RigConfig(
        joint_loop=joint_loop,
        t_s=root.node("control").number("t_s"),
        gravity=root.array("gravity", (3,)),
        dh=dh, beta=root.number("beta"),
        q_0=root.array("q_0", (N_JOINTS,)),
        links=tuple(links), joints=joints, drives=tuple(drives), torque_sensors=torque,
        upper_arm=support("upper_arm"), lower_arm=support("lower_arm"),
        planner=planner, current_loop=current, source=source, tree=raw)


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
    except ConfigError as exc:
        raise ConfigError(f"rig configuration {path}: {exc}") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"rig configuration {path}: malformed entry ({exc!r})") from exc


def load_rig(path: str | Path | None = None) -> RigConfig:
    """Load and validate the rig configuration (the installed one by default).

    Raises ConfigError with the offending key when the file is missing or wrong.
    """
    # Resolved, so the cache cannot confuse two relative paths from different directories.
    return _load_cached(str(Path(path).resolve() if path is not None else default_rig_path()))
