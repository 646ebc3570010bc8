"""The spline's convergence: for each criterion, the error of the optimum against the number of
control points n (log-log, with the fitted order), for the criterion and for the peak torque.

    python experiments/convergence_study.py [--out results/convergence] [--docs]

Criteria and references:
- RMS torque (eq. 5), the paper's move in T = 1 s and 3 s: against `scipy.integrate.solve_bvp` on
  the Euler-Poisson equation (8) (`jboom.reference.solve_rms_torque_bvp`, tol 1e-10);
- torque rate C_delta with smooth ends, T = 1.5 s, delta = 0.05 s, degree 5 (the default): against
  solve_bvp on the sixth-order equation (EP6) (`jboom.reference.solve_torque_rate_bvp`);
- torque + residual vibration (weights 1, the frame's end state by Duhamel's formula), T = 1 s:
  no independent reference exists, so against jboom's own optimum with many more control points
  (stated in the figure).

The criterion's error is (C_n - C)/C; the peak torque's |P_n - P|/P, where P is the largest
|M(t)| of the continuous torque (`jboom.reference.continuous_extremes` on M and its rate, for
jboom's spline and for the reference alike). The fitted order p is the least-squares slope of
log(error) against log(n) over the last four points above the references' precision (error >
1e-12; for the peak torque, whose errors level off near 1e-9, > 1e-8).

Writes `convergence.json` (every error, the fitted orders), `convergence.png` and `table.md` to
`--out`; `--docs` copies the first two to docs/figures/ and puts the table into
docs/validation.md. SMOKE=1: three small n per criterion.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom.io import (  # noqa: E402
    figure_png,
    json_bytes,
    provenance,
    pyplot,
    replace_marked_section,
    write_directory,
)
from jboom.reference import (  # noqa: E402
    continuous_extremes,
    solve_rms_torque_bvp,
    solve_torque_rate_bvp,
)

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
PARAMS = jboom.BoomParameters()
J, S = float(PARAMS.driven_inertia), float(PARAMS.static_moment)
A0, AT = math.radians(45.0), math.radians(85.0)
#: the precision of the references' criteria: errors below it are not fitted
FLOOR = 1e-12
#: the peak-torque errors level off near 1e-9: below this they are not fitted
PEAK_FLOOR = 1e-8
#: the order is fitted over the last this many errors above the floor (the asymptotic range)
FITTED = 4
#: n of the finer jboom solve that stands in for the frame criterion's reference
FINE_N = 24 if SMOKE else 160

N_RMS = (8, 10, 12) if SMOKE else (6, 8, 10, 12, 16, 20, 24, 32, 40, 48, 64)
N_RATE = (12, 16, 20) if SMOKE else (12, 16, 20, 24, 32, 40, 48, 64, 80)
N_FRAME = (10, 12, 16) if SMOKE else (10, 12, 16, 20, 24, 32, 40, 48, 60, 80)


def peak_torque(alpha, duration):
    """max |M(t)| of the continuous torque M = J a'' + S cos a, for `alpha(t, d)` (NumPy)."""

    def torque(t):
        return J * alpha(t, 2) + S * np.cos(alpha(t, 0))

    def rate(t):
        return J * alpha(t, 3) - S * alpha(t, 1) * np.sin(alpha(t, 0))

    low, high = continuous_extremes(torque, rate, duration)
    return max(-low, high)


def _spline(motion):
    def alpha(t, d):
        return np.asarray(motion(jnp.asarray(t, dtype=float), d))

    return alpha


def _bvp(solution):
    def alpha(t, d):
        return np.asarray(solution.alpha(t, d))

    return alpha


def fitted_order(n, errors, floor=FLOOR) -> float:
    """-slope of log(error) over log(n), least squares over the last `FITTED` errors above
    `floor`."""
    n, errors = np.asarray(n, float), np.abs(np.asarray(errors, float))
    keep = np.nonzero(errors > floor)[0][-FITTED:]
    if keep.size < 2:
        return float("nan")
    slope = np.polyfit(np.log(n[keep]), np.log(errors[keep]), 1)[0]
    return float(-slope)


def series(label, reference_label, duration, n_values, solve, reference_value, reference_peak):
    """The errors of one criterion over `n_values` (`solve(n)` gives the optimum)."""
    criterion, peak = [], []
    for n in n_values:
        result = solve(n)
        if not bool(result.converged):
            raise RuntimeError(f"{label}: the optimum with n = {n} did not converge")
        criterion.append((float(result.criterion) - reference_value) / reference_value)
        peak.append(abs(peak_torque(_spline(result.motion), duration) - reference_peak)
                    / reference_peak)  # fmt: skip
        print(f"{label}, n = {n}: criterion {criterion[-1]:.2e}, peak torque {peak[-1]:.2e}")
    return {
        "label": label,
        "reference": reference_label,
        "duration_s": duration,
        "n_control": list(n_values),
        "criterion_error": criterion,
        "peak_torque_error": peak,
        "criterion_order": fitted_order(n_values, criterion),
        "peak_torque_order": fitted_order(n_values, peak, PEAK_FLOOR),
        "reference_criterion": reference_value,
        "reference_peak_torque": reference_peak,
    }


def rms_series(duration):
    manoeuvre = jboom.Manoeuvre(A0, AT, duration)
    reference = solve_rms_torque_bvp(
        inertia=J, static_moment=S, duration=duration, alpha_start=A0, alpha_end=AT, tol=1e-10
    )

    def solve(n):
        return jboom.optimize_motion(PARAMS, manoeuvre, jboom.SplineSpace(n_control=n))

    return series(
        f"RMS torque, T = {duration:g} s", "solve_bvp on eq. (8), tol 1e-10", duration, N_RMS,
        solve, reference.rms_torque, peak_torque(_bvp(reference), duration),
    )  # fmt: skip


def rate_series(duration=1.5, delta=0.05):
    manoeuvre = jboom.Manoeuvre(A0, AT, duration)
    reference = solve_torque_rate_bvp(
        inertia=J, static_moment=S, duration=duration, alpha_start=A0, alpha_end=AT,
        rate_weight=delta, ends="smooth", tol=1e-10,
    )  # fmt: skip

    def solve(n):
        space = jboom.SplineSpace(n_control=n, ends="smooth")
        return jboom.optimize_motion(PARAMS, manoeuvre, space, jboom.TorqueRate(delta))

    return series(
        f"torque rate, smooth ends, T = {duration:g} s, δ = {delta:g} s",
        "solve_bvp on eq. (EP6), tol 1e-10", duration, N_RATE, solve, reference.criterion,
        peak_torque(_bvp(reference), duration),
    )  # fmt: skip


def frame_series(duration=1.0):
    manoeuvre = jboom.Manoeuvre(A0, AT, duration)
    steps = jboom.fixed_steps_for(PARAMS, duration)
    criterion = jboom.WeightedCriterion(
        {"torque": 1.0, "residual": 1.0},
        simulation=jboom.SimulationSettings(solver="duhamel", fixed_steps=steps),
    )

    def solve(n):
        return jboom.optimize_motion(PARAMS, manoeuvre, jboom.SplineSpace(n_control=n), criterion)

    fine = solve(FINE_N)
    return series(
        f"torque + residual, T = {duration:g} s", f"jboom with n = {FINE_N} (no independent "
        "reference)", duration, N_FRAME, solve, float(fine.criterion),
        peak_torque(_spline(fine.motion), duration),
    )  # fmt: skip


def figure(rows):
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(9.0, 7.5), squeeze=False)
    for ax, row in zip(axes.ravel(), rows, strict=True):
        n = np.asarray(row["n_control"], float)
        for key, marker, name in (("criterion_error", "o", "criterion"),
                                  ("peak_torque_error", "s", "peak torque")):  # fmt: skip
            errors = np.abs(np.asarray(row[key]))
            order = row[key.replace("error", "order")]
            shown = np.where(errors > 0, errors, np.nan)
            ax.loglog(n, shown, marker=marker, label=f"{name} (order {order:.1f})")
        ax.axhline(1e-6, color="0.6", lw=0.8, ls=":", label="1e-6")
        ax.axhspan(1e-17, FLOOR, color="0.9", label="below the reference's precision")
        ax.set_ylim(bottom=1e-16)
        ax.set_xlabel("control points n")
        ax.set_ylabel("relative error")
        ax.set_xticks(n[:: max(1, n.size // 6)], [f"{v:g}" for v in n[:: max(1, n.size // 6)]])
        ax.minorticks_off()
        ax.set_title(f"{row['label']}\nreference: {row['reference']}", fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


BEGIN, END = "<!-- convergence:begin -->", "<!-- convergence:end -->"


def markdown(rows, record) -> str:
    """The fitted orders and the errors at the default n = 20 and beyond, as a markdown table."""
    shown = (20, 40, 60, 64, 80)
    lines = [
        BEGIN,
        "Generated by `python experiments/convergence_study.py --docs`: jboom "
        f"{record['packages'].get('jboom')}, git {record.get('git_revision')}.",
        "",
        "| criterion | reference | order (criterion) | order (peak torque) | n | criterion error "
        "| peak-torque error |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        first = True
        for n, c, p in zip(
            row["n_control"], row["criterion_error"], row["peak_torque_error"], strict=True
        ):
            if n not in shown:
                continue
            head = (
                f"{row['label']} | {row['reference']} | {row['criterion_order']:.1f} | "
                f"{row['peak_torque_order']:.1f}"
                if first
                else " | | |"
            )
            lines.append(f"| {head} | {n} | {c:.1e} | {p:.1e} |")
            first = False
    lines.append(END)
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/convergence"))
    parser.add_argument("--docs", action="store_true", help="copy the outputs into docs/figures/")
    args = parser.parse_args(argv)
    rows = [rms_series(1.0), rms_series(3.0), rate_series(), frame_series()]
    record = provenance()
    report = {"smoke": SMOKE, "floor": FLOOR, "series": rows, "provenance": record}
    table = markdown(rows, record)
    files = {"convergence.json": json_bytes(report), "convergence.png": figure_png(figure(rows))}
    write_directory(args.out, {**files, "table.md": table.encode()})
    if args.docs:
        docs = Path(__file__).resolve().parent.parent / "docs"
        (docs / "figures").mkdir(parents=True, exist_ok=True)
        for name in files:
            shutil.copyfile(args.out / name, docs / "figures" / name)
        replace_marked_section(docs / "validation.md", BEGIN, END, table)
    for row in rows:
        print(
            f"{row['label']}: order {row['criterion_order']:.1f} (criterion), "
            f"{row['peak_torque_order']:.1f} (peak torque)"
        )
    return report


if __name__ == "__main__":
    main()
