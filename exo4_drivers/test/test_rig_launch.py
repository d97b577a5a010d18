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
    separate_decl, separate = launched_nodes(LAUNCH.with_name("rig_separate.launch.py"),
                                             args, share=source_share)
    assert separate == layout_nodes(graph.rig_layout(loop="separate"), args,
                                    share=source_share)
    assert [a.name for a in separate_decl] == [a.name for a in layout.arguments]
    assert [a.name for a in declared] == [a.name for a in layout.arguments]
    assert nodes == layout_nodes(layout, args, share=source_share)
    names = [n.executable for n in nodes]
    assert ("trial_recorder" in names) == (args.get("record") == "true")
    assert "drive_io" in names and not {"support_sensing", "planner", "current_loop"} & \
        set(names), "the rig's layout hosts the chain in drive_io"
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
    set exo4_description.graph.CANOPEN_BACKEND accordingly; drive_io hosts a chain."""
    assert graph.CANOPEN_BACKEND == ("canopen_config" in DRIVE_IO), \
        "exo4_description.graph.CANOPEN_BACKEND disagrees with drive_io's parameters"
    assert "controllers" in DRIVE_IO


def test_the_loop_layouts() -> None:
    """chained (the rig's default): one drive_io process hosting graph.CHAIN, not renamed
    (a __node remap would rename the hosted nodes too), with drivers.yaml and
    control.yaml; separate: the four processes, each with its own file.  canopen: the
    default backend, its config file an argument.  A layout name that is not one of
    graph.LOOPS is refused."""
    chained = graph.rig_layout(canopen=False)
    assert [n.name for n in chained.nodes] == ["drive_io", "trial_recorder"]
    drive = chained.node("drive_io")
    assert not drive.rename and graph.CONTROL_YAML in drive.files
    assert graph.DRIVERS_YAML in drive.files
    assert drive.params["controllers"] == list(graph.CHAIN)
    separate = graph.rig_layout(loop="separate", canopen=False)
    assert separate.node("drive_io").rename and "controllers" not in \
        separate.node("drive_io").params
    assert separate.node("current_loop").files == (graph.CONTROL_YAML,)
    assert separate.node("support_sensing").files == (graph.DRIVERS_YAML,)
    can = graph.rig_layout(canopen=True, loop="separate")
    assert can.defaults()["backend"] == "canopen"
    assert can.node("drive_io").params["canopen_config"] == graph.Arg("canopen_config")
    assert "canopen_config" in can.defaults()
    assert "canopen_config" not in graph.rig_layout(canopen=False).defaults()
    with pytest.raises(graph.ConfigError, match="loop layout"):
        graph.rig_layout(loop="hosted")
