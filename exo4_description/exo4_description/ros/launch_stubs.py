"""Stand-ins for `launch` / `launch_ros`, for tests: run a launch file here and see its nodes.

`launched_nodes(path, args, share=...)` installs minimal `launch` and `launch_ros`
modules in sys.modules (only for the call), runs the file's
generate_launch_description(), and evaluates what it returned the way `ros2 launch`
would for the given arguments (declared defaults otherwise): which Node actions start
(IfCondition), with which namespace, parameters files and parameter values
(LaunchConfiguration, PathJoinSubstitution, FindPackageShare, PythonExpression,
ParameterValue with its value_type, launch_ros's YAML reading of plain substitutions).
"""

from __future__ import annotations

import contextlib
import os
import runpy
import sys
import types
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ..graph import Layout, resolve

__all__ = ["LaunchedNode", "launched_nodes", "layout_nodes"]


class _Sub:
    """A substitution: text for the launch arguments."""

    def text(self, env: _Env) -> str:
        raise NotImplementedError


@dataclass(frozen=True)
class _Env:
    args: Mapping[str, str]
    share: Callable[[str], Path]


def _text(sub: Any, env: _Env) -> str:
    if isinstance(sub, str):
        return sub
    if isinstance(sub, _Sub):
        return sub.text(env)
    if isinstance(sub, list | tuple):
        return "".join(_text(s, env) for s in sub)
    raise TypeError(f"not a substitution: {sub!r}")


class LaunchConfiguration(_Sub):
    def __init__(self, name: str) -> None:
        self.name = name

    def text(self, env: _Env) -> str:
        if self.name not in env.args:
            raise KeyError(f"launch argument {self.name!r} is used but not declared")
        return env.args[self.name]


class PathJoinSubstitution(_Sub):
    def __init__(self, parts: list[Any]) -> None:
        self.parts = parts

    def text(self, env: _Env) -> str:
        return os.path.join(*(_text(p, env) for p in self.parts))


class PythonExpression(_Sub):
    def __init__(self, parts: list[Any]) -> None:
        self.parts = parts

    def text(self, env: _Env) -> str:
        return str(eval(_text(self.parts, env), {}, {}))  # noqa: S307 - as launch does


class FindPackageShare(_Sub):
    def __init__(self, package: str) -> None:
        self.package = package

    def text(self, env: _Env) -> str:
        return str(env.share(self.package))


class ParameterValue:
    def __init__(self, value: Any, *, value_type: Any = None) -> None:
        self.value, self.value_type = value, value_type

    def evaluate(self, env: _Env) -> Any:
        parsed = yaml.safe_load(_text(self.value, env))
        kind = self.value_type
        if kind is float and isinstance(parsed, int) and not isinstance(parsed, bool):
            parsed = float(parsed)
        if getattr(kind, "__origin__", None) is list:
            item = kind.__args__[0]
            if not isinstance(parsed, list):
                raise TypeError(f"expected a list, got {parsed!r}")
            parsed = [item(x) if item is float and isinstance(x, int) else x for x in parsed]
            if not all(isinstance(x, item) for x in parsed):
                raise TypeError(f"expected a list of {item.__name__}, got {parsed!r}")
        elif kind is not None and not isinstance(parsed, kind):
            raise TypeError(f"expected {kind.__name__}, got {parsed!r}")
        return parsed


class DeclareLaunchArgument:
    def __init__(self, name: str, *, default_value: str | None = None,
                 description: str = "") -> None:
        self.name, self.default_value, self.description = name, default_value, description


class IfCondition:
    def __init__(self, expression: Any) -> None:
        self.expression = expression

    def holds(self, env: _Env) -> bool:
        text = _text(self.expression, env).strip().lower()
        if text not in ("true", "false", "1", "0"):
            raise ValueError(f"IfCondition: expected true or false, got {text!r}")
        return text in ("true", "1")


class Node:
    def __init__(self, **kwargs: Any) -> None:
        self.kwargs = kwargs


class LaunchDescription:
    def __init__(self, entities: list[Any]) -> None:
        self.entities = list(entities)


