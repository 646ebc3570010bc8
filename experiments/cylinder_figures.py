"""Figure of the optimal cylinder-mode motion (paper values, 45 deg -> 85 deg, T = 1 s and 3 s):
the command psi(t) and the boom angle alpha(t), the frame's deflection from its quasi-static
equilibrium, and the torque from jboom (`optimize_cylinder_motion`) against the independent
CasADi/IPOPT collocation optimum (N = 800) on the same axes.

    python experiments/cylinder_figures.py [--out results/cylinder_figures] [--docs]

`--docs` copies the figure to docs/figures/cylinder_optimum.png. SMOKE=1: T = 1 s only, 40
control points and N = 100 (for the tests).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom.io import (  # noqa: E402
    figure_png,
    provenance,
    pyplot,
    write_experiment,
)
from jboom.reference import solve_transcription  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
DURATIONS = (1.0,) if SMOKE else (1.0, 3.0)
N_CONTROL = 40 if SMOKE else None  # None: optimize_cylinder_motion's default resolution
N_INTERVALS = 100 if SMOKE else 800


def solve(duration):
    params = jboom.BoomParameters()
    manoeuvre = jboom.Manoeuvre(np.deg2rad(45.0), np.deg2rad(85.0), duration)
    space = None if N_CONTROL is None else jboom.SplineSpace(n_control=N_CONTROL)
    result = jboom.optimize_cylinder_motion(params, manoeuvre, space)
    reference = solve_transcription(
        params, float(manoeuvre.alpha_start), float(manoeuvre.alpha_end), duration, N_INTERVALS
    )
    sim = jax.tree.map(np.asarray, result.simulation)
    phi_eq = np.asarray(jboom.static_frame_angle(params, sim.alpha))
    return {
        "t": sim.t,
        "psi": sim.psi,
        "alpha": sim.alpha,
        "deflection": sim.phi - phi_eq,
        "torque": sim.torque,
        "ref_t": reference.t,
        "ref_psi": reference.psi,
        "ref_torque": reference.torque,
    }, {
        "duration_s": duration,
        "n_control": int(result.motion.n_control),
        "criterion": float(result.criterion),
        "casadi_criterion": reference.criterion,
        "casadi_n_intervals": N_INTERVALS,
        "violation": float(result.violation),
        "command_control_points": int(result.psi.n_control),
        "alpha_error_rad": float(result.alpha_error),
    }


def figure(cases):
    plt = pyplot()
    fig, axes = plt.subplots(3, len(cases), figsize=(5.5 * len(cases), 9), squeeze=False)
    for column, (arrays, summary) in enumerate(cases):
        ax = axes[0, column]
        ax.plot(arrays["t"], np.rad2deg(arrays["psi"]), label="command ψ (jboom)")
        ax.plot(arrays["t"], np.rad2deg(arrays["alpha"]), "--", label="boom angle α")
        ax.plot(arrays["ref_t"], np.rad2deg(arrays["ref_psi"]), ":", label="ψ (CasADi)")
        ax.set_ylabel("angle (deg)")
        ax.set_title(
            f"T = {summary['duration_s']:g} s: {summary['criterion']:.4f} N m "
            f"(CasADi {summary['casadi_criterion']:.4f})"
        )
        ax.legend()
        ax = axes[1, column]
        ax.plot(arrays["t"], np.rad2deg(arrays["deflection"]) * 1e3)
        ax.set_ylabel("φ − φ_eq(α) (millidegrees)")
        ax = axes[2, column]
        ax.plot(arrays["t"], arrays["torque"] * 1e-3, label="jboom")
        ax.plot(arrays["ref_t"], arrays["ref_torque"] * 1e-3, ":", label="CasADi")
        ax.set_ylabel("drive torque M (kN m)")
        ax.set_xlabel("time t (s)")
        ax.legend()
        for ax in axes[:, column]:
            ax.grid(alpha=0.3)
    fig.suptitle("Optimal cylinder-mode motion: frame at rest in equilibrium at both ends")
    fig.tight_layout()
    return fig


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/cylinder_figures"))
    parser.add_argument("--docs", action="store_true")
    args = parser.parse_args(argv)
    cases = [solve(T) for T in DURATIONS]
    arrays = {f"T{s['duration_s']:g}_{k}": v for a, s in cases for k, v in a.items()}
    docs = Path(__file__).resolve().parent.parent / "docs" / "figures"
    write_experiment(
        args.out,
        results=[s for _, s in cases],
        arrays=arrays,
        config={"smoke": SMOKE, "durations": DURATIONS, "casadi_n_intervals": N_INTERVALS},
        provenance=provenance(),
        figures={"cylinder_optimum.png": figure_png(figure(cases))},
        docs_figures=docs if args.docs else None,
    )
    for _, summary in cases:
        print(summary)


if __name__ == "__main__":
    main()
