"""The plant's model mismatch against rig.yaml."""

from __future__ import annotations

import numpy as np
import pytest
from exo4_sim.errors import SimError
from exo4_sim.perturbation import DRAW_BOUNDS, PlantPerturbation

from exo4_description.config import RigConfig


def test_nominal_leaves_the_rig_unchanged(rig: RigConfig):
    """nominal().apply gives the same drives, links, sensors and supports."""
    p = PlantPerturbation.nominal()
    assert p.is_nominal()
    true = p.apply(rig)
    assert true.drives == rig.drives
    for a, b in zip(true.links, rig.links, strict=True):
        assert a.mass == b.mass
        np.testing.assert_array_equal(a.inertia, b.inertia)
    np.testing.assert_array_equal(true.lower_arm.k_s, rig.lower_arm.k_s)
    np.testing.assert_array_equal(true.torque_sensors.offset, rig.torque_sensors.offset)


def test_default_mismatch_is_the_documented_one(rig: RigConfig):
    """k_t +5 % with k_b following, r_a +8 %, links +3 % mass, offsets added."""
    p = PlantPerturbation.default()
    assert not p.is_nominal()
    true = p.apply(rig)
    for d, n in zip(true.drives, rig.drives, strict=True):
        assert d.k_t == pytest.approx(1.05 * n.k_t)
        assert 1 / d.k_s == pytest.approx(1.05 / n.k_s)         # k_b = 1/k_s follows k_t
        assert d.r_a == pytest.approx(1.08 * n.r_a)
        assert d.f_g == pytest.approx(1.2 * n.f_g)
        assert (d.k_c, d.V_dc, d.eta, d.i_s_max) == (n.k_c, n.V_dc, n.eta, n.i_s_max)
    for a, b in zip(true.links, rig.links, strict=True):
        assert a.mass == pytest.approx(1.03 * b.mass)
        np.testing.assert_allclose(a.inertia, 1.05 * b.inertia)
    np.testing.assert_allclose(true.torque_sensors.offset, rig.torque_sensors.offset + 0.005)
    np.testing.assert_array_equal(true.lower_arm.k_s, rig.lower_arm.k_s)
    assert true.source.endswith("(perturbed)")


def test_draw_is_seeded_and_within_bounds():
    """The same seed draws the same mismatch; different seeds differ; |e| <= bound."""
    a, b, c = PlantPerturbation.draw(3), PlantPerturbation.draw(3), PlantPerturbation.draw(4)
    for name, bound in DRAW_BOUNDS.items():
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert np.all(np.abs(getattr(a, name)) <= bound)
    assert not np.array_equal(a.k_t, c.k_t)
    half = PlantPerturbation.draw(3, scale=0.5)
    np.testing.assert_allclose(half.k_t, 0.5 * a.k_t)


def test_bad_perturbations_are_refused():
    """Wrong shapes, non-finite values and errors that would make a parameter <= 0."""
    with pytest.raises(SimError, match="k_t"):
        PlantPerturbation(k_t=np.zeros(3))
    with pytest.raises(SimError, match="r_a"):
        PlantPerturbation(r_a=np.full(4, -0.95))
    with pytest.raises(SimError, match="force_offset"):
        PlantPerturbation(force_offset=np.full(6, np.nan))
    with pytest.raises(SimError, match="scale"):
        PlantPerturbation.draw(0, scale=-1.0)
    # A scalar broadcasts to every element.
    np.testing.assert_array_equal(PlantPerturbation(k_t=0.02).k_t, np.full(4, 0.02))  # type: ignore[arg-type]
