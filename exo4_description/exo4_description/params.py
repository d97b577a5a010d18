"""Parameter declarations: one `param(...)` per tunable, on the field of its frozen dataclass.

A declaration holds the name (the field's), type and shape, unit, rule and bounds,
whether it may change at run time, a one-line description with the paper's symbol, and
the rig.yaml path of its default.  Validation, `from_rig`, the packed layout, the value
snapshot and the parameter table derive from it here; the ROS descriptors and `--help`
derive from it in `exo4_description.ros.params` (`specs_of`).  How to add a parameter:
docs/howto/parameters.md.  No rclpy here: the cores use this module.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError, Exo4Error

if TYPE_CHECKING:
    from .config import RigConfig

__all__ = ["ANY_LENGTH", "Param", "param", "declarations", "declaration", "check_fields",
           "rig_value", "rig_default", "rig_field", "default_of", "nyquist_bounds",
           "from_rig", "from_values", "values_of", "layout", "pack", "unpack", "table"]

ANY_LENGTH = -1
_KEY = "exo4.param"
_RULES = ("> 0", ">= 0")
T = TypeVar("T")
Vec = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class Param:
    """One declared parameter (see the module docstring).

    kind: float, int, bool or str; shape: None for a scalar, n for exactly n values,
    ANY_LENGTH for any number; rule: "> 0" or ">= 0" (every value); bounds: inclusive
    (low, high) range; below_nyquist: must stay below pi/t_s (checked against the rig's
    control.t_s where one is known); runtime: may change while running (else read-only);
    rig: dotted rig.yaml path of the default (a `*` in it stands for the prefix a class
    declared once for several instances is used with, `ros.params.specs_of(prefix=)`);
    default: the default when there is no rig path (ROS-side settings only; a rig.yaml
    value is never restated here).
    """

    kind: type
    shape: int | None
    unit: str
    description: str
    rig: str | None = None
    default: Any = None
    rule: str | None = None
    bounds: tuple[float, float] | None = None
    below_nyquist: bool = False
    runtime: bool = False
    choices: tuple[str, ...] | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in (float, int, bool, str):
            raise ConfigError(f"param {self.name}: kind must be float, int, bool or str")
        if (self.rig is None) == (self.default is None):
            raise ConfigError(f"param {self.name}: give exactly one of rig= (the rig.yaml "
                              f"path of the default) and default=")
        if self.rule is not None and self.rule not in _RULES:
            raise ConfigError(f"param {self.name}: rule must be one of {_RULES}")
        if self.bounds is not None and not self.bounds[0] <= self.bounds[1]:
            raise ConfigError(f"param {self.name}: bounds need low <= high")

    @property
    def is_array(self) -> bool:
        return self.shape is not None

    def check(self, value: Any, where: str = "") -> str | None:
        """Why `value` is not acceptable, or None.  `where` prefixes the name."""
        name = f"{where}.{self.name}" if where else self.name
        items: list[Any]
        if self.is_array:
            if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
                return f"{name}: expected a sequence of values, got {value!r}"
            items = list(np.asarray(value).tolist()) if isinstance(value, np.ndarray) \
                else list(value)
            if self.shape != ANY_LENGTH and len(items) != self.shape:
                return (f"{name}: expected shape ({self.shape},) (exactly {self.shape} "
                        f"values), got ({len(items)},) ({value!r})")
        else:
            items = [value]
        for item in items:
            reason = self._check_item(item, name)
            if reason is not None:
                return reason
        return None

    def _check_item(self, item: Any, name: str) -> str | None:
        if self.kind is str:
            if not isinstance(item, str):
                return f"{name}: expected a string, got {item!r}"
            if self.choices is not None and item not in self.choices:
                return f"{name}: expected one of {list(self.choices)}, got {item!r}"
            return None
        if self.kind is bool:
            return None if isinstance(item, bool | np.bool_) else \
                f"{name}: expected true or false, got {item!r}"
        if isinstance(item, bool) or not isinstance(item, int | float | np.number):
            return f"{name}: expected a number, got {item!r}"
        x = float(item)
        if not math.isfinite(x):
            return f"{name}: expected finite values, got {item!r}"
        if self.kind is int and x != int(item):
            return f"{name}: expected an integer, got {item!r}"
        if (self.rule == "> 0" and x <= 0) or (self.rule == ">= 0" and x < 0):
            return f"{name}: every value must be {self.rule}, got {item!r}"
        if self.bounds is not None and not self.bounds[0] <= x <= self.bounds[1]:
            return (f"{name}: {item!r} is outside the allowed range "
                    f"[{self.bounds[0]:g}, {self.bounds[1]:g}]")
        return None

    def convert(self, value: Any) -> Any:
        """The checked value as the dataclass holds it: a float/int/str/bool, a read-only
        float64 array for fixed-length numeric arrays, else a tuple."""
        if not self.is_array:
            return self.kind(value)
        if self.kind in (float, int) and self.shape != ANY_LENGTH:
            arr = np.array(value, dtype=np.float64)
            arr.setflags(write=False)
            return arr
        return tuple(self.kind(v) for v in value)

    def plain(self, value: Any) -> Any:
        """`value` as plain Python (tuples for arrays): what ROS and a bag hold."""
        if self.is_array:
            return tuple(self.kind(v) for v in np.asarray(value).tolist()) \
                if isinstance(value, np.ndarray) else tuple(self.kind(v) for v in value)
        return self.kind(value)

    def help_line(self) -> str:
        return f"{self.description} [{self.unit}]"


def param(kind: type = float, shape: int | None = None, *, unit: str, description: str,
          rig: str | None = None, default: Any = None, rule: str | None = None,
          bounds: tuple[float, float] | None = None, below_nyquist: bool = False,
          runtime: bool = False, choices: tuple[str, ...] | None = None) -> Any:
    """Declare a dataclass field as a parameter (a `dataclasses.field` without a default:
    the default lives in rig.yaml, or in `default` for ROS-side settings)."""
    decl = Param(kind=kind, shape=shape, unit=unit, description=description, rig=rig,
                 default=default, rule=rule, bounds=bounds, below_nyquist=below_nyquist,
                 runtime=runtime, choices=choices, name="<field>")
    return dataclasses.field(metadata={_KEY: decl})


_DECLARED: dict[type, tuple[Param, ...]] = {}


def declarations(cls: type) -> tuple[Param, ...]:
    """The declared parameters of a dataclass, in field order, named after the fields."""
    found = _DECLARED.get(cls)
    if found is None:
        found = _DECLARED[cls] = tuple(
            dataclasses.replace(f.metadata[_KEY], name=f.name)
            for f in dataclasses.fields(cls) if _KEY in f.metadata)
    return found


def declaration(cls: type, name: str) -> Param:
    """The declaration of field `name` of `cls`."""
    for decl in declarations(cls):
        if decl.name == name:
            return decl
    raise ConfigError(f"{cls.__name__}: no declared parameter {name!r}")


def check_fields(obj: Any, error: type[Exo4Error], where: str) -> None:
    """Check and convert every declared field of a frozen dataclass in place (for
    `__post_init__`); raise `error` with the reason on the first bad one."""
    for decl in declarations(type(obj)):
        value = getattr(obj, decl.name)
        reason = decl.check(value, where)
        if reason is not None:
            raise error(reason)
        object.__setattr__(obj, decl.name, decl.convert(value))


def rig_value(rig: RigConfig, path: str) -> Any:
    """The value at a dotted rig.yaml path: from the parsed (possibly perturbed)
    `RigConfig` where it holds that path, else from the file's tree."""
    obj: Any = rig
    for key in path.split("."):
        if isinstance(obj, Mapping):
            if key not in obj:
                break
            obj = obj[key]
        elif hasattr(obj, key):
            obj = getattr(obj, key)
        elif isinstance(obj, tuple) and obj and all(hasattr(o, key) for o in obj):
            obj = [getattr(o, key) for o in obj]     # e.g. drives.v_c_max, one per drive
        else:
            break
    else:
        return obj
    node: Any = rig.tree
    for key in path.split("."):
        if not isinstance(node, Mapping) or key not in node:
            raise ConfigError(f"rig configuration {rig.source or ''}: missing key {path!r} "
                              f"(a declared parameter's default)")
        node = node[key]
    return node


