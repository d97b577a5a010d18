"""Data-file lookup: the ament index first, then <sys.prefix>/share, then the source tree."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from exo4_description.resources import PACKAGE, share_dir, share_file

from exo4_description import ConfigError, load_rig, resources

SOURCE_ROOT = Path(__file__).resolve().parents[1]


def make_share(prefix: Path, *, ament_marker: bool, urdf_text: str = "<robot/>\n") -> Path:
    """A fake install prefix holding share/exo4_description/{config,urdf} (and the marker)."""
    share = prefix / "share" / PACKAGE
    (share / "config").mkdir(parents=True)
    (share / "urdf").mkdir()
    (share / "config" / "rig.yaml").write_text(
        (SOURCE_ROOT / "config" / "rig.yaml").read_text(encoding="utf-8"), encoding="utf-8")
    (share / "urdf" / "exo4.urdf").write_text(urdf_text, encoding="utf-8")
    if ament_marker:
        marker = prefix / "share" / "ament_index" / "resource_index" / "packages"
        marker.mkdir(parents=True)
        (marker / PACKAGE).write_text("", encoding="utf-8")
    return share


@pytest.fixture()
def no_ament(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)


def test_source_tree_is_found_without_ament_or_install(
        no_ament: None, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Editable install (this checkout): the package's own source dir is the share dir."""
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "empty-prefix"))
    assert share_dir() == SOURCE_ROOT
    assert share_file("urdf", "exo4.urdf") == SOURCE_ROOT / "urdf" / "exo4.urdf"


def test_ament_index_comes_first(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """With the package in AMENT_PREFIX_PATH (a sourced colcon install) its share dir wins,
    even over a pip-installed <sys.prefix>/share."""
    ament_prefix = tmp_path / "install" / PACKAGE
    expected = make_share(ament_prefix, ament_marker=True, urdf_text="<robot name='ament'/>\n")
    pip_prefix = tmp_path / "venv"
    make_share(pip_prefix, ament_marker=False)
    other = tmp_path / "install" / "other_pkg"
    other.mkdir(parents=True)
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{other}:{ament_prefix}")
    monkeypatch.setattr(sys, "prefix", str(pip_prefix))
    assert share_dir() == expected
    urdf = share_file("urdf", "exo4.urdf")
    assert urdf == expected / "urdf" / "exo4.urdf"
    assert urdf.read_text(encoding="utf-8") == "<robot name='ament'/>\n"


def test_installed_package_data_when_no_ament_index(
        no_ament: None, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A non-editable pip install puts data_files under <sys.prefix>/share/exo4_description."""
    pip_prefix = tmp_path / "venv"
    expected = make_share(pip_prefix, ament_marker=False)
    monkeypatch.setattr(sys, "prefix", str(pip_prefix))
    assert share_dir() == expected
    assert share_file("config", "rig.yaml") == expected / "config" / "rig.yaml"


def test_ament_prefix_without_the_package_falls_through(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """An AMENT_PREFIX_PATH that does not hold exo4_description (ROS sourced, exo4 not built)
    does not stop the lookup."""
    unrelated = tmp_path / "opt" / "ros"
    (unrelated / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(unrelated))
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "empty-prefix"))
    assert share_dir() == SOURCE_ROOT


def test_nothing_found_raises_config_error(
        no_ament: None, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "empty-prefix"))
    monkeypatch.setattr(resources, "__file__", str(tmp_path / "a" / "b" / "resources.py"))
    with pytest.raises(ConfigError, match=r"cannot find the share directory of exo4_description"):
        share_dir()


def test_missing_data_file_is_named(no_ament: None) -> None:
    with pytest.raises(ConfigError, match=r"missing data file .*urdf/nope\.urdf"):
        share_file("urdf", "nope.urdf")


def test_default_config_follows_the_lookup(monkeypatch: pytest.MonkeyPatch,
                                           tmp_path: Path) -> None:
    """load_rig() with no path reads the rig.yaml of the share dir the lookup picked."""
    ament_prefix = tmp_path / "install" / PACKAGE
    expected = make_share(ament_prefix, ament_marker=True)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(ament_prefix))
    rig = load_rig()
    assert Path(rig.source) == (expected / "config" / "rig.yaml").resolve()
