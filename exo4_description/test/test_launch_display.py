"""launch/display.launch.py: compiles and has the shape ros2 launch expects.

`launch` and `launch_ros` are not in the PyPI wheels used here, so the file cannot be
run in this environment; on a rig with ROS 2 Jazzy from apt it is started with
`ros2 launch exo4_description display.launch.py`.
"""

from __future__ import annotations

import ast
import py_compile
from pathlib import Path

LAUNCH = Path(__file__).resolve().parents[1] / "launch" / "display.launch.py"


def test_launch_file_compiles(tmp_path: Path) -> None:
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / "display.pyc"), doraise=True)


def test_launch_file_starts_robot_state_publisher_with_the_urdf() -> None:
    tree = ast.parse(LAUNCH.read_text(encoding="utf-8"))
    functions = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert "generate_launch_description" in functions
    strings = {node.value for node in ast.walk(tree)
               if isinstance(node, ast.Constant) and isinstance(node.value, str)}
    assert {"robot_state_publisher", "robot_description", "exo4_description",
            "exo4.urdf", "namespace", "use_sim_time"} <= strings
