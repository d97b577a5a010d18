"""A node's parameters from their declarations: ROS descriptors, validation, snapshots.

A node declares its parameters once, with `param(...)` on the fields of frozen
dataclasses (exo4_description.params; docs/howto/parameters.md); `specs_of` turns them into
`ParamSpec`s (the declaration, its default from rig.yaml and its ROS type), which
`ParameterSet` declares on the node with a `build` function that makes the node's
frozen parameters object from the values:

    specs = specs_of(DriveIoSettings, rig) + specs_of(HostSettings, rig)
    self._params = ParameterSet(self, specs, build=..., check=cross_rules,
                                on_change=self._swap)
    self._params.value          # the current frozen parameters object

`NodeSettings` (t_s, diagnostics_period) and `SyncedNodeSettings` (+ sync) declare what
every loop node shares; a node's dataclass derives from one of them.

What it guarantees (CONVENTIONS.md, Nodes):

- every parameter is declared with a ParameterDescriptor: description with the unit,
  type, `floating_point_range` / `integer_range` from the bounds, `read_only`;
- a change is refused, with a reason that names the parameter and the rule, when the
  type is wrong or the declaration's check (`Param.check`: length, finiteness, rule,
  bounds, choices) fails, when the node's `check(values)` returns a reason, or when
  `build` raises an Exo4Error (so `__post_init__` checks of the frozen object also count);
- the old value is kept on refusal; on success `on_change(old, new)` receives a new
  frozen object (the old one is never mutated);
- names the set does not own (use_sim_time, another set's) are never refused;
- an integer written to a double parameter (`ros2 param set ... cutoff 100`) is taken as
  the double it obviously means;
- start-up overrides (`-p name:=value`, parameter_overrides) pass the same checks;
  a bad one makes the constructor raise ConfigError, which `spin.run` reports.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..errors import ConfigError, Exo4Error
from ..params import ANY_LENGTH, Param, check_fields, declarations, default_of, nyquist_bounds
from ..params import param as declare

if TYPE_CHECKING:
    from ..config import RigConfig

__all__ = ["ParamValue", "ParamSpec", "ParameterSet", "format_help", "defaults", "specs_of",
           "SYNC_MODES", "NodeSettings", "SyncedNodeSettings", "t_s_reason", "number",
           "integer", "texts"]

ParamValue = bool | int | float | str | tuple[Any, ...]
T = TypeVar("T")

_SCALAR_KINDS: dict[type, Parameter.Type] = {
    bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER,
    float: Parameter.Type.DOUBLE, str: Parameter.Type.STRING,
}
_ARRAY_KINDS: dict[type, Parameter.Type] = {
    bool: Parameter.Type.BOOL_ARRAY, int: Parameter.Type.INTEGER_ARRAY,
    float: Parameter.Type.DOUBLE_ARRAY, str: Parameter.Type.STRING_ARRAY,
}
_ELEMENT: dict[Parameter.Type, type] = {
    **{kind: t for t, kind in _SCALAR_KINDS.items()},
    **{kind: t for t, kind in _ARRAY_KINDS.items()},
}
_NUMERIC = (Parameter.Type.INTEGER, Parameter.Type.DOUBLE,
            Parameter.Type.INTEGER_ARRAY, Parameter.Type.DOUBLE_ARRAY)


def _normalise(value: Any, kind: Parameter.Type) -> ParamValue:
    """A parameter value as the plain Python value of `kind` (tuples for arrays)."""
    element = _ELEMENT[kind]
    if kind in _ARRAY_KINDS.values():
        return tuple(element(v) for v in value)
    scalar: ParamValue = element(value)
    return scalar


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter as a node declares it: the declaration (`decl`, named as
    the ROS parameter, with the bounds ROS enforces) and its default.

    Everything else derives from `decl`: the rclpy type, the description with the unit,
    read-only (not `runtime`), and `check`, which is the declaration's own `Param.check`.
    """

    decl: Param
    default: ParamValue

    def __post_init__(self) -> None:
        if not self.decl.name or " " in self.decl.name:
            raise ConfigError(f"ParamSpec: invalid parameter name {self.decl.name!r}")
        object.__setattr__(self, "default", _normalise(self.default, self.kind))
        reason = self.check(self.default)
        if reason is not None:
            raise ConfigError(f"ParamSpec {self.name}: the default is invalid: {reason}")

    @property
    def name(self) -> str:
        return self.decl.name

    @property
    def description(self) -> str:
        """The one-line description ending with the unit in brackets, e.g. "[rad/s]"."""
        return self.decl.help_line()

    @property
    def bounds(self) -> tuple[float, float] | None:
        """Inclusive (low, high), element-wise for arrays."""
        return self.decl.bounds

    @property
    def read_only(self) -> bool:
        return not self.decl.runtime

    @property
    def choices(self) -> tuple[str, ...] | None:
        return self.decl.choices

    @property
    def length(self) -> int | None:
        """The exact array length (None: a scalar or any length)."""
        shape = self.decl.shape
        return None if shape is None or shape == ANY_LENGTH else shape

    @property
    def kind(self) -> Parameter.Type:
        """The rclpy parameter type of the declaration."""
        kinds = _ARRAY_KINDS if self.decl.is_array else _SCALAR_KINDS
        return kinds[self.decl.kind]

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor declared with the parameter."""
        desc = ParameterDescriptor(name=self.name, type=self.kind.value,
                                   description=self.description, read_only=self.read_only)
        extra = []
        if self.length is not None:
            extra.append(f"exactly {self.length} values")
        if self.choices is not None:
            extra.append("one of " + ", ".join(self.choices))
        if self.bounds is not None and self.kind in (Parameter.Type.INTEGER_ARRAY,
                                                      Parameter.Type.DOUBLE_ARRAY):
            extra.append(f"each in [{self.bounds[0]}, {self.bounds[1]}]")
        if extra:
            desc.additional_constraints = "; ".join(extra)
        if self.bounds is not None and self.kind == Parameter.Type.DOUBLE:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(self.bounds[0]), to_value=float(self.bounds[1]), step=0.0)]
        elif self.bounds is not None and self.kind == Parameter.Type.INTEGER:
            low, high = self.bounds
            desc.integer_range = [IntegerRange(
                from_value=int(math.ceil(low)) if math.isfinite(low) else -2**63,
                to_value=int(math.floor(high)) if math.isfinite(high) else 2**63 - 1,
                step=1)]
        return desc

    def check(self, value: Any) -> str | None:
        """Why `value` is not acceptable for this parameter, or None (`Param.check`)."""
        return self.decl.check(value)

    def with_bounds(self, bounds: tuple[float, float] | None) -> ParamSpec:
        """This parameter with the ROS range (and its check) narrowed to `bounds`."""
        return ParamSpec(dataclasses.replace(self.decl, bounds=bounds), self.default)


def specs_of(cls: type, rig: RigConfig | None, *, exclude: Sequence[str] = (),
             prefix: str = "") -> tuple[ParamSpec, ...]:
    """The ParamSpecs of the parameters declared on dataclass `cls`
    (exo4_description.params): defaults from `rig` (None: a class without rig.yaml
    defaults), read-only unless declared run-time, the upper bound capped under pi/t_s
    where declared below_nyquist.  With `prefix` (a class declared once for several
    instances, e.g. "upper_arm") the names are `prefix.name` and a `*` in a rig path
    stands for the prefix."""
    out = []
    for d in declarations(cls):
        if d.name in exclude:
            continue
        if prefix:
            d = dataclasses.replace(d, name=f"{prefix}.{d.name}", rig=None if d.rig is None
                                    else d.rig.replace("*", prefix))
        if rig is None:
            if d.rig is not None:
                raise ConfigError(f"{cls.__name__}.{d.name}: its default is rig.yaml "
                                  f"{d.rig}; specs_of needs the rig")
            default = d.default
        else:
            default = default_of(d, rig)
        ros = dataclasses.replace(d, bounds=nyquist_bounds(d, None if rig is None else rig.t_s),
                                  below_nyquist=False)
        out.append(ParamSpec(ros, d.plain(default)))
    return tuple(out)


SYNC_MODES = ("auto", "lockstep", "free_running")


@dataclass(frozen=True)
class NodeSettings:
    """What every loop node declares: its control period and its /diagnostics period.
    A node's parameters dataclass derives from this one (or `SyncedNodeSettings`)."""

    t_s: float = declare(unit="s", rig="control.t_s", bounds=(1e-5, 0.1), description=(
        "control period, one tick of the loop (must equal rig.yaml control.t_s)"))
    diagnostics_period: float = declare(unit="s", default=0.5, bounds=(0.05, 10.0),
                                        description="period of /diagnostics")

    def __post_init__(self) -> None:
        check_fields(self, ConfigError, "node")



