"""One declaration is enough: a throwaway run-time tunable, declared once on an extension
of PlannerParams (or of the plant node's PlantNodeParams) with its default in a
(temporary) rig.yaml, reaches the ROS descriptor, `<node> --help`, validation (refusal
with a reason), the blend layout and the parameter snapshot of a recorded bag without
any other edit (docs/howto/parameters.md)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from exo4_control.params import PlannerParams, blend
from exo4_control.planner_node import PlannerNode
from exo4_description.params import declaration, declarations, layout, param, values_of
from exo4_description.ros.testing import InProcessRos
from exo4_drivers.recorder_node import ParameterSnapshot, TrialRecorder
from exo4_sim.plant_node import PlantNode, PlantNodeParams
from rclpy.parameter import Parameter
from rosbags.rosbag2 import Reader

from exo4_control import planner_node
from exo4_description.config import default_rig_path, load_rig
from exo4_drivers import bagio
from exo4_sim import plant_node

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


@dataclass(frozen=True)
class WithThrowaway(PlannerParams):
    """PlannerParams plus one tunable: the only declaration the addition needs."""

    throwaway_gain: float = param(unit="1/s", rig="planner.throwaway_gain", rule=">= 0",
                                  bounds=(0.0, 10.0), runtime=True,
                                  description="throwaway gain g_t of no equation")


@dataclass(frozen=True)
class PlantWithThrowaway(PlantNodeParams):
    """The plant node's parameters plus one tunable: its only declaration."""

    throwaway_rate: float = param(unit="1/s", rig="plant_node.throwaway_rate", rule=">= 0",
                                  bounds=(0.0, 20.0), runtime=True,
                                  description="throwaway rate r_t of no equation")


@pytest.fixture
def rig_path(tmp_path: Path) -> Path:
    tree = yaml.safe_load(default_rig_path().read_text(encoding="utf-8"))
    tree["planner"]["throwaway_gain"] = 2.5
    tree["plant_node"] = {"throwaway_rate": 7.5}
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(tree), encoding="utf-8")
    return path


def test_the_core_takes_the_default_from_rig_yaml_validates_and_blends(rig_path: Path) -> None:
    """from_rig reads planner.throwaway_gain; the rule and bounds refuse bad values; the
    packed layout and blend carry it."""
    rig = load_rig(rig_path)
    a = WithThrowaway.from_rig(rig)
    assert a.throwaway_gain == 2.5
    with pytest.raises(Exception, match=r"planner.throwaway_gain.*>= 0"):
        WithThrowaway.from_rig(rig, throwaway_gain=-1.0)
    with pytest.raises(Exception, match=r"throwaway_gain.*outside the allowed range"):
        WithThrowaway.from_rig(rig, throwaway_gain=11.0)
    b = WithThrowaway.from_rig(rig, throwaway_gain=4.5)
    assert "throwaway_gain" in layout(WithThrowaway)
    mid = blend(a, b, 0.5)
    assert isinstance(mid, WithThrowaway) and math.isclose(mid.throwaway_gain, 3.5)
    assert values_of(b)["throwaway_gain"] == 4.5
    assert declaration(WithThrowaway, "throwaway_gain").rig == "planner.throwaway_gain"


