"""Fixtures for every test tree (pytest finds this file at the rootdir).

rig and model are the checked-in rig and its nominal model, once per session (load_rig
is cached; ExoModel keeps only pinocchio's scratch data between calls).  ros is an
InProcessRos (own Context, private domain) for one test, probe a plain node in it.
Shared code that is not a fixture lives in test/testkit.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from exo4_description.model import ExoModel
from exo4_description.ros.testing import InProcessRos
from rclpy.node import Node

from exo4_description.config import RigConfig, load_rig


@pytest.fixture(scope="session")
def rig() -> RigConfig:
    return load_rig()


@pytest.fixture(scope="session")
def model(rig: RigConfig) -> ExoModel:
    """Shared by the whole session: a test that changes it (gravity, ...) builds its own."""
    return ExoModel(rig)


@pytest.fixture
def ros() -> Iterator[InProcessRos]:
    """An InProcessRos for this test, shut down after it."""
    with InProcessRos() as r:
        yield r


@pytest.fixture
def probe(ros: InProcessRos) -> Node:
    """A plain node named "probe" in the test's namespace, spun by `ros`."""
    return ros.node("probe")


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The four packages colcon-built once for the session (testkit.colcon); the install
    base."""
    from testkit.colcon import colcon_build
    return colcon_build(tmp_path_factory.mktemp("colcon"))