def t_s_reason(t_s: float, rig_t_s: float) -> str | None:
    """Why a node's t_s is not the rig's control period, or None (the loop's nodes tick
    together, so a node refuses any other)."""
    if abs(t_s - rig_t_s) > 1e-15:
        return f"t_s must equal rig.yaml control.t_s = {rig_t_s} s"
    return None


@dataclass(frozen=True)
class SyncedNodeSettings(NodeSettings):
    """NodeSettings plus `sync`, for a node that can wait for its inputs of a sample."""

    sync: str = declare(str, unit="-", default="auto", choices=SYNC_MODES, description=(
        "which inputs make a tick: lockstep = those stamped with the same sample (it waits "
        "for them), free_running = the latest, auto = lockstep when use_sim_time is true"))


def number(values: Mapping[str, ParamValue], name: str) -> float:
    """values[name] as a float (a ParameterSet has checked its type)."""
    value = values[name]
    if isinstance(value, tuple | str):
        raise ConfigError(f"{name}: expected a number, got {value!r}")
    return float(value)


def integer(values: Mapping[str, ParamValue], name: str) -> int:
    """values[name] as an int (a ParameterSet has checked its type)."""
    value = values[name]
    if isinstance(value, tuple | str | float):
        raise ConfigError(f"{name}: expected an integer, got {value!r}")
    return int(value)


