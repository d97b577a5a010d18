"""Layer 1: exo4_description.graph, the node graph as data: a layout refuses a launch
argument it does not declare; values resolve for given arguments; the layouts hold the
nodes each launch file starts."""

from __future__ import annotations

import pytest
from exo4_description.errors import ConfigError
from exo4_description.params import rig_default

from exo4_description import graph


def test_a_layout_refuses_an_undeclared_argument() -> None:
    node = graph.NodeEntry("n", "pkg", "n", params={"x": graph.Arg("missing")})
    with pytest.raises(ConfigError, match=r"node n: launch arguments \['missing'\]"):
        graph.Layout("t", (), (node,))
    with pytest.raises(ConfigError, match="type must be one of"):
        graph.Arg("a", "double")


def test_values_resolve_from_text_and_typed_arguments() -> None:
    args = {"k": "312.0", "mode": "lockstep", "seed": "7", "noise": "false"}
    assert graph.resolve(graph.ArgVector("k"), args) == [312.0] * 3
    assert graph.resolve(graph.ArgEquals("mode", "lockstep"), args) is True
    assert graph.resolve(graph.ArgEquals("mode", "lockstep"), {"mode": "free_running"}) is False
    assert graph.resolve(graph.Arg("seed", "int"), args) == 7
    assert graph.resolve(graph.Arg("noise", "bool"), args) is False
    assert graph.resolve(graph.Arg("noise", "bool"), {"noise": True}) is True
    assert graph.resolve(0.05, args) == 0.05
    with pytest.raises(ConfigError, match="expected true or false"):
        graph.resolve(graph.Arg("mode", "bool"), args)


def test_sim_layout_nodes_and_defaults() -> None:
    sim = graph.sim_layout()
    assert [n.name for n in sim.nodes] == ["trial_recorder", "plant", "drive_io",
                                           "support_sensing", "planner", "current_loop"]
    assert sim.node("trial_recorder").when == "record"
    assert float(sim.defaults()["k_s_la"]) == rig_default("supports.lower_arm.k_s", 0)
    assert "use_sim_time" not in sim.node("plant").params   # it publishes /clock
    with pytest.raises(ConfigError, match="no node 'x'"):
        sim.node("x")


def test_rig_layout_is_free_running_and_starts_disabled() -> None:
    rig = graph.rig_layout()
    assert all("use_sim_time" not in n.params for n in rig.nodes)
    assert rig.node("drive_io").params["auto_enable"] is False
    assert rig.node("drive_io").params["backend"] == graph.Arg("backend")
    assert rig.node("trial_recorder").when == "record"
