"""load_rig(): the checked-in rig.yaml loads, and a broken one raises ConfigError naming
the file and the key.  Broken copies are written to tmp_path."""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from paper_tables import Q_0, TABLE_C4_DEG

from exo4_description import ConfigError, ExoModel, build_urdf, load_rig
from exo4_description.config import default_rig_path

SOURCE_RIG = Path(__file__).resolve().parents[1] / "config" / "rig.yaml"


@pytest.fixture(scope="module")
def raw() -> dict[str, Any]:
    with open(SOURCE_RIG, encoding="utf-8") as stream:
        return yaml.safe_load(stream)


def write(tmp_path: Path, tree: Any, name: str = "rig.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(tree), encoding="utf-8")
    return path


def test_default_rig_is_the_checked_in_file() -> None:
    """load_rig() with no argument finds config/rig.yaml of this source tree or its install."""
    rig = load_rig()
    assert Path(rig.source).read_text() == SOURCE_RIG.read_text()
    assert default_rig_path().name == "rig.yaml"


def test_rig_values_are_the_papers(raw: dict[str, Any]) -> None:
    """Spot checks against the paper: q_0 (Table A1), ranges (Table C4), beta."""
    rig = load_rig(SOURCE_RIG)
    np.testing.assert_allclose(rig.q_0, Q_0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.degrees(rig.joints.q_min), [r[0] for r in TABLE_C4_DEG])
    np.testing.assert_allclose(np.degrees(rig.joints.q_max), [r[1] for r in TABLE_C4_DEG])
    assert rig.beta == 0.174
    assert rig.upper_arm.k_stop == 1.0e5   # YAML 1.1 reads `1.0e5` as a string: still a number


def test_rig_arrays_are_read_only() -> None:
    """A RigConfig can be shared between threads: its arrays cannot be written."""
    rig = load_rig()
    with pytest.raises(ValueError):
        rig.q_0[0] = 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        rig.t_s = 0.002  # type: ignore[misc]


def test_missing_file_names_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match=r"cannot read rig configuration .*nope\.yaml"):
        load_rig(missing)


def test_invalid_yaml_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema_version: 1\ndh: [1, 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"bad\.yaml is not valid YAML"):
        load_rig(bad)


def test_not_a_mapping(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"list\.yaml.*expected a mapping"):
        load_rig(write(tmp_path, [1, 2], "list.yaml"))


def _drop(*keys: str | int) -> Callable[[Any], None]:
    def mutate(tree: Any) -> None:
        for key in keys[:-1]:
            tree = tree[key]
        del tree[keys[-1]]
    return mutate


def _set(value: Any, *keys: str | int) -> Callable[[Any], None]:
    def mutate(tree: Any) -> None:
        for key in keys[:-1]:
            tree = tree[key]
        tree[keys[-1]] = value
    return mutate


BROKEN = [
    ("no joints", _drop("joints"), r"rig: missing key 'joints'"),
    ("dh row without a", _drop("dh", 0, "a"), r"dh\[0\]: missing key 'a'"),
    ("range missing", _drop("joints", "range_deg"), r"joints: missing key 'range_deg'"),
    ("range shape", _set([[1, 2]], "joints", "range_deg"),
     r"joints\.range_deg: expected shape \(4, 2\)"),
    ("range reversed", _set([[120, 10], [240, 350], [-45, 140], [10, 150]], "joints",
                            "range_deg"), r"q_min < q_max"),
    ("negative mass", _set(-1.0, "links", 0, "mass"), r"link sigma_1: mass must be > 0"),
    ("inertia entry missing", _drop("links", 2, "inertia", "yz"),
     r"links\[2\]\.inertia: missing key 'yz'"),
    ("inertia not positive", _set(-1.0, "links", 0, "inertia", "xx"),
     r"link sigma_1: inertia must be symmetric positive definite"),
    ("q_0 short", _set([1.0, 2.0], "q_0"), r"q_0: expected shape \(4,\)"),
    ("q_0 NaN", _set([1.0, 2.0, 3.0, math.nan], "q_0"), r"q_0: expected finite values"),
    ("gravity text", _set("down", "gravity"), r"gravity: expected numbers"),
    ("unknown drive type", _drop("drive_types", "re40_48v"),
     r"drive_types: missing key 're40_48v'"),
    ("drive key missing", _drop("drive_types", "re40_48v", "r_a"),
     r"drive_types\.re40_48v: missing key 'r_a'"),
    ("drive key misspelt", _set(1.0, "drive_types", "re40_24v", "r_A"),
     r"drive_types\.re40_24v: unknown key\(s\) \['r_A'\]"),
    ("drive value text", _set("abc", "drive_types", "re40_24v", "l_a"),
     r"drive_types\.re40_24v\.l_a: expected a number, got 'abc'"),
    ("drive value negative", _set(-0.3, "drive_types", "re40_24v", "r_a"),
     r"drive: r_a must be a finite number > 0"),
    ("three drives", _set(["re40_24v"] * 3, "drive_of_joint"),
     r"drive_of_joint: expected 4 drive type names"),
    ("t_s out of range", _set(5, "control", "t_s"), r"control\.t_s: expected 0 < t_s < 0\.1"),
    ("negative stiffness", _set([-1.0, 1.0, 1.0], "supports", "upper_arm", "k_s"),
     r"supports\.upper_arm\.k_s: every value must be > 0"),
    ("support missing", _drop("supports", "lower_arm"), r"supports: missing key 'lower_arm'"),
    ("planner key missing", _drop("planner", "m_xi"), r"planner: missing key 'm_xi'"),
    ("bad current-loop mode", _set("pid", "current_loop", "mode"), r"current_loop\.mode"),
    ("schema version", _set(2, "schema_version"), r"schema_version: unsupported value 2"),
    ("three joint names", _set(["q1", "q2", "q3"], "joints", "name"),
     r"joints\.name: expected 4 names"),
    ("dh joint index", _set(7, "dh", 0, "joint"), r"dh row sigma_1: joint index 7"),
    ("duplicate dh frame", _set("sigma_2", "dh", 2, "frame"), r"dh: frame names must be unique"),
    ("link on unknown frame", _set("nowhere", "links", 0, "frame"),
     r"links: each frame must be a distinct dh frame"),
    ("quadrature", _set(3, "joints", "encoder_quadrature"),
     r"joints\.encoder_quadrature: expected 1, 2 or 4"),
    ("joint index text", _set("two", "dh", 1, "joint"), r"dh\[1\]\.joint: expected an integer"),
]