def texts(values: Mapping[str, ParamValue], name: str) -> tuple[str, ...]:
    """values[name] as a tuple of strings (a string array parameter)."""
    value = values[name]
    if not isinstance(value, tuple):
        raise ConfigError(f"{name}: expected a list of strings, got {value!r}")
    return tuple(str(v) for v in value)


def defaults(specs: Sequence[ParamSpec]) -> dict[str, ParamValue]:
    """{name: default} of a table (what a `ros__parameters` block should hold)."""
    return {s.name: s.default for s in specs}


def _rclpy_reason(exc: Exception) -> str:
    return " ".join(str(a) for a in exc.args) or type(exc).__name__


class ParameterSet(Generic[T]):
    """Declares `specs` on `node`, validates every change, and holds the frozen snapshot.

    `build(values)` makes the node's frozen parameters object from {name: value} (arrays
    as tuples); it may raise an Exo4Error, which refuses the change.  `check(values)`
    returns a reason string for a cross-field rule that fails, else None.
    `on_change(old, new)` runs after a successful change (in the executor's thread).
    """

    def __init__(self, node: Node, specs: Sequence[ParamSpec], *,
                 build: Callable[[Mapping[str, ParamValue]], T],
                 check: Callable[[Mapping[str, ParamValue]], str | None] | None = None,
                 on_change: Callable[[T, T], None] | None = None) -> None:
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise ConfigError(f"{node.get_name()}: duplicate parameter names in {names}")
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._build = build
        self._check = check
        self._on_change = on_change
        raw: dict[str, ParamValue] = {}
        for spec in specs:
            try:
                # An empty array is declared by its type (rclpy cannot infer it from []).
                param = node.declare_parameter(spec.name, spec.default if spec.default != ()
                                               else spec.kind, spec.descriptor())
            except InvalidParameterTypeException as exc:
                raise ConfigError(f"{node.get_name()}: parameter {spec.name} must be of type "
                                  f"{spec.kind.name.lower()} (write 1.0, not 1, for a "
                                  f"double): {_rclpy_reason(exc)}") from exc
            except (InvalidParameterValueException, ParameterException) as exc:
                raise ConfigError(f"{node.get_name()}: parameter {spec.name} refused: "
                                  f"{_rclpy_reason(exc)}") from exc
            raw[spec.name] = _normalise(() if param.value is None else param.value, spec.kind)
        reason = self._validate(raw)
        if reason is not None:
            raise ConfigError(f"{node.get_name()}: invalid parameters: {reason}")
        self._raw = raw
        self._value = build(MappingProxyType(dict(raw)))
        _install_coercion(node, self)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    @property
    def value(self) -> T:
        """The current frozen parameters object."""
        return self._value

    @property
    def values(self) -> Mapping[str, ParamValue]:
        """The current raw values, read-only."""
        return MappingProxyType(dict(self._raw))

    @property
    def specs(self) -> tuple[ParamSpec, ...]:
        return tuple(self._specs.values())

    def _validate(self, values: Mapping[str, ParamValue]) -> str | None:
        for name, value in values.items():
            reason = self._specs[name].check(value)
            if reason is not None:
                return reason
        if self._check is not None:
            reason = self._check(MappingProxyType(dict(values)))
            if reason is not None:
                return reason
        try:
            self._build(MappingProxyType(dict(values)))
        except Exo4Error as exc:
            return str(exc)
        return None

    def spec_of(self, name: str) -> ParamSpec | None:
        """The spec of `name` if this set owns it."""
        return self._specs.get(name)

    def _proposal(self, params: list[Parameter]) -> dict[str, ParamValue] | str:
        proposal = dict(self._raw)
        for p in params:
            spec = self._specs.get(p.name)
            if spec is None:
                continue
            if p.type_ != spec.kind:
                return (f"{p.name}: expected type {spec.kind.name.lower()}, "
                        f"got {p.type_.name.lower()}")
            proposal[p.name] = _normalise(p.value, spec.kind)
        return proposal

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        if not any(p.name in self._specs for p in params):
            return SetParametersResult(successful=True)
        proposal = self._proposal(params)
        reason = proposal if isinstance(proposal, str) else self._validate(proposal)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, params: list[Parameter]) -> None:
        if not any(p.name in self._specs for p in params):
            return
        proposal = self._proposal(params)
        if isinstance(proposal, str):  # cannot happen: _on_set refused it
            return
        old = self._value
        new = self._build(MappingProxyType(dict(proposal)))
        self._raw = proposal
        self._value = new
        if self._on_change is not None:
            self._on_change(old, new)


