"""Parameter objects: defaults from rig.yaml, packing for blending, validation messages."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_control.errors import ControlError, ParameterError
from exo4_control.params import PlannerParams, blend
from hypothesis import given, settings
from hypothesis import strategies as st

from exo4_description.config import RigConfig


def test_planner_defaults_come_from_rig_yaml(rig: RigConfig) -> None:
    """b_vd = 40 m_vd (Sec. 5) and every other default is rig.yaml's planner block."""
    p = PlannerParams.from_rig(rig)
    np.testing.assert_allclose(p.b_vd, rig.planner.b_vd_per_m_vd * rig.planner.m_vd)
    np.testing.assert_allclose(p.m_vd, [0.5, 0.5, 0.5])
    np.testing.assert_allclose(p.k_hat_s_la, rig.planner.k_hat_s_la)
    assert p.human_acc_cutoff == rig.planner.human_acc_cutoff
    assert not p.m_vd.flags.writeable


@settings(max_examples=30, deadline=None, derandomize=True)
@given(alpha=st.floats(0.0, 1.0))
def test_pack_unpack_and_blend(rig: RigConfig, alpha: float) -> None:
    """unpack(pack(p)) == p; blend is the linear interpolation of every gain."""
    a = PlannerParams.from_rig(rig)
    b = PlannerParams.from_rig(rig, m_vd=[1.0, 2.0, 3.0], human_acc_cutoff=100.0,
                               f_hd_ua=[1.0, -1.0, 0.0])
    np.testing.assert_array_equal(PlannerParams.unpack(a.pack()).pack(), a.pack())
    mid = blend(a, b, alpha)
    np.testing.assert_allclose(mid.pack(), (1 - alpha) * a.pack() + alpha * b.pack())


def test_errors_are_control_errors_with_the_rule(rig: RigConfig) -> None:
    """ParameterError is a ControlError (an Exo4Error) and says field, rule and value."""
    with pytest.raises(ParameterError) as info:
        PlannerParams.from_rig(rig, m_vd=[0.5, 0.5, -2.0])
    message = str(info.value)
    assert "planner.m_vd" in message and "> 0" in message and "-2.0" in message
    assert isinstance(info.value, ControlError)
    with pytest.raises(ControlError, match="shape"):
        PlannerParams.from_rig(rig, m_xi=[0.1, 0.1, 0.1])
    with pytest.raises(ControlError, match="number"):
        PlannerParams.from_rig(rig, human_acc_cutoff="fast")
