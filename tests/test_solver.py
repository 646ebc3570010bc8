"""The unrolled Dormand-Prince 8(7) solver: the same method as diffrax's Dopri8 (same steps,
same values to round-off), against a closed-form solution, with its dense output, its error
estimate driving an adaptive controller, and forward and reverse derivatives."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jboom._simulation.integrate import SimulationSettings, integrate

OMEGA = 20.0


def _field(t, y, args):
    # forced oscillator x'' = -w^2 x + cos(3 t), x(0) = 1, x'(0) = 0: closed form below
    x, v = y
    return v, -(OMEGA**2) * x + jnp.cos(3.0 * t) * args


def _exact(t):
    a = 1.0 / (OMEGA**2 - 9.0)
    x = (1.0 - a) * np.cos(OMEGA * t) + a * np.cos(3.0 * t)
    v = -(1.0 - a) * OMEGA * np.sin(OMEGA * t) - 3.0 * a * np.sin(3.0 * t)
    return x, v


def _solve(solver, *, adaptive, ts, forcing=1.0, forward=False):
    """By jboom's one integrator with `solver` (a `SimulationSettings.solver` name)."""
    settings = SimulationSettings(
        solver=solver, fixed_steps=None if adaptive else 150, max_steps=10_000
    )
    y0 = (jnp.asarray(1.0), jnp.asarray(0.0))
    sol = integrate(_field, y0, 0.0, 2.0, settings, args=forcing, ts=ts, forward=forward)
    assert sol.result == diffrax.RESULTS.successful
    return sol


@pytest.mark.slow
@pytest.mark.parametrize("adaptive", [False, True])
def test_same_method_as_diffrax_dopri8(adaptive):
    ts = jnp.linspace(0.0, 2.0, 37)  # off the step grid: dense output
    ours = _solve("dopri8", adaptive=adaptive, ts=ts)
    theirs = _solve("dopri8-diffrax", adaptive=adaptive, ts=ts)
    assert int(ours.stats["num_steps"]) == int(theirs.stats["num_steps"])
    # Equal steps: the same arithmetic, round-off apart. Adaptive: the step sizes come from
    # the error estimate, so round-off in it shifts them slightly and the two solutions
    # differ by a small fraction of the tolerance (rtol 1e-10), not by round-off.
    atol = 1e-11 if adaptive else 1e-13
    for a, b in zip(ours.ys, theirs.ys, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=atol * float(jnp.max(jnp.abs(b))))


def test_against_closed_form():
    ts = np.linspace(0.0, 2.0, 37)
    sol = _solve("dopri8", adaptive=False, ts=jnp.asarray(ts))
    x, v = _exact(ts)
    # 150 equal steps over 6.4 periods (23 per period): 8th-order accuracy, dense output
    np.testing.assert_allclose(sol.ys[0], x, rtol=0, atol=2e-9)
    np.testing.assert_allclose(sol.ys[1], v, rtol=0, atol=2e-9 * OMEGA)


@pytest.mark.slow
def test_derivatives_forward_and_reverse_agree_with_closed_form():
    # d x(t) / d forcing = a (cos 3t - cos w t): linear in the forcing
    ts = jnp.asarray([2.0])

    def end(forcing, forward):
        return _solve("dopri8", adaptive=False, ts=ts, forcing=forcing, forward=forward)

    forward = jax.jacfwd(lambda f: end(f, True).ys[0][0])(1.0)
    reverse = jax.grad(lambda f: end(f, False).ys[0][0])(1.0)
    a = 1.0 / (OMEGA**2 - 9.0)
    exact = a * (np.cos(6.0) - np.cos(2.0 * OMEGA))
    np.testing.assert_allclose(forward, exact, rtol=1e-8)
    np.testing.assert_allclose(reverse, exact, rtol=1e-8)


@pytest.mark.slow
def test_benchmark_solver_smoke(tmp_path):
    """experiments/benchmark_solver.py end to end in SMOKE mode: every row is written, and its
    two Jacobians of the residual agree (sensitivity quadrature against forward mode)."""
    import json

    from test_experiments import _run

    out = tmp_path / "bench"
    _run("benchmark_solver.py", "--out", str(out), tmp_path=tmp_path)
    report = json.loads((out / "benchmark.json").read_text())
    assert len(report["steps"]) == 7 and len(report["jacobians"]) == 2
    assert all(r["ms"] > 0 for r in report["steps"])
    assert report["jacobian_difference"] < 1e-8
