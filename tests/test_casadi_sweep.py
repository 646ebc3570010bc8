"""The CasADi + IPOPT reference of the sweeps (`jboom.reference.CasadiSweep`): its variants
with the torque-rate weight as an NLP parameter and with the zero-residual constraint."""

import numpy as np
import pytest

pytest.importorskip("casadi")

import jboom  # noqa: E402
from jboom.reference import CasadiSweep  # noqa: E402

SPACE = {"n_control": 8, "degree": 5, "ends": "smooth", "quadrature_order": 8}


def test_rate_weight_as_parameter_equals_a_fixed_rate_weight():
    params, manoeuvre = jboom.BoomParameters(), jboom.Manoeuvre(duration=1.0)
    swept = CasadiSweep(params, manoeuvre, **SPACE, rate_weight=None, n_steps=60)
    for delta in (0.02, 0.1):
        fixed = CasadiSweep(params, manoeuvre, **SPACE, rate_weight=delta, n_steps=60)
        a, b = swept.solve(2e5, rate_weight=delta), fixed.solve(2e5)
        assert a.success and b.success
        np.testing.assert_allclose(a.criterion, b.criterion, rtol=1e-12)
        np.testing.assert_allclose(a.coefficients, b.coefficients, atol=1e-9)
    with pytest.raises(ValueError, match="rate_weight"):
        swept.solve(2e5)
    with pytest.raises(ValueError, match="rate_weight"):
        fixed.solve(2e5, rate_weight=0.1)


def test_zero_residual_constraint_stops_the_frame():
    params, manoeuvre = jboom.BoomParameters(), jboom.Manoeuvre(duration=1.0)
    space = {**SPACE, "ends": "rest"}
    free = CasadiSweep(params, manoeuvre, **space, residual_weight=0.0)
    nlp = CasadiSweep(
        params, manoeuvre, **space, residual_weight=0.0, zero_residual=True, n_steps=120
    )
    points = nlp.sweep([1e5, 2e5])
    for point in points:
        assert point.success and point.residual_amplitude < 1e-12
        # the constraint costs torque: above the unconstrained optimum of the same space
        assert point.criterion > free.solve(1e5).criterion
    with pytest.raises(ValueError, match="residual_weight=0"):
        CasadiSweep(params, manoeuvre, **space, zero_residual=True, n_steps=120)