def test_the_node_declares_refuses_blends_and_the_recorder_snapshots_it(
        rig_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Descriptor (range, run-time), refusal with a reason, the new value in the core's
    target, and the value in the recorder's parameter snapshot."""
    rig = load_rig(rig_path)
    monkeypatch.setattr(PlannerNode, "core_type", WithThrowaway)
    with InProcessRos() as ros:
        node = ros.add(PlannerNode(rig=rig, context=ros.context, namespace=ros.namespace))
        assert isinstance(node, PlannerNode)
        _declared_and_refused(node, "throwaway_gain", (0.0, 10.0), 2.5, -3.0)

        core = node.params.core
        assert isinstance(core, WithThrowaway) and core.throwaway_gain == 2.5
        ok = node.set_parameters([Parameter("throwaway_gain", value=3.0)])[0]
        assert ok.successful, ok.reason
        core = node.params.core
        assert isinstance(core, WithThrowaway) and core.throwaway_gain == 3.0
        np.testing.assert_array_equal(node.core.params.pack()[-1:], [3.0])

        probe = ros.node("snapshot_probe")
        snap = ParameterSnapshot(probe, [node.get_fully_qualified_name()], when="start",
                                 timeout=30.0)
        ros.wait_for(lambda: (snap.poll(), snap.done)[1], 30.0, "the parameter snapshot")
        taken = snap.result()["nodes"][node.get_fully_qualified_name()]
        assert taken["throwaway_gain"] == 3.0
        snap.destroy()


def _declared_and_refused(node: Any, name: str, bounds: tuple[float, float], default: float,
                          bad: float) -> None:
    """The node declares `name` run-time, with its unit, range and rig.yaml default, and
    refuses `bad` with a reason that names it."""
    desc = node.describe_parameter(name)
    assert not desc.read_only and "[1/s]" in desc.description
    rng = desc.floating_point_range[0]
    assert (rng.from_value, rng.to_value) == bounds
    assert node.get_parameter(name).value == default
    refused = node.set_parameters([Parameter(name, value=bad)])[0]
    assert not refused.successful and name in refused.reason


_HELP_CASES: dict[str, tuple[Any, ...]] = {
    "planner": (planner_node, PlannerNode, "core_type", WithThrowaway,
                ("throwaway_gain (double, default 2.5, range [0.0, 10.0])",
                 "throwaway gain g_t of no equation [1/s]")),
    "plant": (plant_node, PlantNode, "params_type", PlantWithThrowaway,
              ("throwaway_rate (double, default 7.5, range [0.0, 20.0])",
               "throwaway rate r_t of no equation [1/s]")),
}


@pytest.mark.parametrize("node", sorted(_HELP_CASES))
def test_help_lists_it(node: str, rig_path: Path, monkeypatch: pytest.MonkeyPatch,
                       capsys: pytest.CaptureFixture[str]) -> None:
    """`<node> --help` shows the new parameter, its default from rig.yaml, range, unit."""
    module, node_class, attribute, extended, lines = _HELP_CASES[node]
    rig = load_rig(rig_path)
    monkeypatch.setattr(module, "load_rig", lambda: rig)
    monkeypatch.setattr(node_class, attribute, extended)
    assert module.main(["--help"]) == 0
    out = capsys.readouterr().out
    for line in lines:
        assert line in out


def test_the_plant_declares_it_and_a_recorded_bag_holds_it(
        rig_path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The plant node declares the new parameter (descriptor: range, run-time, unit), its
    frozen parameters carry it, a bad value is refused with a reason, and the trial
    recorder's bag holds its value in the stored parameter snapshots."""
    rig = load_rig(rig_path)
    monkeypatch.setattr(PlantNode, "params_type", PlantWithThrowaway)
    with InProcessRos() as ros:
        node = ros.add(PlantNode(rig=rig, context=ros.context, namespace=ros.namespace,
                                 parameter_overrides=[Parameter("autostart", value=False)]))
        assert isinstance(node, PlantNode)
        _declared_and_refused(node, "throwaway_rate", (0.0, 20.0), 7.5, -1.0)
        ok = node.set_parameters([Parameter("throwaway_rate", value=4.0)])[0]
        assert ok.successful, ok.reason
        p = node.params
        assert isinstance(p, PlantWithThrowaway) and p.throwaway_rate == 4.0

        rec = TrialRecorder(context=ros.context, namespace=ros.namespace,
                            parameter_overrides=[
                                Parameter("output", value=str(tmp_path / "bag")),
                                Parameter("snapshot_delay", value=0.0),
                                Parameter("snapshot_timeout", value=30.0)])
        ros.add(rec)
        plant = node.get_fully_qualified_name()
        ros.wait_for(lambda: rec._snapshots_written >= 1 and plant in rec._snapshotted,
                     60.0, "the recorder's parameter snapshot of the plant")
        bag = rec.finish(ros.executor)
    with Reader(bag) as reader:
        snaps = [json.loads(bagio.jazzy_typestore().deserialize_cdr(raw, c.msgtype).data)
                 for c, _t, raw in reader.messages()
                 if c.topic.endswith(bagio.PARAMETERS_TOPIC)]
        custom = dict(reader.storage.metadata.custom or {})
    with_plant = [s["nodes"][plant] for s in snaps if plant in s["nodes"]]
    assert with_plant and all(n["throwaway_rate"] == 4.0 for n in with_plant), snaps
    merged = json.loads(custom[bagio.CUSTOM_PARAMETERS])
    assert merged["nodes"][plant]["throwaway_rate"] == 4.0


def parameter_table() -> str:
    """The declared parameters of the nodes as Markdown (EXO4_PARAMETER_TABLE=<file> writes
    it there: generated on demand, so that adding a parameter stays three edits)."""
    from exo4_control.current_loop_node import CurrentLoopNodeParams
    from exo4_control.params import CurrentLoopParams
    from exo4_control.planner_node import PlannerNodeParams
    from exo4_description.params import table
    from exo4_drivers.drive_io_node import DriveIoSettings
    parts = ["# Declared parameters\n", "Generated from the declarations "
             "(exo4_description.params.table).  Defaults name their rig.yaml path.\n"]
    for title, cls in (("planner (PlannerNodeParams)", PlannerNodeParams),
                       ("planner core (PlannerParams)", PlannerParams),
                       ("current_loop (CurrentLoopNodeParams)", CurrentLoopNodeParams),
                       ("current_loop core (CurrentLoopParams)", CurrentLoopParams),
                       ("drive_io (DriveIoSettings)", DriveIoSettings)):
        parts.append(f"## {title}\n\n{table(cls)}\n")
    return "\n".join(parts)


def test_the_parameter_table_lists_every_declaration() -> None:
    """The docs table derives from the declarations: every planner parameter is a row,
    with its unit and rig.yaml path."""
    import os
    text = parameter_table()
    target = os.environ.get("EXO4_PARAMETER_TABLE")
    if target:
        Path(target).write_text(text, encoding="utf-8")
    for decl in declarations(PlannerParams):
        assert f"| `{decl.name}` | {decl.unit} | rig.yaml `{decl.rig}` |" in text