@dataclass(frozen=True)
class LaunchedNode:
    """A Node action that starts, evaluated."""

    package: str
    executable: str
    name: str | None                # None: no name= (the executable's own node name)
    namespace: str
    files: tuple[Path, ...]
    params: dict[str, Any]          # the dicts merged in order (later wins)


def _modules() -> dict[str, types.ModuleType]:
    found: dict[str, types.ModuleType] = {}
    layout: dict[str, dict[str, Any]] = {
        "launch": {"LaunchDescription": LaunchDescription},
        "launch.actions": {"DeclareLaunchArgument": DeclareLaunchArgument},
        "launch.conditions": {"IfCondition": IfCondition},
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration,
                                 "PathJoinSubstitution": PathJoinSubstitution,
                                 "PythonExpression": PythonExpression},
        "launch_ros": {},
        "launch_ros.actions": {"Node": Node},
        "launch_ros.parameter_descriptions": {"ParameterValue": ParameterValue},
        "launch_ros.substitutions": {"FindPackageShare": FindPackageShare},
    }
    for name, attrs in layout.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        found[name] = module
    return found


@contextlib.contextmanager
def _installed() -> Iterator[None]:
    stubs = _modules()
    saved = {name: sys.modules.get(name) for name in stubs}
    sys.modules.update(stubs)
    try:
        yield
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


def _param(value: Any, env: _Env) -> Any:
    if isinstance(value, ParameterValue):
        return value.evaluate(env)
    if isinstance(value, _Sub | list) and (not isinstance(value, list)
                                           or any(isinstance(v, _Sub) for v in value)):
        text = _text(value, env)       # launch_ros reads a substitution's text as YAML
        parsed = yaml.safe_load(text) if text else text
        return parsed if isinstance(parsed, bool | int | float | str) else text
    return value


def launched_nodes(path: Path, args: Mapping[str, str] | None = None, *,
                   share: Callable[[str], Path]) -> tuple[tuple[DeclareLaunchArgument, ...],
                                                           tuple[LaunchedNode, ...]]:
    """(the declared arguments, the nodes that start) of launch file `path` for `args`
    (text, as on the command line); `share(package)` is a package's share directory."""
    with _installed():
        module = runpy.run_path(str(path))
        description = module["generate_launch_description"]()
    if not isinstance(description, LaunchDescription):
        raise TypeError(f"{path}: generate_launch_description returned {description!r}")
    declared = tuple(e for e in description.entities if isinstance(e, DeclareLaunchArgument))
    values = {a.name: a.default_value for a in declared if a.default_value is not None}
    unknown = set(args or {}) - set(values)
    if unknown:
        raise KeyError(f"{path}: arguments {sorted(unknown)} are not declared")
    env = _Env({**values, **(args or {})}, share)
    nodes = []
    for entity in description.entities:
        if not isinstance(entity, Node):
            continue
        kw = entity.kwargs
        condition = kw.get("condition")
        if condition is not None and not condition.holds(env):
            continue
        files: list[Path] = []
        params: dict[str, Any] = {}
        for item in kw.get("parameters", []):
            if isinstance(item, dict):
                params.update({k: _param(v, env) for k, v in item.items()})
            else:
                files.append(Path(_text(item, env)))
        nodes.append(LaunchedNode(
            package=kw["package"], executable=kw["executable"], name=kw.get("name"),
            namespace=_text(kw.get("namespace", ""), env), files=tuple(files), params=params))
    return declared, tuple(nodes)


def layout_nodes(layout: Layout, args: Mapping[str, str] | None = None, *,
                 share: Callable[[str], Path]) -> tuple[LaunchedNode, ...]:
    """What a launch file built from `layout` should start for `args` (the spec's side of
    the comparison with `launched_nodes`)."""
    values = {**layout.defaults(), **(args or {})}
    nodes = []
    for entry in layout.nodes:
        if entry.when is not None and not _flag(values[entry.when]):
            continue
        nodes.append(LaunchedNode(
            package=entry.package, executable=entry.executable,
            name=entry.name if entry.rename else None, namespace=values["namespace"],
            files=tuple(share(f.package).joinpath(*f.path) for f in entry.files),
            params={k: resolve(v, values) for k, v in entry.params.items()}))
    return tuple(nodes)


def _flag(text: str) -> bool:
    return text.strip().lower() in ("true", "1")
