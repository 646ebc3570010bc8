"""Robust motion: one motion optimized for a range of base stiffness, against the nominal
optimum at c0, both executed open-loop on stiffness values off the design point, in both modes:
boom-angle mode (the drive imposes the same alpha(t) whatever the real stiffness) and cylinder
mode (the drive imposes the quasi-static command psi = alpha - phi_eq(alpha) of the design
point, `cylinder_command`, and the boom's motion, the torque and where the boom ends depend on
the real stiffness).

    python experiments/robust_motion.py [--out results/robust_motion] [--docs]

Base criterion: `WeightedCriterion({"torque": 1, "residual": W})`, frame starting at
equilibrium. Motions compared:
- `rms_torque`: the RMS-torque optimum (eq. 5; blind to the frame);
- `nominal`: the base criterion's optimum at c0 = 5e5 N/m;
- `robust_mean`: `RobustCriterion(base, sample, "mean")`, sample log-spaced over the design
  range [c0/2, 2 c0];
- `robust_worst`: the same with the smooth worst case.
Each is then run open-loop (`jboom.open_loop_response`) on a wider grid of c.

With SMOKE=1 the sizes shrink. Writes `results.json`, `arrays.npz`, `config.json`,
`provenance.json` and `robust_*.png`, atomically; `--docs` copies the figures to docs/figures/.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom import fit_command  # noqa: E402
from jboom.io import (  # noqa: E402
    figure_png,
    json_bytes,
    provenance,  # noqa: E402
    pyplot,
    write_experiment,
)

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
CONFIG = {
    "duration_s": 1.0,
    "alpha_start_deg": 45.0,
    "alpha_end_deg": 85.0,
    "stiffness_nominal": 5e5,
    "design_range": [2.5e5, 1e6],
    "design_sample_size": 3 if SMOKE else 5,
    "aggregates": ["mean"] if SMOKE else ["mean", "worst"],
    "sharpness": 200.0,
    "weights": {"torque": 1.0, "residual": 10.0},
    "frame_start": "equilibrium",
    "loss_steps_per_period": 20,
    "evaluation_grid": {"start": 1e5, "stop": 2e6, "n": 5 if SMOKE else 41},
    "n_control": 10 if SMOKE else 20,
    "degree": 5,
    "gtol": 1e-6,
    "max_iterations": 40 if SMOKE else 300,
    "smoke": SMOKE,
}


def _with_stiffness(params, stiffness):
    """`params` with the base stiffness `stiffness` (N/m)."""
    return eqx.tree_at(lambda p: p.stiffness, params, np.float64(stiffness))


def cylinder_command(params, manoeuvre, motion, n_control: int, n_samples: int = 2001):
    """The cylinder-mode counterpart of a boom motion: the quasi-static command
    $\\psi(t) = \\alpha(t) - \\varphi_{eq}(\\alpha(t))$ at the design parameters (what makes
    the boom follow $\\alpha$ if the frame kept to its equilibrium; its ends are the rest-to-rest
    cylinder angles), fitted by a clamped quintic spline with `n_control` control points.
    Returns the spline and the fit's largest error (rad) on the samples."""
    t = np.linspace(0.0, float(manoeuvre.duration), n_samples)
    alpha = np.asarray(motion(t))
    psi = alpha - np.asarray(jboom.static_frame_angle(params, alpha))
    psi_start, psi_end = jboom.cylinder_end_angles(params, manoeuvre)
    command = fit_command(t, psi, manoeuvre.duration, n_control, psi_start, psi_end)
    return command, float(np.max(np.abs(np.asarray(command(t)) - psi)))


