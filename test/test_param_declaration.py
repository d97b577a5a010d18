"""One declaration is enough: a throwaway run-time planner tunable, declared once on an
extension of PlannerParams with its default in a (temporary) rig.yaml, reaches the ROS
descriptor, `planner --help`, validation (refusal with a reason), the blend layout and
the recorder's parameter snapshot without any other edit (docs/howto/parameters.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from exo4_control.params import PlannerParams, blend
from exo4_control.planner_node import PlannerNode
from exo4_description.params import declaration, declarations, layout, param, values_of
from exo4_description.ros.testing import InProcessRos
from exo4_drivers.recorder_node import ParameterSnapshot
from rclpy.parameter import Parameter

from exo4_control import planner_node
from exo4_description.config import default_rig_path, load_rig

pytestmark = [pytest.mark.ros, pytest.mark.timeout(60)]


@dataclass(frozen=True)
class WithThrowaway(PlannerParams):
    """PlannerParams plus one tunable: the only declaration the addition needs."""

    throwaway_gain: float = param(unit="1/s", rig="planner.throwaway_gain", rule=">= 0",
                                  bounds=(0.0, 10.0), runtime=True,
                                  description="throwaway gain g_t of no equation")


@pytest.fixture
def rig_path(tmp_path: Path) -> Path:
    tree = yaml.safe_load(default_rig_path().read_text(encoding="utf-8"))
    tree["planner"]["throwaway_gain"] = 2.5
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


def test_help_lists_it(rig_path: Path, monkeypatch: pytest.MonkeyPatch,
                       capsys: pytest.CaptureFixture[str]) -> None:
    """`planner --help` shows the new parameter, its default from rig.yaml, range, unit."""
    rig = load_rig(rig_path)
    monkeypatch.setattr(planner_node, "load_rig", lambda: rig)
    monkeypatch.setattr(PlannerNode, "core_type", WithThrowaway)
    assert planner_node.main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "throwaway_gain (double, default 2.5, range [0.0, 10.0])" in out
    assert "throwaway gain g_t of no equation [1/s]" in out


def test_the_node_declares_refuses_blends_and_the_recorder_snapshots_it(
        rig_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Descriptor (range, run-time), refusal with a reason, the new value in the core's
    target, and the value in the recorder's parameter snapshot."""
    rig = load_rig(rig_path)
    monkeypatch.setattr(PlannerNode, "core_type", WithThrowaway)
    with InProcessRos() as ros:
        node = ros.add(PlannerNode(rig=rig, context=ros.context, namespace=ros.namespace))
        assert isinstance(node, PlannerNode)
        desc = node.describe_parameter("throwaway_gain")
        assert not desc.read_only and "[1/s]" in desc.description
        rng = desc.floating_point_range[0]
        assert (rng.from_value, rng.to_value) == (0.0, 10.0)
        assert node.get_parameter("throwaway_gain").value == 2.5

        refused = node.set_parameters([Parameter("throwaway_gain", value=-3.0)])[0]
        assert not refused.successful and "throwaway_gain" in refused.reason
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
