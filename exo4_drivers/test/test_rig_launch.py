"""Layer 1: launch/rig.launch.py compiles (launch_ros is not installed here) and the
drive_io overrides in it are real parameters that pass drive_io's checks."""

from __future__ import annotations

import ast
import py_compile
from pathlib import Path

from exo4_drivers.drive_io_node import cross_rules, parameter_specs

LAUNCH = Path(__file__).resolve().parents[1] / "launch" / "rig.launch.py"


def test_rig_launch_compiles() -> None:
    """The file is valid Python (py_compile raises on a syntax error)."""
    py_compile.compile(str(LAUNCH), doraise=True)


def test_rig_drive_overrides_are_valid_parameters() -> None:
    """Every literal key of `rig_drive` is a drive_io parameter; together they pass."""
    tree = ast.parse(LAUNCH.read_text())
    node = next(n for n in ast.walk(tree) if isinstance(n, ast.Assign)
                and any(isinstance(t, ast.Name) and t.id == "rig_drive" for t in n.targets))
    assert isinstance(node.value, ast.Dict)
    specs = {s.name: s for s in parameter_specs()}
    values = {s.name: s.default for s in specs.values()}
    for key, value in zip(node.value.keys, node.value.values, strict=True):
        assert isinstance(key, ast.Constant) and key.value in specs, ast.dump(key)
        if isinstance(value, ast.Constant):
            assert specs[key.value].check(value.value) is None
            values[key.value] = value.value
    assert values["auto_enable"] is False
    assert values["controller"] == "current_loop"
    assert cross_rules(values) is None


def test_rig_runs_the_current_loop_inside_drive_io() -> None:
    """No separate current_loop process on the rig; drive_io is not renamed (a __node
    remap would rename the hosted current_loop too) and gets control.yaml for it."""
    tree = ast.parse(LAUNCH.read_text())
    nodes = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, "id", "") == "Node"]
    kw = [{k.arg: k.value for k in n.keywords} for n in nodes]
    executables = [k["executable"].value for k in kw]  # type: ignore[attr-defined]
    assert "current_loop" not in executables and "drive_io" in executables
    dio = kw[executables.index("drive_io")]
    assert "name" not in dio
    assert "control_yaml" in ast.dump(dio["parameters"])