def rig_default(path: str, item: int | None = None) -> Any:
    """The value at `path` of the installed rig.yaml (its element `item` if given), as
    plain Python: the default of an option that would otherwise restate a rig value."""
    from .config import load_rig
    value = rig_value(load_rig(), path)
    if item is not None:
        value = value[item]
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def rig_field(path: str, item: int | None = None) -> Any:
    """A dataclass field whose default is `rig_default(path, item)`."""
    return dataclasses.field(default_factory=lambda: rig_default(path, item))


def default_of(decl: Param, rig: RigConfig) -> Any:
    """The declared default: the rig.yaml value at `decl.rig`, else `decl.default`."""
    value = rig_value(rig, decl.rig) if decl.rig is not None else decl.default
    if isinstance(value, str) and decl.kind is float:
        value = float(value)      # PyYAML reads 1.0e5 (no exponent sign) as a string
    if isinstance(value, list) and decl.kind is float:
        value = [float(v) for v in value]
    return value


def nyquist_bounds(decl: Param, t_s: float | None) -> tuple[float, float] | None:
    """decl.bounds with the upper end capped just under pi/t_s when below_nyquist."""
    if not decl.below_nyquist or t_s is None:
        return decl.bounds
    low, high = decl.bounds if decl.bounds is not None else (-math.inf, math.inf)
    return low, min(high, math.pi / t_s * (1 - 1e-9))


