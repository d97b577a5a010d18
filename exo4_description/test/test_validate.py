"""Bad arrays (wrong shape, NaN, inf) raise InputError naming the argument and the problem."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from exo4_description.validate import as_vector, frozen_array, positive_vector
from hypothesis import given, settings
from hypothesis import strategies as st

from exo4_description import ConfigError, Exo4Error, ExoModel, InputError

OK4 = np.array([0.5, 4.7, 0.3, 1.5])


@pytest.fixture(scope="module")
def model() -> ExoModel:
    return ExoModel()


def test_input_error_is_an_exo4_error_and_a_value_error() -> None:
    assert issubclass(InputError, Exo4Error) and issubclass(InputError, ValueError)
    assert issubclass(ConfigError, Exo4Error)


# (name, call taking (model, bad array) -> None, the argument name the message must carry)
CALLS: list[tuple[str, Callable[[ExoModel, Any], Any], str]] = [
    ("kinematics q", lambda m, x: m.kinematics(x), "q"),
    ("kinematics dq", lambda m, x: m.kinematics(OK4, x), "dq"),
    ("support_positions", lambda m, x: m.support_positions(x), "q"),
    ("frame_placement", lambda m, x: m.frame_placement(x, "sigma_1"), "q"),
    ("mass_matrix", lambda m, x: m.mass_matrix(x), "q"),
    ("coriolis q", lambda m, x: m.coriolis(x, OK4), "q"),
    ("coriolis dq", lambda m, x: m.coriolis(OK4, x), "dq"),
    ("gravity_torque", lambda m, x: m.gravity_torque(x), "q"),
    ("inverse_dynamics ddq", lambda m, x: m.inverse_dynamics(OK4, OK4, x), "ddq"),
    ("forward_dynamics tau", lambda m, x: m.forward_dynamics(OK4, OK4, x), "tau"),
    ("potential_energy", lambda m, x: m.potential_energy(x), "q"),
    ("kinetic_energy dq", lambda m, x: m.kinetic_energy(OK4, x), "dq"),
    ("q_from_measured", lambda m, x: m.q_from_measured(x), "q_m"),
    ("measured_from_q", lambda m, x: m.measured_from_q(x), "q"),
    ("within_limits", lambda m, x: m.within_limits(x), "q"),
]
BAD = [
    ("too short", np.zeros(3), r"expected shape \(4,\), got \(3,\)"),
    ("matrix", np.zeros((4, 1)), r"expected shape \(4,\), got \(4, 1\)"),
    ("scalar", 1.0, r"expected shape \(4,\), got \(\)"),
    ("NaN", np.array([0.1, math.nan, 0.2, 0.3]), r"expected finite values"),
    ("inf", np.array([0.1, 0.2, -math.inf, 0.3]), r"expected finite values"),
]


@pytest.mark.parametrize(("call_name", "call", "arg"), CALLS, ids=[c[0] for c in CALLS])
@pytest.mark.parametrize(("bad_name", "bad", "problem"), BAD, ids=[b[0] for b in BAD])
def test_model_rejects_bad_arrays(model: ExoModel, call_name: str,
                                  call: Callable[[ExoModel, Any], Any], arg: str,
                                  bad_name: str, bad: Any, problem: str) -> None:
    with pytest.raises(InputError, match=rf"^{arg}: {problem}"):
        call(model, bad)


@pytest.mark.parametrize(("call_name", "call", "arg"), CALLS, ids=[c[0] for c in CALLS])
def test_model_accepts_good_arrays_and_lists(model: ExoModel, call_name: str,
                                             call: Callable[[ExoModel, Any], Any],
                                             arg: str) -> None:
    """The rejection above is not trivially true: the same calls accept valid input."""
    call(model, OK4)
    call(model, OK4.tolist())


def test_text_is_rejected_with_input_error(model: ExoModel) -> None:
    """A non-numeric array is an InputError too, not a bare numpy ValueError."""
    with pytest.raises(InputError, match=r"^q: expected numbers"):
        model.mass_matrix(["a", "b", "c", "d"])


def test_bad_gravity_is_rejected() -> None:
    with pytest.raises(InputError, match=r"^gravity: expected finite values"):
        ExoModel(gravity=[0.0, math.nan, -9.81])
    with pytest.raises(InputError, match=r"^gravity: expected shape \(3,\)"):
        ExoModel(gravity=[0.0, -9.81])


def test_unknown_frame_is_named(model: ExoModel) -> None:
    with pytest.raises(InputError, match=r"unknown frame 'elbow'"):
        model.frame_placement(OK4, "elbow")


def test_as_vector_returns_float64() -> None:
    src = [1, 2, 3]
    out = as_vector(src, 3, "x")
    assert out.dtype == np.float64 and out.tolist() == [1.0, 2.0, 3.0]


def test_frozen_array_is_read_only_copy() -> None:
    src = np.array([1.0, 2.0])
    out = frozen_array(src, (2,), "x")
    src[0] = 5.0
    assert out[0] == 1.0
    with pytest.raises(ValueError):
        out[0] = 3.0


def test_frozen_array_and_positive_vector_raise_config_error() -> None:
    with pytest.raises(ConfigError, match=r"^k: expected shape \(3,\), got \(2,\)"):
        frozen_array([1.0, 2.0], (3,), "k")
    with pytest.raises(ConfigError, match=r"^k: expected finite values"):
        frozen_array([1.0, math.inf], (2,), "k")
    with pytest.raises(ConfigError, match=r"^k: expected numbers"):
        frozen_array(["x"], (1,), "k")
    with pytest.raises(ConfigError, match=r"^k: every value must be > 0"):
        positive_vector([1.0, 0.0], 2, "k")
    assert positive_vector([1.0, 0.0], 2, "k", allow_zero=True).tolist() == [1.0, 0.0]
    with pytest.raises(ConfigError, match=r"^k: every value must be >= 0"):
        positive_vector([1.0, -1.0], 2, "k", allow_zero=True)


@settings(max_examples=80, deadline=None, derandomize=True)
@given(st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                          st.integers(-10, 10)), min_size=0, max_size=6))
def test_as_vector_accepts_exactly_finite_length_4(values: list[float]) -> None:
    """as_vector either returns the values unchanged or raises InputError, never anything else."""
    ok = len(values) == 4 and all(math.isfinite(v) for v in values)
    if ok:
        np.testing.assert_array_equal(as_vector(values, 4, "v"), np.array(values, dtype=float))
    else:
        with pytest.raises(InputError, match=r"^v: expected"):
            as_vector(values, 4, "v")
