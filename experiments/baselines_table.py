"""Baselines against optimized motions: RMS torque, RMS torque rate and residual vibration.

    python experiments/baselines_table.py [--out results/baselines] [--docs]

For T = 1 s and 3 s (paper values, 45 deg -> 85 deg, frame started at static equilibrium):
the cubic and quintic point-to-point motions, ZV and ZVD input-shaped quintics tuned to
$\\omega = \\sqrt{c l_2^2/J_2}$ (`jboom.input_shaped_motion`), and three optimized motions: the RMS-torque
optimum (eq. 6), the torque-rate optimum ($\\delta$ = 0.05 s, smooth ends) and a
residual-weighted optimum (torque + `RESIDUAL_WEIGHT` x normalised $A_{res}^2$). Writes
`baselines.json`, `baselines.md`, `config.json`, `provenance.json` atomically; `--docs` copies
the table into docs/baselines.md. SMOKE=1 shrinks the spline and the iteration caps.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom import BASELINES, SimulationSettings, baseline_motion, fixed_steps_for, motion_measures  # noqa: E402
from jboom.io import (  # noqa: E402
    json_bytes,
    provenance,
    write_directory,
)

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
CONFIG = {
    "durations_s": (1.0,) if SMOKE else (1.0, 3.0),
    "alpha_start_deg": 45.0,
    "alpha_end_deg": 85.0,
    "frame_start": "equilibrium",
    "n_control": 10 if SMOKE else 20,
    "degree": 5,
    "rate_weight_s": 0.05,
    "residual_weight": 100.0,
    "max_iterations": 30 if SMOKE else 300,
    "smoke": SMOKE,
}


def optimized_motions(params, manoeuvre):
    n, T = CONFIG["n_control"], float(manoeuvre.duration)
    settings = jboom.MinimizeSettings(max_iterations=CONFIG["max_iterations"])
    steps = fixed_steps_for(params, T)
    residual = jboom.WeightedCriterion(
        {"torque": 1.0, "residual": CONFIG["residual_weight"]},
        frame_start=CONFIG["frame_start"],
        simulation=SimulationSettings(fixed_steps=steps),
    )
    cases = {
        "optimum: RMS torque": (jboom.SplineSpace(n_control=n), jboom.RMSTorque()),
        "optimum: torque rate": (
            jboom.SplineSpace(n_control=n, ends="smooth"),
            jboom.TorqueRate(CONFIG["rate_weight_s"]),
        ),
        "optimum: residual-weighted": (jboom.SplineSpace(n_control=n), residual),
    }
    out = {}
    for name, (space, criterion) in cases.items():
        gtol = 1e-6 if criterion is residual else 1e-8
        s = jboom.MinimizeSettings(max_iterations=settings.max_iterations, gtol=gtol)
        start = time.perf_counter()
        result = jboom.optimize_motion(params, manoeuvre, space, criterion, s)
        out[name] = (result.motion, bool(result.converged), time.perf_counter() - start)
    return out


def table(rows) -> str:
    lines = [
        "| T (s) | motion | RMS M (N m) | RMS M' (N m/s) | peak |M| (N m) | A_res (deg) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['duration_s']:g} | {r['motion']} | {r['rms_torque']:.1f} | "
            f"{r['rms_torque_rate']:.0f} | {r['peak_torque']:.0f} | {r['residual_amplitude']:.3g} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> list:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/baselines"))
    parser.add_argument("--docs", action="store_true", help="Also write docs/baselines.md.")
    args = parser.parse_args(argv)
    params = jboom.BoomParameters()
    rows = []
    for T in CONFIG["durations_s"]:
        manoeuvre = jboom.Manoeuvre(
            np.deg2rad(CONFIG["alpha_start_deg"]), np.deg2rad(CONFIG["alpha_end_deg"]), T
        )
        motions = {
            name: (baseline_motion(name, params, manoeuvre), True, 0.0) for name in BASELINES
        }
        motions.update(optimized_motions(params, manoeuvre))
        for name, (motion, converged, seconds) in motions.items():
            measures = motion_measures(params, motion, frame_start=CONFIG["frame_start"])
            rows.append(
                {"duration_s": T, "motion": name, "converged": converged, "seconds": seconds}
                | measures
            )
            print(rows[-1], flush=True)
    markdown = table(rows)
    files = {
        "baselines.json": json_bytes(rows),
        "baselines.md": markdown.encode(),
        "config.json": json_bytes(CONFIG),
        "provenance.json": json_bytes(provenance()),
    }
    write_directory(args.out, files)
    if args.docs:
        from comprehensive_study import replace_between_markers

        replace_between_markers(
            Path(__file__).resolve().parent.parent / "docs" / "baselines.md", markdown
        )
    return rows


if __name__ == "__main__":
    main()
