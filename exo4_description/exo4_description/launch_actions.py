"""A `graph.Layout` as a ROS 2 LaunchDescription: the body of the packages' launch files.

Imports `launch` and `launch_ros` (ROS 2 Jazzy from apt), so only launch files use it;
in this repository the tests run it against stand-ins (exo4_description.ros.launch_stubs).
"""

from __future__ import annotations

import importlib
from typing import Any

from .graph import Arg, ArgEquals, ArgVector, ConfigFile, Layout, Value

__all__ = ["launch_description"]


def launch_description(layout: Layout) -> Any:
    """DeclareLaunchArgument for each argument, then one Node per entry of the layout."""
    # Looked up at call time: in a source tree the packages' launch/ folders would pass
    # for a `launch` namespace package.
    def attr(module: str, name: str) -> Any:
        return getattr(importlib.import_module(module), name)

    LaunchDescription = attr("launch", "LaunchDescription")
    DeclareLaunchArgument = attr("launch.actions", "DeclareLaunchArgument")
    IfCondition = attr("launch.conditions", "IfCondition")
    LaunchConfiguration = attr("launch.substitutions", "LaunchConfiguration")
    PathJoinSubstitution = attr("launch.substitutions", "PathJoinSubstitution")
    PythonExpression = attr("launch.substitutions", "PythonExpression")
    Node = attr("launch_ros.actions", "Node")
    ParameterValue = attr("launch_ros.parameter_descriptions", "ParameterValue")
    FindPackageShare = attr("launch_ros.substitutions", "FindPackageShare")

    def file(f: ConfigFile) -> Any:
        return PathJoinSubstitution([FindPackageShare(f.package), *f.path])

    def value(v: Value) -> Any:
        if isinstance(v, Arg):
            text = LaunchConfiguration(v.name)
            kind = {"float": float, "int": int, "bool": bool}.get(v.type)
            return text if kind is None else ParameterValue(text, value_type=kind)
        if isinstance(v, ArgVector):
            text = LaunchConfiguration(v.name)
            items: list[Any] = ["["]
            for i in range(v.length):
                items += [text, ", " if i + 1 < v.length else "]"]
            return ParameterValue(items, value_type=list[float])
        if isinstance(v, ArgEquals):
            return ParameterValue(PythonExpression(
                ["'", LaunchConfiguration(v.name), f"' == {v.value!r}"]), value_type=bool)
        return v

    actions: list[Any] = [DeclareLaunchArgument(a.name, default_value=a.default,
                                                description=a.description)
                          for a in layout.arguments]
    namespace = LaunchConfiguration("namespace")
    for entry in layout.nodes:
        options: dict[str, Any] = {}
        if entry.rename:
            options["name"] = entry.name
        if entry.when is not None:
            options["condition"] = IfCondition(LaunchConfiguration(entry.when))
        parameters: list[Any] = [file(f) for f in entry.files]
        if entry.params:
            parameters.append({k: value(v) for k, v in entry.params.items()})
        actions.append(Node(package=entry.package, executable=entry.executable,
                            namespace=namespace, output="screen", parameters=parameters,
                            **options))
    return LaunchDescription(actions)