def cylinder_response(psi, params, grid, alpha_end) -> dict:
    """Execute the command `psi` open-loop in cylinder mode at every stiffness of `grid`
    (the coupled simulation, adaptive Dopri8 at rtol 1e-10)."""
    rows = []
    for c in grid:
        sim = jboom.evaluate_cylinder_motion(psi, _with_stiffness(params, c), alpha_end=alpha_end)
        rows.append([sim.rms_torque, sim.residual_amplitude, sim.alpha_end_error])
    rms_torque, residual, alpha_end_error = np.asarray(rows, dtype=float).T
    return {
        "rms_torque": rms_torque,
        "residual_amplitude": residual,
        "alpha_end_error": alpha_end_error,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="results/robust_motion")
    parser.add_argument("--docs", action="store_true", help="copy the figures to docs/figures")
    args = parser.parse_args(argv)

    c0 = CONFIG["stiffness_nominal"]
    params = jboom.BoomParameters(stiffness=c0)
    manoeuvre = jboom.Manoeuvre(
        np.deg2rad(CONFIG["alpha_start_deg"]),
        np.deg2rad(CONFIG["alpha_end_deg"]),
        CONFIG["duration_s"],
    )
    space = jboom.SplineSpace(n_control=CONFIG["n_control"], degree=CONFIG["degree"])
    settings = jboom.MinimizeSettings(gtol=CONFIG["gtol"], max_iterations=CONFIG["max_iterations"])
    sample = np.geomspace(*CONFIG["design_range"], CONFIG["design_sample_size"])
    grid = np.geomspace(
        CONFIG["evaluation_grid"]["start"],
        CONFIG["evaluation_grid"]["stop"],
        CONFIG["evaluation_grid"]["n"],
    )
    steps = jboom.fixed_steps_for(
        jboom.BoomParameters(stiffness=sample.max()),
        CONFIG["duration_s"],
        CONFIG["loss_steps_per_period"],
    )
    base = jboom.WeightedCriterion(
        CONFIG["weights"],
        frame_start=CONFIG["frame_start"],
        simulation=jboom.SimulationSettings(fixed_steps=steps),
    )
    criteria = {"rms_torque": None, "nominal": base}
    for aggregate in CONFIG["aggregates"]:
        criteria[f"robust_{aggregate}"] = jboom.RobustCriterion(
            base, sample, aggregate, sharpness=CONFIG["sharpness"]
        )

    motions, optimizer, responses = {}, {}, {}
    for name, criterion in criteria.items():
        t0 = time.perf_counter()
        result = jboom.optimize_motion(params, manoeuvre, space, criterion, settings)
        optimizer[name] = {
            "criterion_N_m": float(result.criterion),
            "converged": bool(result.converged),
            "status": int(result.status),
            "iterations": int(result.iterations),
            "seconds": time.perf_counter() - t0,
        }
        motions[name] = result.motion
    for name, motion in motions.items():
        responses[name] = jboom.open_loop_response(
            params, motion, grid, criterion=base, frame_start=CONFIG["frame_start"]
        )

    cylinder, fit_errors = {}, {}
    for name, motion in motions.items():
        psi, fit_errors[name] = cylinder_command(params, manoeuvre, motion, 4 * space.n_control)
        cylinder[name] = cylinder_response(psi, params, grid, manoeuvre.alpha_end)

    in_range = (grid >= sample.min()) & (grid <= sample.max())
    summary = {"design_sample": sample, "optimizer": optimizer, "motions": {}}
    for name, r in responses.items():
        residual = np.asarray(r.residual_amplitude)
        value = np.asarray(r.criterion)
        nominal_index = int(np.argmin(np.abs(grid - c0)))
        summary["motions"][name] = {
            "rms_torque_N_m": float(np.asarray(r.rms_torque)[0]),
            "rms_torque_spread_over_c": float(np.ptp(np.asarray(r.rms_torque))),
            "residual_at_c0_deg": float(np.rad2deg(residual[nominal_index])),
            "residual_max_in_design_range_deg": float(np.rad2deg(residual[in_range].max())),
            "residual_mean_in_design_range_deg": float(np.rad2deg(residual[in_range].mean())),
            "residual_max_on_grid_deg": float(np.rad2deg(residual.max())),
            "criterion_max_in_design_range_N_m": float(value[in_range].max()),
            "criterion_at_c0_N_m": float(value[nominal_index]),
            "deflection_max_in_design_range_deg": float(
                np.rad2deg(np.asarray(r.deflection_max)[in_range].max())
            ),
            "peak_rod_force_max_in_design_range_N": float(
                np.asarray(r.peak_rod_force)[in_range].max()
            ),
            "all_succeeded": bool(np.all(np.asarray(r.succeeded))),
        }
        cyl = cylinder[name]
        summary["motions"][name]["cylinder_mode"] = {
            "command_fit_error_rad": fit_errors[name],
            "rms_torque_at_c0_N_m": float(cyl["rms_torque"][nominal_index]),
            "rms_torque_range_in_design_range_N_m": [
                float(cyl["rms_torque"][in_range].min()),
                float(cyl["rms_torque"][in_range].max()),
            ],
            "residual_at_c0_deg": float(np.rad2deg(cyl["residual_amplitude"][nominal_index])),
            "residual_max_in_design_range_deg": float(
                np.rad2deg(cyl["residual_amplitude"][in_range].max())
            ),
            "residual_max_on_grid_deg": float(np.rad2deg(cyl["residual_amplitude"].max())),
            "alpha_end_error_max_in_design_range_deg": float(
                np.rad2deg(np.abs(cyl["alpha_end_error"][in_range]).max())
            ),
        }

    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.4))
    boom_axes, cylinder_axes = axes[0], axes[1]
    axes = boom_axes
    t = np.linspace(0.0, CONFIG["duration_s"], 401)
    for name, r in responses.items():
        axes[0].loglog(grid, np.rad2deg(np.asarray(r.residual_amplitude)), label=name)
        axes[1].loglog(grid, np.asarray(r.criterion) / 1e3, label=name)
        motion = motions[name]
        torque = jboom.boom_torque(params, motion(t), motion(t, 2))
        axes[2].plot(t, np.asarray(torque) / 1e3, label=name)
    for ax in axes[:2]:
        ax.axvspan(sample.min(), sample.max(), color="0.9", zorder=0)
        ax.axvline(c0, color="0.5", lw=0.8)
        ax.set_xlabel("real stiffness c (N/m)")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("residual amplitude A_res (deg)")
    axes[1].set_ylabel("torque + residual criterion (kN m)")
    axes[2].set_xlabel("time t (s)")
    axes[2].set_ylabel("drive torque M (kN m), the same at every c")
    axes[2].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("boom mode: alpha(t) imposed", fontsize=9)
    for name, cyl in cylinder.items():
        cylinder_axes[0].loglog(grid, np.rad2deg(cyl["residual_amplitude"]), label=name)
        cylinder_axes[1].semilogx(grid, cyl["rms_torque"] / 1e3, label=name)
        cylinder_axes[2].semilogx(grid, np.rad2deg(np.abs(cyl["alpha_end_error"])), label=name)
    for ax in cylinder_axes:
        ax.axvspan(sample.min(), sample.max(), color="0.9", zorder=0)
        ax.axvline(c0, color="0.5", lw=0.8)
        ax.set_xlabel("real stiffness c (N/m)")
        ax.grid(alpha=0.3, which="both")
    cylinder_axes[0].set_ylabel("residual amplitude (deg), cylinder held")
    cylinder_axes[0].set_title(
        "cylinder mode: psi = alpha - phi_eq(alpha) (design c0) imposed", fontsize=9
    )
    cylinder_axes[1].set_ylabel("RMS torque (kN m)")
    cylinder_axes[2].set_ylabel("|alpha(T) - alpha_T| (deg)")
    fig.suptitle(
        f"Open-loop execution off the design point (T = {CONFIG['duration_s']:g} s; "
        f"grey: design range, line: c0 = {c0:.0e} N/m)"
    )
    fig.tight_layout()
    figures = {"robust_open_loop.png": figure_png(fig, dpi=80)}

    arrays = {"grid": grid, "design_sample": sample}
    for name, r in responses.items():
        for field in ("residual_amplitude", "criterion", "deflection_max", "deflection_rms"):
            arrays[f"{name}_{field}"] = np.asarray(getattr(r, field))
        for field, values in cylinder[name].items():
            arrays[f"{name}_cylinder_{field}"] = values
        arrays[f"{name}_coefficients"] = np.asarray(motions[name].coefficients)
    docs = Path(__file__).resolve().parent.parent / "docs" / "figures"
    out = write_experiment(
        args.out,
        results=summary,
        arrays=arrays,
        config=CONFIG,
        provenance=provenance(sys.argv),
        figures=figures,
        docs_figures=docs if args.docs else None,
    )
    print(json_bytes({"out": str(out), "optimizer": optimizer}).decode())


if __name__ == "__main__":
    main()