def from_rig(cls: type[T], rig: RigConfig, error: type[Exo4Error] = ConfigError,
             where: str = "", **overrides: Any) -> T:
    """An instance of `cls` with every declared default from `rig`, and overrides."""
    decls = declarations(cls)
    unknown = set(overrides) - {d.name for d in decls}
    if unknown:
        raise error(f"{where or cls.__name__}: unknown parameter(s) {sorted(unknown)}; "
                    f"known: {sorted(d.name for d in decls)}")
    values = {d.name: default_of(d, rig) for d in decls}
    values.update(overrides)
    return cls(**values)


def from_values(cls: type[T], values: Mapping[str, Any], /, *, prefix: str = "",
                **fields: Any) -> T:
    """An instance of `cls` from {prefix + name: value} of its declared fields (other
    names are ignored) and the undeclared `fields`."""
    return cls(**{d.name: values[prefix + d.name] for d in declarations(cls)}, **fields)


def values_of(obj: Any) -> dict[str, Any]:
    """{name: plain value} of every declared field: the snapshot a bag or a ROS
    `ros__parameters` block holds."""
    return {d.name: d.plain(getattr(obj, d.name)) for d in declarations(type(obj))}


def _width(decl: Param) -> int:
    if decl.kind is not float or decl.shape == ANY_LENGTH:
        raise ConfigError(f"param {decl.name}: only float scalars and fixed-length float "
                          f"arrays can be packed")
    return 1 if decl.shape is None else decl.shape


def layout(cls: type) -> dict[str, slice]:
    """Where each declared field sits in `pack(obj)`."""
    out: dict[str, slice] = {}
    i = 0
    for decl in declarations(cls):
        n = _width(decl)
        out[decl.name] = slice(i, i + n)
        i += n
    return out


def pack(obj: Any) -> Vec:
    """Every declared (float) field as one flat vector, in `layout` order."""
    return np.concatenate([np.atleast_1d(np.asarray(getattr(obj, d.name), dtype=np.float64))
                           for d in declarations(type(obj))])


def unpack(cls: type[T], vector: ArrayLike) -> T:
    """Inverse of `pack` (the constructor validates)."""
    v = np.asarray(vector, dtype=np.float64)
    values: dict[str, Any] = {}
    for decl in declarations(cls):
        sl = layout(cls)[decl.name]
        values[decl.name] = float(v[sl][0]) if decl.shape is None else v[sl].copy()
    return cls(**values)


def _format(value: Any) -> str:
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(_format(v) for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else str(value)


def table(cls: type, rig: RigConfig | None = None) -> str:
    """The declared parameters of `cls` as a Markdown table (for docs/)."""
    lines = ["| name | unit | default | run time | description |", "|---|---|---|---|---|"]
    for d in declarations(cls):
        if rig is not None:
            default = _format(default_of(d, rig))
        else:
            default = f"rig.yaml `{d.rig}`" if d.rig else _format(d.default)
        lines.append(f"| `{d.name}` | {d.unit} | {default} | "
                     f"{'yes' if d.runtime else 'read-only'} | {d.description} |")
    return "\n".join(lines)
