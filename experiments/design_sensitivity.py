"""Sensitivities of the optimal mounting (docs/mounting-design.md) for the paper's optimal
motion (RMS torque, 45 deg -> 85 deg in 1 s): the derivatives of the optimal objective and of
the optimal mounts with respect to c, m, m1, l1, l2 (`jboom.design_sensitivities`, through
the motion's optimum), checked against central differences of re-solved designs, and a bar
chart of their elasticities.

Two designs: the least RMS rod force with L_max <= 1.2 m (one active limit, the shape free
along it), and the least peak rod force with 0.7 m <= L <= 1.2 m (a vertex of both limits).

    python experiments/design_sensitivity.py [--out results/design_sensitivity] [--docs]

`--docs` copies the figure to docs/figures/. SMOKE=1: 8 control points, two parameters, no
finite differences (for the tests).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom.io import figure_png, provenance, sensitivity_figure, write_experiment  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
N_CONTROL = 8 if SMOKE else 20
PARAMETERS = (
    ("stiffness", "payload_mass")
    if SMOKE
    else ("stiffness", "payload_mass", "boom_mass", "boom_length", "frame_length")
)
DESIGNS = {
    "rms": ("rms", {"max_length": 1.2}),
    "peak": ("peak", {"min_length": 0.7, "max_length": 1.2}),
}
#: Central differences' steps, relative to the value (the stiffness's keeps the save grid).
STEPS = {"stiffness": 1e-4}
STEP = 1e-3


def _central(problem, objective, limits, params, name):
    """(d f*, d a1*, d a2*) / d parameter by central differences of re-solved designs."""
    value = float(getattr(params, name))
    h = STEPS.get(name, STEP) * value
    designs = [
        jboom.design_mounting(
            problem,
            params=eqx.tree_at(lambda p: getattr(p, name), params, jnp.asarray(value + s)),
            objective=objective,
            **limits,
        )
        for s in (h, -h)
    ]
    return [
        (getattr(designs[0], k) - getattr(designs[1], k)) / (2 * h)
        for k in ("objective_value", "a1", "a2")
    ]


def solve():
    problem = jboom.Problem(n_control=N_CONTROL)
    results, charts = [], {}
    for key, (objective, limits) in DESIGNS.items():
        design = jboom.design_mounting(problem, objective=objective, **limits)
        sensitivities = jboom.design_sensitivities(design, PARAMETERS)
        summary = {"design": key, "a1": design.a1, "a2": design.a2, **sensitivities.summary()}
        summary["objective_value"] = design.objective_value
        if not SMOKE:
            checks = {}
            for k, name in enumerate(PARAMETERS):
                fd = _central(problem, objective, limits, design.given, name)
                got = (
                    sensitivities.d_objective[k],
                    sensitivities.d_a1[k],
                    sensitivities.d_a2[k],
                )
                checks[name] = {
                    label: {"implicit": g, "central": e, "relative": abs(g - e) / abs(e)}
                    for label, g, e in zip(("f*", "a1*", "a2*"), got, fd, strict=True)
                }
            summary["finite_differences"] = checks
        results.append(summary)
        limits_text = ", ".join(f"{k} = {v:g} m" for k, v in limits.items())
        title = f"least {objective} |F1| with {limits_text}: a1* = {design.a1:.3f} m, a2* = "
        charts[key] = sensitivity_figure(summary, title + f"{design.a2:.3f} m")
    return results, charts


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/design_sensitivity"))
    parser.add_argument("--docs", action="store_true")
    args = parser.parse_args(argv)
    results, charts = solve()
    for summary in results:
        print(summary["design"], summary["elasticity"])
        for name, check in summary.get("finite_differences", {}).items():
            print("  ", name, {k: f"{v['relative']:.2e}" for k, v in check.items()})
    docs = Path(__file__).resolve().parent.parent / "docs" / "figures"
    # per design: the elasticities of f*, a1*, a2* (rows) per parameter (columns)
    arrays = {
        f"elasticity_{s['design']}": np.array(
            [
                [s["elasticity"][key][name] for name in PARAMETERS]
                for key in ("objective", "a1", "a2")
            ]
        )
        for s in results
    }
    write_experiment(
        args.out,
        results=results,
        arrays=arrays,
        config={"smoke": SMOKE, "n_control": N_CONTROL, "designs": DESIGNS, "steps": STEPS},
        provenance=provenance(),
        figures={f"mounting_sensitivities_{k}.png": figure_png(f) for k, f in charts.items()},
        docs_figures=docs if args.docs else None,
    )


if __name__ == "__main__":
    main()
