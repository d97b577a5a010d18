"""Layer 1: config/drivers.yaml holds exactly the nodes' own defaults, in the /** form."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from exo4_drivers import drive_io_node, support_sensing_node

YAML = Path(__file__).resolve().parents[1] / "config" / "drivers.yaml"
NODES = {"drive_io": drive_io_node.parameter_specs(),
         "support_sensing": support_sensing_node.parameter_specs()}
# Defaults that come from rig.yaml stay out of drivers.yaml (one source for rig numbers).
RIG_DERIVED = {"t_s", "v_c_max", "dq_trip", "tau_trip", "torque_gain", "torque_offset",
               "soft_wall", "velocity_cutoff", "watchdog_periods", "frozen_samples",
               "analog_range",
               "upper_arm.force_gain", "upper_arm.force_offset", "upper_arm.force_limit",
               "lower_arm.force_gain", "lower_arm.force_offset", "lower_arm.force_limit"}


def load() -> dict:  # type: ignore[type-arg]
    with open(YAML, encoding="utf-8") as stream:
        return yaml.safe_load(stream)


def test_wildcard_form_and_node_names() -> None:
    """A '/**/<node>' block with ros__parameters per node (and only exo4_drivers nodes)."""
    blocks = load()
    assert {f"/**/{name}" for name in NODES} <= set(blocks)
    assert set(blocks) <= {f"/**/{name}" for name in (*NODES, "trial_recorder")}
    assert all(set(b) == {"ros__parameters"} for b in blocks.values())


@pytest.mark.parametrize("name", sorted(NODES))
def test_every_value_is_the_declared_default(name: str) -> None:
    """Each key is a declared parameter, passes its checks and equals the code default;
    every parameter that is not rig-derived is listed."""
    params = load()[f"/**/{name}"]["ros__parameters"]
    specs = {s.name: s for s in NODES[name]}
    for key, value in params.items():
        assert key in specs, f"{name}: {key} is not a parameter of the node"
        value = tuple(value) if isinstance(value, list) else value
        assert specs[key].check(value) is None
        assert value == specs[key].default, f"{name}.{key}: {value!r} != {specs[key].default!r}"
        assert type(value) is type(specs[key].default), f"{name}.{key}: type differs"
    missing = set(specs) - set(params) - RIG_DERIVED
    assert not missing, f"{name}: not in drivers.yaml: {sorted(missing)}"
