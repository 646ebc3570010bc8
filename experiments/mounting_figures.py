"""Figures of the mounting design (docs/mounting-design.md) for the paper's optimal motion
(RMS torque, 45 deg -> 85 deg in 1 s): the paper's Fig. 8 (the rod force at its two
mountings, a1 = 0.5 m, a2 = 1 m and a1 = a2 = 1 m) beside the force at the optimal mounting
for the peak rod force with the cylinder's length held in [0.7 m, 1.2 m], and a design map of
that objective over (a1, a2) with the constraints' boundaries and the optimum marked.

    python experiments/mounting_figures.py [--out results/mounting_figures] [--docs]

`--docs` copies the figures to docs/figures/. SMOKE=1: 8 control points and a coarse map
(for the tests).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom.io import figure_png, provenance, pyplot, write_experiment  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
N_CONTROL = 8 if SMOKE else 20
N_MAP = 41 if SMOKE else 241
MOUNTS = ((0.5, 1.0), (1.0, 1.0))  # (a1, a2) of the paper's Fig. 8 a and b
LIMITS = {"min_length": 0.7, "max_length": 1.2, "max_stroke_ratio": 2.0}
BOUNDS = (0.2, 2.0)


def _force(torque, psi, a1, a2):
    """Eq. (3) written out: F1 = M L / (a1 a2 sin psi)."""
    length = np.sqrt(a1**2 + a2**2 - 2 * a1 * a2 * np.cos(psi))
    return torque * length / (a1 * a2 * np.sin(psi))


def solve():
    problem = jboom.Problem(n_control=N_CONTROL)
    design = jboom.design_mounting(problem, objective="peak", **LIMITS)
    arrays = design.arrays()
    summary = design.summary()
    sim = design.simulation
    for a1, a2 in MOUNTS:
        mounted = jboom.BoomParameters(boom_mount=a1, frame_mount=a2)
        m = jboom.measure(mounted, design.motion, sim.t, sim.phi, sim.phi_dot)
        summary[f"fig8_{a1:g}_{a2:g}"] = {
            "peak_force": float(m.peak_rod_force),
            "rms_force": float(m.rms_rod_force),
            "peak_stroke_speed": float(m.peak_stroke_speed),
            "cylinder_length_min": float(m.length_min),
            "cylinder_length_max": float(m.length_max),
        }
    return design, arrays, summary


def design_map(arrays):
    """The peak |F1| over the saved grid (N), L_min and L_max (m) on a log grid of mounts."""
    axis = np.geomspace(*BOUNDS, N_MAP)
    a1, a2 = np.meshgrid(axis, axis, indexing="ij")
    psi, torque = arrays["psi"], arrays["torque"]
    peak = np.empty_like(a1)
    for i in range(N_MAP):
        peak[i] = np.max(np.abs(_force(torque, psi, a1[i, :, None], a2[i, :, None])), axis=-1)
    psi_range = np.array([psi.min(), psi.max()])
    lengths = np.sqrt(
        a1[..., None] ** 2
        + a2[..., None] ** 2
        - 2 * a1[..., None] * a2[..., None] * np.cos(psi_range)
    )
    return a1, a2, peak, lengths[..., 0], lengths[..., 1]


def fig8_figure(arrays, summary):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    t, psi, torque = arrays["t"], arrays["psi"], arrays["torque"]
    for (a1, a2), style in zip(MOUNTS, ("--", ":"), strict=True):
        label = f"Fig. 8{'ab'[MOUNTS.index((a1, a2))]}: a1 = {a1:g} m, a2 = {a2:g} m"
        ax.plot(t, 1e-3 * _force(torque, psi, a1, a2), style, lw=1.5, label=label)
    ax.plot(
        t,
        1e-3 * arrays["rod_force"],
        lw=2,
        label=f"optimum: a1 = {summary['a1']:.3f} m, a2 = {summary['a2']:.3f} m",
    )
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("rod force F1 (kN)")
    ax.set_title(
        "Rod force of the RMS-torque optimum (T = 1 s); optimum: least peak |F1|\n"
        "with 0.7 m ≤ L ≤ 1.2 m and L_max/L_min ≤ 2"
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def map_figure(grid, summary):
    plt = pyplot()
    a1, a2, peak, l_min, l_max = grid
    fig, ax = plt.subplots(figsize=(7, 6))
    levels = np.geomspace(peak.min(), np.percentile(peak, 95), 25)
    filled = ax.contourf(a1, a2, 1e-3 * peak, levels=1e-3 * levels, cmap="viridis")
    fig.colorbar(filled, ax=ax, label="peak |F1| (kN)")
    for values, limit, label, color in (
        (l_min, LIMITS["min_length"], "L_min = 0.7 m", "w"),
        (l_max, LIMITS["max_length"], "L_max = 1.2 m", "r"),
        (l_max / l_min, LIMITS["max_stroke_ratio"], "L_max/L_min = 2", "orange"),
    ):
        contour = ax.contour(a1, a2, values, levels=[limit], colors=color, linewidths=1.5)
        ax.clabel(contour, fmt={limit: label}, fontsize=8)
    feasible = (
        (l_min >= LIMITS["min_length"])
        & (l_max <= LIMITS["max_length"])
        & (l_max / l_min <= LIMITS["max_stroke_ratio"])
    )
    ax.contourf(a1, a2, feasible.astype(float), levels=[0.5, 1.5], colors="none", hatches=["//"])
    for a1_, a2_ in MOUNTS:
        ax.plot(a1_, a2_, "s", color="w", mec="k")
    ax.plot(summary["a1"], summary["a2"], "*", ms=16, color="r", mec="k", label="optimum")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("boom mount a1 (m)")
    ax.set_ylabel("frame mount a2 (m)")
    ax.set_title("Design map: peak |F1| (hatched: the limits met; squares: Fig. 8)")
    ax.legend(loc="lower left")
    fig.tight_layout()
    return fig


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/mounting_figures"))
    parser.add_argument("--docs", action="store_true")
    args = parser.parse_args(argv)
    design, arrays, summary = solve()
    grid = design_map(arrays)
    docs = Path(__file__).resolve().parent.parent / "docs" / "figures"
    write_experiment(
        args.out,
        results=[summary],
        arrays={**arrays, "map_a1": grid[0], "map_a2": grid[1], "map_peak": grid[2]},
        config={"smoke": SMOKE, "n_control": N_CONTROL, "limits": LIMITS, "bounds": BOUNDS},
        provenance=provenance(),
        figures={
            "mounting_fig8.png": figure_png(fig8_figure(arrays, summary)),
            "mounting_map.png": figure_png(map_figure(grid, summary)),
        },
        docs_figures=docs if args.docs else None,
    )
    print({k: v for k, v in summary.items() if k != "constraints"})


if __name__ == "__main__":
    main()
