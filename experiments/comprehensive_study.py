"""The comprehensive-criterion study: RMS(M), RMS(M') and A_res as delta varies, and the price
of zero residual vibration across stiffness values (boom mode).

    python experiments/comprehensive_study.py [--out results/comprehensive] [--docs]

Part 1: for T = 1 s and 3 s and both end conditions (`rest`, `smooth`), the optimum of
$C_\\delta = [\\frac1T\\int (M^2 + \\delta^2 \\dot M^2)dt]^{1/2}$ for each delta in `DELTAS`,
evaluated by RMS M, RMS M' (quadrature) and A_res (adaptive diffrax simulation from static
equilibrium). Part 2: for each stiffness c in `STIFFNESSES`, the RMS-torque optimum and the
optimum of torque + `RESIDUAL_WEIGHT` x (A_res / (S / c l2^2))^2 (L-BFGS through the
simulation): their RMS torque and A_res. Cylinder mode is not included.

Writes `study.json`, `study.md`, `comprehensive_*.png`, `config.json`, `provenance.json`
atomically; `--docs` copies the figures into docs/figures/ and the tables into
docs/comprehensive-study.md (between its table markers). SMOKE=1 shrinks every list.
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
from jboom import motion_measures  # noqa: E402
from jboom.io import (  # noqa: E402
    figure_png,
    json_bytes,
    provenance,  # noqa: E402
    pyplot,
    write_directory,
)

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
CONFIG = {
    "mode": "boom",
    "durations_s": (1.0,) if SMOKE else (1.0, 3.0),
    "ends": ("rest", "smooth"),
    "deltas_s": (0.0, 0.05) if SMOKE else (0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5),
    "alpha_start_deg": 45.0,
    "alpha_end_deg": 85.0,
    "frame_start": "equilibrium",
    "n_control": 10 if SMOKE else 24,
    "degree": 5,
    "price_duration_s": 1.0,
    "price_stiffnesses": (5e5,) if SMOKE else (1e5, 3e5, 1e6, 3e6, 1e7),
    "max_iterations": 30 if SMOKE else 500,
    "smoke": SMOKE,
}


def _manoeuvre(T):
    a0, a1 = np.deg2rad(CONFIG["alpha_start_deg"]), np.deg2rad(CONFIG["alpha_end_deg"])
    return jboom.Manoeuvre(a0, a1, T)


def delta_sweep(params):
    rows = []
    settings = jboom.MinimizeSettings(max_iterations=CONFIG["max_iterations"])
    for T in CONFIG["durations_s"]:
        for ends in CONFIG["ends"]:
            space = jboom.SplineSpace(n_control=CONFIG["n_control"], ends=ends)
            for delta in CONFIG["deltas_s"]:
                start = time.perf_counter()
                r = jboom.optimize_motion(
                    params, _manoeuvre(T), space, jboom.TorqueRate(delta), settings
                )
                seconds = time.perf_counter() - start
                m = motion_measures(params, r.motion, frame_start=CONFIG["frame_start"])
                rows.append(
                    {
                        "duration_s": T,
                        "ends": ends,
                        "delta_s": delta,
                        "criterion": float(r.criterion),
                        "converged": bool(r.converged),
                        "iterations": int(r.iterations),
                        "seconds": seconds,
                    }
                    | m
                )
                print(rows[-1], flush=True)
    return rows


def residual_price(base_params):
    rows = []
    T = CONFIG["price_duration_s"]
    for c in CONFIG["price_stiffnesses"]:
        params = jboom.BoomParameters(stiffness=c)
        space = jboom.SplineSpace(n_control=CONFIG["n_control"])
        free = jboom.optimize_motion(params, _manoeuvre(T), space)
        # the exact zero-residual end condition (SQP, `MotionConstraints(zero_residual=True)`)
        start = time.perf_counter()
        zero = jboom.optimize_motion(
            params,
            _manoeuvre(T),
            space,
            constraints=jboom.MotionConstraints(zero_residual=True),
            frame_start=CONFIG["frame_start"],
        )
        seconds = time.perf_counter() - start
        a = motion_measures(params, free.motion, frame_start=CONFIG["frame_start"])
        b = motion_measures(params, zero.motion, frame_start=CONFIG["frame_start"])
        rows.append(
            {
                "stiffness": c,
                "frequency_hz": float(jboom.frame_natural_frequency(params)) / (2 * np.pi),
                "rms_torque_free": a["rms_torque"],
                "residual_free_deg": a["residual_amplitude"],
                "rms_torque_zero_residual": b["rms_torque"],
                "residual_zero_residual_deg": b["residual_amplitude"],
                "price_percent": 100 * (b["rms_torque"] / a["rms_torque"] - 1),
                "converged": bool(zero.converged),
                "iterations": int(zero.iterations),
                "seconds": seconds,
            }
        )
        print(rows[-1], flush=True)
    return rows


def figures(rows, price) -> dict[str, bytes]:
    plt = pyplot()
    files = {}
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for T in CONFIG["durations_s"]:
        for ends, style in zip(CONFIG["ends"], ("-o", "--s"), strict=True):
            sel = [r for r in rows if r["duration_s"] == T and r["ends"] == ends]
            d = np.array([max(r["delta_s"], 1e-3) for r in sel])
            label = f"T = {T:g} s, {ends}"
            axes[0].semilogx(d, [r["rms_torque"] / 1e3 for r in sel], style, ms=3, label=label)
            axes[1].loglog(d, [r["rms_torque_rate"] / 1e3 for r in sel], style, ms=3, label=label)
            axes[2].loglog(d, [max(r["residual_amplitude"], 1e-12) for r in sel], style, ms=3)
    for ax, label in zip(axes, ("RMS M (kN m)", "RMS M' (kN m/s)", "A_res (deg)"), strict=True):
        ax.set_xlabel("δ (s) (δ = 0 drawn at 1e-3)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    files["comprehensive_delta.png"] = figure_png(fig, dpi=80)
    fig, axes = plt.subplots(1, len(CONFIG["durations_s"]), figsize=(8, 3.2), squeeze=False)
    for ax, T in zip(axes[0], CONFIG["durations_s"], strict=True):
        for ends, style in zip(CONFIG["ends"], ("-o", "--s"), strict=True):
            sel = [r for r in rows if r["duration_s"] == T and r["ends"] == ends]
            ax.loglog(
                [r["rms_torque_rate"] / 1e3 for r in sel],
                [r["rms_torque"] / 1e3 for r in sel],
                style,
                ms=3,
                label=ends,
            )
        ax.set_title(f"T = {T:g} s: trade-off as δ grows")
        ax.set_xlabel("RMS M' (kN m/s)")
        ax.set_ylabel("RMS M (kN m)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    files["comprehensive_tradeoff.png"] = figure_png(fig, dpi=80)
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    c = [r["stiffness"] for r in price]
    axes[0].semilogx(c, [r["price_percent"] for r in price], "-o", ms=3)
    axes[0].set_ylabel("RMS torque increase (%)")
    axes[1].loglog(c, [r["residual_free_deg"] for r in price], "-o", ms=3, label="RMS optimum")
    axes[1].loglog(
        c,
        [r["residual_zero_residual_deg"] for r in price],
        "-s",
        ms=3,
        label="zero-residual (exact)",
    )
    axes[1].set_ylabel("A_res (deg)")
    axes[1].legend(fontsize=7)
    for ax in axes:
        ax.set_xlabel("stiffness c (N/m)")
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"price of zero residual vibration, T = {CONFIG['price_duration_s']:g} s")
    fig.tight_layout()
    files["comprehensive_price.png"] = figure_png(fig, dpi=80)
    return files


def tables(rows, price) -> str:
    lines = [
        "| T (s) | ends | δ (s) | C_δ (N m) | RMS M (N m) | RMS M' (N m/s) | A_res (deg) | iterations |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['duration_s']:g} | {r['ends']} | {r['delta_s']:g} | {r['criterion']:.1f} | "
            f"{r['rms_torque']:.1f} | {r['rms_torque_rate']:.0f} | "
            f"{r['residual_amplitude']:.3g} | {r['iterations']} |"
        )
    lines += [
        "",
        "| c (N/m) | f (Hz) | RMS M, free (N m) | A_res, free (deg) | RMS M, zero residual (N m)"
        " | A_res, zero residual (deg) | price (%) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in price:
        lines.append(
            f"| {r['stiffness']:.0e} | {r['frequency_hz']:.2f} | {r['rms_torque_free']:.1f} | "
            f"{r['residual_free_deg']:.3g} | {r['rms_torque_zero_residual']:.1f} | "
            f"{r['residual_zero_residual_deg']:.2g} | {r['price_percent']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def replace_between_markers(path: Path, markdown: str) -> None:
    """Put `markdown` between the `<!-- table:start -->` and `<!-- table:end -->` lines of the
    document at `path` (also used by baselines_table.py)."""
    start, end = "<!-- table:start -->", "<!-- table:end -->"
    text = path.read_text() if path.exists() else ""
    if start in text and end in text:
        head, rest = text.split(start, 1)
        path.write_text(head + start + "\n" + markdown + end + rest.split(end, 1)[1])
    else:
        print(f"{path} has no table markers; the table is only in the output folder")


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/comprehensive"))
    parser.add_argument("--docs", action="store_true", help="Also update docs/.")
    args = parser.parse_args(argv)
    params = jboom.BoomParameters()
    rows = delta_sweep(params)
    price = residual_price(params)
    markdown = tables(rows, price)
    files = figures(rows, price)
    files["study.json"] = json_bytes({"delta_sweep": rows, "residual_price": price})
    files["study.md"] = markdown.encode()
    files["config.json"] = json_bytes(CONFIG)
    files["provenance.json"] = json_bytes(provenance())
    write_directory(args.out, files)
    if args.docs:
        root = Path(__file__).resolve().parent.parent / "docs"
        (root / "figures").mkdir(exist_ok=True)
        for name, content in files.items():
            if name.endswith(".png"):
                (root / "figures" / name).write_bytes(content)
        replace_between_markers(root / "comprehensive-study.md", markdown)
    return {"delta_sweep": rows, "residual_price": price}


if __name__ == "__main__":
    main()
