"""Layer 1: launch/rig.launch.py, run against stand-ins of launch / launch_ros (not
installed here), starts the nodes of exo4_description.graph.rig_layout(), each with real
parameters files and declared parameters; drive_io's overrides pass its checks; the
layout's gates agree with what drive_io declares."""

from __future__ import annotations

from pathlib import Path

import pytest
from exo4_description.ros.launch_stubs import launched_nodes, layout_nodes
from exo4_drivers.drive_io_node import cross_rules, parameter_specs
from exo4_drivers.recorder_node import SPECS as RECORDER_SPECS
from exo4_drivers.support_sensing_node import parameter_specs as support_specs

from exo4_description import graph

REPO = Path(__file__).resolve().parents[2]
LAUNCH = REPO / "exo4_drivers" / "launch" / "rig.launch.py"
DRIVE_IO = {s.name: s for s in parameter_specs()}
# exo4_control's nodes are checked by test/test_install_layout.py (the packages
# together); here they must get their YAML only.
DECLARED = {
    "drive_io": set(DRIVE_IO),
    "support_sensing": {s.name for s in support_specs()},
    "trial_recorder": {s.name for s in RECORDER_SPECS},
}


def source_share(package: str) -> Path:
    return REPO / package


@pytest.mark.parametrize("args", [{}, {"record": "true", "bag": "/data/run1"},
                                  {"backend": "topic", "namespace": "/exo4b"}])
def test_rig_launch_starts_the_rig_layout(args: dict[str, str]) -> None:
    """Same nodes, order, names, files and parameter values as the spec; the files
    exist and every parameter is one the node declares."""
    declared, nodes = launched_nodes(LAUNCH, args, share=source_share)
    layout = graph.rig_layout()
    assert [a.name for a in declared] == [a.name for a in layout.arguments]
    assert nodes == layout_nodes(layout, args, share=source_share)
    names = [n.executable for n in nodes]
    assert ("trial_recorder" in names) == (args.get("record") == "true")
    assert {"drive_io", "support_sensing", "planner"} <= set(names)
    for node in nodes:
        assert node.namespace == args.get("namespace", "/exo4")
        assert node.files and all(f.is_file() for f in node.files), node
        declared = DECLARED.get(node.executable, set())
        assert set(node.params) <= declared, (node.executable, set(node.params) - declared)


def test_rig_drive_overrides_are_valid_parameters() -> None:
    """drive_io's rig values pass its checks and cross rules; the drives start disabled."""
    _, nodes = launched_nodes(LAUNCH, share=source_share)
    drive = next(n for n in nodes if n.executable == "drive_io")
    values = {name: spec.default for name, spec in DRIVE_IO.items()}
    for key, value in drive.params.items():
        assert DRIVE_IO[key].check(value) is None, (key, value)
        values[key] = value
    assert values["auto_enable"] is False and values["sample_timeout"] > 0
    assert cross_rules(values) is None


def test_the_gates_match_what_drive_io_declares() -> None:
    """A gate left off after drive_io gained the parameter (or on without it) fails here:
    set exo4_description.graph.CANOPEN_BACKEND / CURRENT_LOOP_IN_DRIVE_IO accordingly."""
    assert graph.CANOPEN_BACKEND == ("canopen_config" in DRIVE_IO), \
        "exo4_description.graph.CANOPEN_BACKEND disagrees with drive_io's parameters"
    assert graph.CURRENT_LOOP_IN_DRIVE_IO == ("controller" in DRIVE_IO), \
        "exo4_description.graph.CURRENT_LOOP_IN_DRIVE_IO disagrees with drive_io's parameters"


def test_the_gated_layouts() -> None:
    """Current loop in drive_io's thread: no current_loop process, drive_io not renamed
    (a __node remap would rename the hosted node too), control.yaml and
    controller: current_loop given to it.  canopen: the default backend, its config
    file an argument.  (The parameter names are checked against drive_io above, once
    the gates are on.)"""
    hosted = graph.rig_layout(current_loop_in_drive_io=True, canopen=False)
    assert "current_loop" not in [n.name for n in hosted.nodes]
    drive = hosted.node("drive_io")
    assert not drive.rename and graph.CONTROL_YAML in drive.files
    assert drive.params["controller"] == "current_loop"
    separate = graph.rig_layout(current_loop_in_drive_io=False, canopen=False)
    assert separate.node("drive_io").rename and "controller" not in \
        separate.node("drive_io").params
    assert separate.node("current_loop").files == (graph.CONTROL_YAML,)
    can = graph.rig_layout(canopen=True, current_loop_in_drive_io=False)
    assert can.defaults()["backend"] == "canopen"
    assert can.node("drive_io").params["canopen_config"] == graph.Arg("canopen_config")
    assert "canopen_config" in can.defaults()
    assert "canopen_config" not in graph.rig_layout(canopen=False).defaults()
