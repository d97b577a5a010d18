"""Layer 1: parameter declarations (exo4_description.params) without ROS."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
from exo4_description.errors import ConfigError
from exo4_description.params import (
    ANY_LENGTH,
    check_fields,
    declarations,
    from_rig,
    layout,
    pack,
    param,
    rig_value,
    unpack,
    values_of,
)

from exo4_description.config import RigConfig


@dataclass(frozen=True)
class Gains:
    k: np.ndarray = param(shape=3, unit="N/m", rig="supports.lower_arm.k_s", rule="> 0",
                          bounds=(1.0, 1e5), runtime=True, description="a stiffness")
    cut: float = param(unit="rad/s", rig="planner.human_acc_cutoff", rule="> 0",
                       description="a cut-off")
    mode: str = param(str, unit="-", default="a", choices=("a", "b"), description="a mode")
    loads: tuple[float, ...] = param(shape=ANY_LENGTH, unit="kg", rule=">= 0", default=(),
                                     description="any number of loads")

    def __post_init__(self) -> None:
        check_fields(self, ConfigError, "gains")


def test_declarations_are_named_after_their_fields_in_order() -> None:
    assert [d.name for d in declarations(Gains)] == ["k", "cut", "mode", "loads"]


def test_from_rig_reads_the_parsed_rig_and_converts(rig: RigConfig) -> None:
    """Defaults come from the (possibly perturbed) RigConfig; arrays are read-only."""
    g = from_rig(Gains, rig)
    np.testing.assert_array_equal(g.k, rig.lower_arm.k_s)
    assert not g.k.flags.writeable and g.cut == rig.planner.human_acc_cutoff
    soft = dataclasses.replace(rig, lower_arm=dataclasses.replace(rig.lower_arm,
                                                                   k_s=np.full(3, 300.0)))
    np.testing.assert_array_equal(from_rig(Gains, soft).k, [300.0] * 3)
    assert rig_value(rig, "control.t_s") == rig.t_s
    assert rig_value(rig, "drives.v_c_max") == [d.v_c_max for d in rig.drives]


@pytest.mark.parametrize(("field", "value", "message"), [
    ("k", [1.0, 2.0], r"gains.k: expected shape \(3,\)"), ("k", [1.0, -2.0, 3.0], "> 0"),
    ("k", [1.0, 2e5, 3.0], "outside the allowed range"), ("cut", float("nan"), "finite"),
    ("mode", "c", "one of"), ("loads", (1.0, -1.0), ">= 0"), ("cut", "fast", "number"),
])
def test_bad_values_are_refused_with_the_name_and_the_rule(rig: RigConfig, field: str,
                                                          value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        from_rig(Gains, rig, **{field: value})


def test_unknown_overrides_are_refused(rig: RigConfig) -> None:
    with pytest.raises(ConfigError, match="unknown"):
        from_rig(Gains, rig, kk=1.0)


def test_a_declaration_needs_exactly_one_default_source() -> None:
    with pytest.raises(ConfigError, match="exactly one"):
        param(unit="s", description="x")
    with pytest.raises(ConfigError, match="exactly one"):
        param(unit="s", description="x", rig="control.t_s", default=1.0)


def test_pack_and_values_of() -> None:
    @dataclass(frozen=True)
    class Two:
        a: float = param(unit="-", default=1.0, description="a")
        b: np.ndarray = param(shape=2, unit="-", default=(2.0, 3.0), description="b")

        def __post_init__(self) -> None:
            check_fields(self, ConfigError, "two")

    t = Two(a=1.0, b=np.array([2.0, 3.0]))
    assert layout(Two) == {"a": slice(0, 1), "b": slice(1, 3)}
    np.testing.assert_array_equal(pack(t), [1.0, 2.0, 3.0])
    assert values_of(unpack(Two, [4.0, 5.0, 6.0])) == {"a": 4.0, "b": (5.0, 6.0)}