@pytest.mark.parametrize(("case", "mutate", "message"), BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_config_raises_config_error_naming_key(
        tmp_path: Path, raw: dict[str, Any], case: str, mutate: Callable[[Any], None],
        message: str) -> None:
    """Each defect gives a ConfigError whose message names the file and the offending key."""
    tree = copy.deepcopy(raw)
    mutate(tree)
    path = write(tmp_path, tree)
    with pytest.raises(ConfigError, match=message) as info:
        load_rig(path)
    assert str(path) in str(info.value), f"{case}: the message does not name the file"


TREE_DEFECTS = [
    ("unknown parent", _set("nowhere", "dh", 2, "parent"),
     r"dh row sigma_2p: parent 'nowhere' is neither 'base' nor the frame of an earlier row"),
    ("joint turning two parents", _set("sigma_1", "dh", 3, "parent"),
     r"dh row sigma_3: joint q3 already turns rows from 'sigma_2'"),
    ("joint without a row", lambda t: (_drop("dh", 4)(t), _drop("links", 3)(t)),
     r"no row is turned by joint\(s\) \['q4'\]"),
    ("no upper-arm row", _set("sigma_2q", "dh", 2, "frame"), r"frame 'sigma_2p' is required"),
]


@pytest.mark.parametrize(("case", "mutate", "message"), TREE_DEFECTS,
                         ids=[t[0] for t in TREE_DEFECTS])
def test_dh_rows_that_are_no_tree_are_rejected(
        tmp_path: Path, raw: dict[str, Any], case: str, mutate: Callable[[Any], None],
        message: str) -> None:
    """build_urdf (and so ExoModel) refuses dh rows it cannot turn into the URDF tree."""
    tree = copy.deepcopy(raw)
    mutate(tree)
    rig = load_rig(write(tmp_path, tree))
    with pytest.raises(ConfigError, match=message):
        build_urdf(rig)
    with pytest.raises(ConfigError, match=message):
        ExoModel(rig)


def test_a_valid_copy_elsewhere_loads(tmp_path: Path, raw: dict[str, Any]) -> None:
    """The check above is not trivially true: an unchanged copy in tmp_path loads fine."""
    rig = load_rig(write(tmp_path, copy.deepcopy(raw)))
    assert rig.source == str((tmp_path / "rig.yaml").resolve())
    np.testing.assert_array_equal(rig.q_0, load_rig().q_0)


def test_named_current_loop_designs() -> None:
    """"arm" is the defaults (no overrides), "paper" is rig.yaml's paper_design (c(s) on the
    drive alone, no roll-off, the DLTC faster); others are refused."""
    c = load_rig().current_loop
    assert c.design("arm") == ()
    paper = dict(c.design("paper"))
    assert set(paper) == {"omega_c", "position_bandwidth", "position_load_inertia",
                          "position_rolloff"}
    assert paper["position_load_inertia"] == (0.0,) * 4
    assert paper["position_rolloff"] == 0.0
    assert paper["omega_c"] > c.omega_c
    with pytest.raises(ConfigError, match="design"):
        c.design("fast")
