"""Benchmark: the cost of one step of the frame simulation, diffrax's Dopri8 against the unrolled
one (`jboom.UnrolledDopri8`), and of the residual's Jacobian, forward mode against the
sensitivity quadrature (`jboom.residual_and_jacobian`), side by side in one run.

Rows (equal steps, end state saved only, median of `--repeats` compiled calls):

- a two-state oscillator with a trivial forcing, `diffrax.Dopri8`, `UnrolledDopri8` and
  `diffrax.Dopri5`: what each solver's step costs apart from the vector field;
- the frame (2b) driven by the torque (4) of the quintic motion, paper values, c = 1e6
  (552 steps over T = 1 s), the spline's interval coefficients gathered with `jnp.take` (the
  session-2 evaluation) and by indexing (as jboom's B-spline evaluation does);
- the residual's 2 x 16 Jacobian for one lane and per lane of a batch of 64 (c = 1e5 to 1e6).

    python experiments/benchmark_solver.py [--repeats 20] [--out DIR] [--docs]

`--docs` writes the table into docs/performance.md. SMOKE=1: 3 repeats, a batch of 4.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom import (  # noqa: E402
    boom_torque,
    frame_acceleration,
    frame_end_forward,
    integrate,
    residual_and_jacobian,
    residual_constraint,  # noqa: E402
)
from jboom.io import (  # noqa: E402
    provenance,
    write_benchmark,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchmark_sweep import machine  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
ROOT = Path(__file__).resolve().parent.parent
MANOEUVRE, SPACE = jboom.Manoeuvre(), jboom.SplineSpace()
STEPS = jboom.fixed_steps_for(jboom.BoomParameters(stiffness=1e6), 1.0)


def _median_ms(fn, *args, repeats):
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def _end_state(field, solver, args):
    """The end state by jboom's one integrator with `solver` (a `SimulationSettings.solver`)."""
    settings = jboom.SimulationSettings(solver=solver, fixed_steps=STEPS)
    sol = integrate(field, (jnp.zeros(()), jnp.zeros(())), 0.0, 1.0, settings, args=args)
    return sol.ys[0][-1], sol.ys[1][-1]


def _trivial(t, y, forcing):
    return y[1], -3e4 * y[0] - forcing * jnp.sin(t)


def _frame_field(params, taylor, gather):
    n_intervals, order = taylor.shape

    def field(t, y, args):
        index = jnp.clip(jnp.floor(t * n_intervals).astype(int), 0, n_intervals - 1)
        u = t - index / n_intervals
        row = jnp.take(taylor, index, axis=0) if gather == "take" else taylor[index]
        alpha = sum(row[k] * u**k for k in range(order))
        alpha_ddot = sum(k * (k - 1) * row[k] * u ** (k - 2) for k in range(2, order))
        torque = boom_torque(params, alpha, alpha_ddot)
        return y[1], frame_acceleration(params, y[0], torque)

    return field


def step_rows(repeats):
    params = jboom.BoomParameters(stiffness=1e6)
    motion = SPACE.motion(
        SPACE.free_part(SPACE.initial_coefficients(MANOEUVRE.alpha_start, MANOEUVRE.alpha_end)),
        MANOEUVRE,
    )
    taylor = motion.piecewise().taylor
    rows = []
    for name, solver in (
        ("diffrax.Dopri8", "dopri8-diffrax"),
        ("UnrolledDopri8", "dopri8"),
        ("diffrax.Dopri5", "dopri5"),
    ):
        fn = jax.jit(lambda f, s=solver: _end_state(_trivial, s, f))
        rows.append(("trivial forcing", name, _median_ms(fn, 1.0, repeats=repeats)))
    for gather in ("take", "index"):
        for name, solver in (
            ("diffrax.Dopri8", "dopri8-diffrax"),
            ("UnrolledDopri8", "dopri8"),
        ):
            fn = jax.jit(
                lambda tay, s=solver, g=gather: _end_state(_frame_field(params, tay, g), s, None)
            )
            label = (
                "frame (2b), spline by `jnp.take`"
                if gather == "take"
                else "frame (2b), spline by indexing"
            )
            rows.append((label, name, _median_ms(fn, taylor, repeats=repeats)))
    return [
        {"field": f, "solver": s, "ms": ms, "us_per_step": 1e3 * ms / STEPS} for f, s, ms in rows
    ]


