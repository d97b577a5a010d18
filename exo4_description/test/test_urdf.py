"""The generated URDF: checked-in copy up to date, Table C4 limits, tree structure."""

from __future__ import annotations

import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from exo4_description.resources import share_file
from paper_tables import TABLE_A2, TABLE_C4_DEG

from exo4_description import (
    BASE_FRAME,
    LOWER_ARM_FRAME,
    UPPER_ARM_FRAME,
    ExoModel,
    build_urdf,
    load_rig,
)
from exo4_description.urdf import default_urdf_path, main

CHECKED_IN = Path(__file__).resolve().parents[1] / "urdf" / "exo4.urdf"
LIMITS_RAD = [(math.radians(lo), math.radians(hi)) for lo, hi in TABLE_C4_DEG]


@pytest.fixture(scope="module")
def tree() -> ET.Element:
    return ET.fromstring(CHECKED_IN.read_text(encoding="utf-8"))


def test_checked_in_urdf_is_up_to_date() -> None:
    """urdf/exo4.urdf == build_urdf(load_rig()): rerun `generate_urdf -o ...` after editing
    config/rig.yaml (the failure message says so)."""
    expected = build_urdf(load_rig())
    assert CHECKED_IN.read_text(encoding="utf-8") == expected, (
        "urdf/exo4.urdf is stale: run `generate_urdf -o exo4_description/urdf/exo4.urdf`")
    assert default_urdf_path() == CHECKED_IN
    assert share_file("urdf", "exo4.urdf").read_text(encoding="utf-8") == expected


def test_generate_urdf_writes_the_file(tmp_path: Path) -> None:
    """The console entry point writes the same text (also as a separate process)."""
    out = tmp_path / "exo4.urdf"
    assert main(["-o", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == CHECKED_IN.read_text(encoding="utf-8")
    proc = subprocess.run([sys.executable, "-m", "exo4_description.urdf"], capture_output=True,
                          text=True, timeout=60, check=True)
    assert proc.stdout == CHECKED_IN.read_text(encoding="utf-8")


def test_joint_limits_in_urdf_are_table_c4(tree: ET.Element) -> None:
    """The four revolute joints carry Table C4's ranges (degrees -> rad) in the URDF text."""
    revolute = [j for j in tree.iter("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in revolute] == ["q1", "q2", "q3", "q4"]
    for joint, (lo, hi) in zip(revolute, LIMITS_RAD, strict=True):
        limit = joint.find("limit")
        assert limit is not None
        assert float(limit.get("lower", "nan")) == pytest.approx(lo, abs=1e-9)
        assert float(limit.get("upper", "nan")) == pytest.approx(hi, abs=1e-9)
        assert joint.find("axis").get("xyz") == "0 0 1"  # type: ignore[union-attr]


def test_joint_limits_in_model_are_table_c4() -> None:
    """ExoModel.q_min/q_max and pinocchio's position limits are Table C4's."""
    model = ExoModel()
    lo = np.array([r[0] for r in LIMITS_RAD])
    hi = np.array([r[1] for r in LIMITS_RAD])
    np.testing.assert_allclose(model.q_min, lo, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.q_max, hi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.model.lowerPositionLimit, lo, rtol=0, atol=1e-9)
    np.testing.assert_allclose(model.model.upperPositionLimit, hi, rtol=0, atol=1e-9)
    assert model.within_limits(model.mid_range())
    assert not model.within_limits(model.q_min - 1e-6)
    assert not model.within_limits(model.q_max + np.array([0.0, 0.0, 0.0, 1e-6]))


def test_rated_torques_in_urdf_are_table_c4(tree: ET.Element) -> None:
    efforts = [float(j.find("limit").get("effort"))  # type: ignore[union-attr, arg-type]
               for j in tree.iter("joint") if j.get("type") == "revolute"]
    assert efforts == [18.0, 40.0, 40.0, 18.0]


def test_urdf_is_one_tree_with_the_named_frames(tree: ET.Element) -> None:
    """Every link but `base` has exactly one parent joint; the support frames exist;
    upper_arm_support hangs off sigma_2p, which q3 turns (Table A1, row 3)."""
    links = {link.get("name") for link in tree.iter("link")}
    assert {BASE_FRAME, UPPER_ARM_FRAME, LOWER_ARM_FRAME, "sigma_1", "sigma_2", "sigma_2p",
            "sigma_3"} <= links
    parent_of: dict[str, str] = {}
    for joint in tree.iter("joint"):
        child = joint.find("child").get("link")  # type: ignore[union-attr]
        assert child not in parent_of, f"{child} has two parents"
        parent_of[child] = joint.find("parent").get("link")  # type: ignore[union-attr]
    assert set(parent_of) == links - {BASE_FRAME}

    def ancestors(link: str) -> list[str]:
        out = []
        while link in parent_of:
            link = parent_of[link]
            out.append(link)
        return out

    assert ancestors(UPPER_ARM_FRAME)[:3] == ["sigma_2p", "link3", "sigma_2"]
    assert "link4" not in ancestors(UPPER_ARM_FRAME)
    assert ancestors(LOWER_ARM_FRAME)[:3] == ["link4", "sigma_3", "link3"]
    assert ancestors(LOWER_ARM_FRAME)[-1] == BASE_FRAME


def test_inertials_sit_on_the_table_a2_frames(tree: ET.Element) -> None:
    """Each Table A2 link's mass, CoG and tensor is on the frame the table names, as printed."""
    urdf_name = {"sigma_1": "sigma_1", "sigma_2": "sigma_2", "sigma_3": "sigma_3",
                 "sigma_la": LOWER_ARM_FRAME}
    inertial_links = {link.get("name"): link for link in tree.iter("link")
                      if link.find("inertial") is not None}
    assert set(inertial_links) == set(urdf_name.values())
    for frame, (mass, com, entries) in TABLE_A2.items():
        inertial = inertial_links[urdf_name[frame]].find("inertial")
        assert inertial is not None
        assert float(inertial.find("mass").get("value")) == mass  # type: ignore[union-attr, arg-type]
        xyz = [float(v) for v in inertial.find("origin").get("xyz").split()]  # type: ignore[union-attr]
        assert xyz == list(com)
        inertia = inertial.find("inertia")
        assert inertia is not None
        got = [float(inertia.get(k, "nan")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")]
        assert got == list(entries)


def test_total_mass_is_table_a2() -> None:
    """pinocchio sees all four Table A2 bodies and no other mass."""
    import pinocchio as pin

    model = ExoModel()
    total = sum(inertia.mass for inertia in model.model.inertias)
    assert total == pytest.approx(sum(v[0] for v in TABLE_A2.values()), abs=1e-12)
    assert pin.computeTotalMass(model.model) == pytest.approx(14.43, abs=1e-9)