# One pre-set hook per node: rclpy concatenates what every pre-set callback returns, so
# two sets each returning the whole list would duplicate it, and returning only their own
# names would drop (and so refuse) parameters they do not own.
_SETS_ATTR = "_exo4_parameter_sets"


def _install_coercion(node: Node, pset: ParameterSet[Any]) -> None:
    sets: list[ParameterSet[Any]] | None = getattr(node, _SETS_ATTR, None)
    if sets is not None:
        sets.append(pset)
        return
    sets = [pset]
    setattr(node, _SETS_ATTR, sets)

    def coerce(params: list[Parameter]) -> list[Parameter]:
        # Why: `ros2 param set node cutoff 100` sends an INTEGER; the user means 100.0.
        out = []
        for p in params:
            spec = next((s for s in (q.spec_of(p.name) for q in sets) if s is not None), None)
            if spec is not None and spec.kind == Parameter.Type.DOUBLE \
                    and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            elif spec is not None and spec.kind == Parameter.Type.DOUBLE_ARRAY \
                    and p.type_ == Parameter.Type.INTEGER_ARRAY:
                p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
            out.append(p)
        return out

    node.add_pre_set_parameters_callback(coerce)


def _format_value(value: ParamValue) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def format_help(name: str, description: str, specs: Sequence[ParamSpec]) -> str:
    """The text of `<executable> --help`: description, usage and the parameter table."""
    text = description.strip().splitlines() or [""]
    first = text[0] if text[0].startswith(f"{name}:") else f"{name}: {text[0]}"
    body = [line.rstrip() for line in text[1:]]
    while body and not body[0]:
        body.pop(0)
    lines = [first, ""] + (body + [""] if body else [])
    lines += [f"usage: {name} [--help] [--ros-args -r __ns:=/exo4 -p name:=value ...]", ""]
    if specs:
        lines.append("parameters:")
        for s in specs:
            flags = [s.kind.name.lower(), f"default {_format_value(s.default)}"]
            if s.bounds is not None:
                flags.append(f"range [{s.bounds[0]}, {s.bounds[1]}]")
            if s.choices is not None:
                flags.append("one of " + "|".join(s.choices))
            if s.read_only:
                flags.append("read-only")
            lines.append(f"  {s.name} ({', '.join(flags)})")
            lines.append(f"      {s.description}")
    return "\n".join(lines)