def jacobian_rows(repeats, batch):
    criterion_settings = jboom.SimulationSettings(fixed_steps=STEPS)
    x0 = SPACE.free_part(SPACE.initial_coefficients(MANOEUVRE.alpha_start, MANOEUVRE.alpha_end))

    def forward(x, params):
        def residual(y):
            motion = SPACE.motion(y, MANOEUVRE)
            phi, phi_dot, _ = frame_end_forward(params, motion, "zero", criterion_settings)
            return residual_constraint(params, motion(MANOEUVRE.duration), phi, phi_dot)

        return jax.jacfwd(residual)(x)

    def sensitivity(x, params):
        return residual_and_jacobian(x, params, MANOEUVRE, SPACE, "zero", criterion_settings)[1]

    one = jboom.BoomParameters(stiffness=5e5)
    many = jboom.broadcast_batch(jboom.BoomParameters(stiffness=np.geomspace(1e5, 1e6, batch)))
    xs = jnp.broadcast_to(x0, (batch, x0.size))
    rows = []
    for name, fn in (
        ("forward mode (16 tangents)", forward),
        ("sensitivity quadrature", sensitivity),
    ):
        single = _median_ms(jax.jit(fn), x0, one, repeats=repeats)
        lanes = _median_ms(jax.jit(jax.vmap(fn)), xs, many, repeats=repeats) / batch
        rows.append({"jacobian": name, "single_ms": single, "per_lane_ms": lanes})
    difference = jnp.max(jnp.abs(jax.jit(sensitivity)(x0, one) - jax.jit(forward)(x0, one)))
    scale = jnp.max(jnp.abs(jax.jit(forward)(x0, one)))
    return rows, float(difference / scale)


def markdown(report) -> str:
    m = report["machine"]
    lines = [
        f"Measured by `python experiments/benchmark_solver.py --docs` on {m['cpu_count']} CPU "
        f"cores ({m['processor']}), jax {m['jax']}, diffrax {m['diffrax']}; git "
        f"{report['provenance']['git_revision']}; load average {report['load_average']:.1f} at "
        f"the start; {STEPS} equal steps, median of {report['repeats']} calls.",
        "",
        "| vector field | solver | time | per step |",
        "|---|---|---|---|",
    ]
    for r in report["steps"]:
        lines.append(
            f"| {r['field']} | {r['solver']} | {r['ms']:.3f} ms | {r['us_per_step']:.2f} us |"
        )
    lines += [
        "",
        f"| residual's Jacobian (c = 5e5 single; batch of {report['batch']}) | one lane | per lane "
        "of the batch |",
        "|---|---|---|",
    ]
    for r in report["jacobians"]:
        lines.append(f"| {r['jacobian']} | {r['single_ms']:.2f} ms | {r['per_lane_ms']:.3f} ms |")
    lines += [
        "",
        f"The two Jacobians differ by {report['jacobian_difference']:.1e} relative (the "
        "quadrature integrates the continuous sensitivity; forward mode differentiates the "
        "discrete simulation).",
    ]
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3 if SMOKE else 20)
    parser.add_argument("--out", type=Path, default=Path("results/benchmark_solver"))
    parser.add_argument("--docs", action="store_true", help="Write the table into docs.")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    batch = 4 if SMOKE else 64
    jacobians, difference = jacobian_rows(args.repeats, batch)
    report = {
        "steps": step_rows(args.repeats),
        "jacobians": jacobians,
        "jacobian_difference": difference,
        "batch": batch,
        "repeats": args.repeats,
        "load_average": load,
        "machine": machine(),
        "provenance": provenance(),
        "smoke": SMOKE,
    }
    table = markdown(report)
    print(table)
    docs = ROOT / "docs" / "performance.md" if args.docs else None
    write_benchmark(args.out, report, table, docs, "benchmark_solver")
    return report


if __name__ == "__main__":
    main()
