"""The stiffness study: how the base's stiffness c changes the frame's response to the optimal
motion, and the frame-aware optimum, from soft soil (c = 1e4 N/m) to a rigid support (1e8 N/m),
for T = 1 s and 3 s (paper values otherwise, 45 deg -> 85 deg, boom-angle mode).

    python experiments/stiffness_study.py [--out results/stiffness_study] [--docs]

(a) The RMS-torque optimum (eq. 5; in boom mode it does not depend on c) optimized at every grid
    point by `jboom.solve_batch` (one vmapped call per frame start, both durations in one batch),
    and its frame response: max and RMS of phi - phi_eq(alpha(t)), the residual amplitude A_res,
    peak |F1|; for both frame starts ("zero", the paper's, and "equilibrium"). The max deflection
    comes from `jboom.open_loop_response` (an independent integration of the same motion at
    every c); A_res from both, compared.
(b) A frame-aware optimum, `WeightedCriterion({"torque": 1, "residual": W})` with the frame at
    equilibrium, optimized at each c of a coarser grid (`solve_batch`, L-BFGS through diffrax):
    its RMS torque, A_res and trajectories against c.

With SMOKE=1 the grids shrink so that a test runs the script end to end. Writes `results.json`,
`arrays.npz`, `config.json`, `provenance.json` and the figures `stiffness_*.png`; the folder
appears at once (`jboom.io.write_experiment`). `--docs` also copies the figures to
docs/figures/.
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
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jboom  # noqa: E402
from jboom.io import (  # noqa: E402
    figure_png,
    json_bytes,
    provenance,  # noqa: E402
    pyplot,
    write_experiment,
)

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
CONFIG = {
    "durations_s": [1.0] if SMOKE else [1.0, 3.0],
    "alpha_start_deg": 45.0,
    "alpha_end_deg": 85.0,
    "stiffness_a": {"start": 1e4, "stop": 1e8, "n": 3 if SMOKE else 33, "spacing": "log"},
    "stiffness_b": {"start": 1e4, "stop": 1e5 if SMOKE else 1e6, "n": 2 if SMOKE else 5},
    "frame_starts_a": ["zero", "equilibrium"],
    "frame_start_b": "equilibrium",
    "weights_b": {"torque": 1.0, "residual": 10.0},
    "loss_steps_per_period_b": 10,
    "n_control": 10 if SMOKE else 20,
    "degree": 5,
    "gtol_b": 1e-6,
    "max_iterations_b": 40 if SMOKE else 300,
    "smoke": SMOKE,
}


def _grid(spec):
    return np.geomspace(spec["start"], spec["stop"], spec["n"])


def _motion(coefficients, duration, degree):
    return jboom.BoomMotion(jnp.asarray(coefficients), jnp.asarray(duration), degree)


def _rms_torque(params, coefficients, duration, degree):
    motion = _motion(coefficients, duration, degree)
    return float(jnp.sqrt(jboom.mean_square_torque(params, motion)))


def part_a(manoeuvres, space):
    """RMS-torque optimum at every (c, T), both frame starts, and its open-loop response."""
    c = _grid(CONFIG["stiffness_a"])
    durations = CONFIG["durations_s"]
    cc, tt = np.meshgrid(c, durations, indexing="ij")  # (n_c, n_T)
    params = jboom.broadcast_batch(jboom.BoomParameters(stiffness=cc.ravel()))
    manoeuvre = jboom.broadcast_batch(
        jboom.Manoeuvre(manoeuvres[0].alpha_start, manoeuvres[0].alpha_end, tt.ravel())
    )
    out, timing = {}, {}
    for start in CONFIG["frame_starts_a"]:
        steps = jboom.frame_steps(params, manoeuvre.duration)
        frame = jboom.FrameSettings(frame_start=start, max_steps=int(np.max(steps)))
        t0 = time.perf_counter()
        result = jboom.solve_batch(params, manoeuvre, space=space, frame=frame)
        jax.block_until_ready(result)
        timing[start] = time.perf_counter() - t0
        shape = cc.shape
        row = {
            name: np.asarray(getattr(result, name)).reshape(shape)
            for name in (
                "criterion",
                "residual_amplitude",
                "phi_deviation_rms",
                "peak_rod_force",
                "phi_min",
                "psi_min",
                "psi_max",
                "converged",
                "frame_ok",
                "geometry_ok",
            )
        }
        row["coefficients"] = np.asarray(result.coefficients).reshape(*shape, -1)
        # the same motion (per T) executed open-loop at every c: an independent integration
        deflection_max = np.empty(shape)
        residual_open = np.empty(shape)
        for j, duration in enumerate(durations):
            motion = _motion(row["coefficients"][0, j], duration, space.degree)
            response = jboom.open_loop_response(
                jboom.BoomParameters(), motion, c, frame_start=start
            )
            deflection_max[:, j] = np.asarray(response.deflection_max)
            residual_open[:, j] = np.asarray(response.residual_amplitude)
        row["deflection_max"] = deflection_max
        row["residual_open_loop"] = residual_open
        out[start] = row
    return c, out, timing


@eqx.filter_jit
def _vmapped_solve(params, manoeuvre, space, criterion, settings):
    return jax.vmap(lambda p, m: jboom.solve_motion(p, m, space, criterion, settings))(
        params, manoeuvre
    )


@eqx.filter_jit
def _vmapped_terms(params, motion, criterion):
    return jax.vmap(criterion.terms)(params, motion)


def part_b(space):
    """The frame-aware optimum at every c of the coarser grid, per duration."""
    c = _grid(CONFIG["stiffness_b"])
    settings = jboom.MinimizeSettings(
        gtol=CONFIG["gtol_b"], max_iterations=CONFIG["max_iterations_b"]
    )
    start = CONFIG["frame_start_b"]
    a0, a1 = np.deg2rad(CONFIG["alpha_start_deg"]), np.deg2rad(CONFIG["alpha_end_deg"])
    rows, timing = [], {}
    for duration in CONFIG["durations_s"]:
        stiffest = jboom.BoomParameters(stiffness=c.max())
        steps = jboom.fixed_steps_for(stiffest, duration, CONFIG["loss_steps_per_period_b"])
        criterion = jboom.WeightedCriterion(
            CONFIG["weights_b"],
            frame_start=start,
            simulation=jboom.SimulationSettings(fixed_steps=steps),
        )
        params = jboom.broadcast_batch(jboom.BoomParameters(stiffness=c))
        manoeuvre = jboom.broadcast_batch(jboom.Manoeuvre(a0, a1, duration), c.size)
        # jax.vmap of solve_motion: `solve_batch`'s shard_map fails for a criterion with a
        # simulated term (equinox closure conversion inside diffrax's checkpointed adjoint)
        t0 = time.perf_counter()
        result = _vmapped_solve(params, manoeuvre, space, criterion, settings)
        jax.block_until_ready(result)
        timing[str(duration)] = time.perf_counter() - t0
        coefficients = np.asarray(result.motion.coefficients)
        rms = [
            _rms_torque(jboom.BoomParameters(stiffness=ci), coefficients[i], duration, 5)
            for i, ci in enumerate(c)
        ]
        # every frame term of each lane's optimum at its own c, 20 equal steps per period
        check = jboom.SimulationSettings(fixed_steps=jboom.fixed_steps_for(stiffest, duration, 20))
        terms = _vmapped_terms(
            params, result.motion, jboom.WeightedCriterion(
                {"deflection": 1.0, "residual": 1.0, "peak_rod_force": 1.0},
                frame_start=start, simulation=check,
            ),
        )  # fmt: skip
        rows.append(
            {
                "duration_s": duration,
                "loss_fixed_steps": steps,
                "criterion": np.asarray(result.criterion),
                "rms_torque": np.asarray(rms),
                "residual_amplitude": np.asarray(terms["residual"]),
                "phi_deviation_rms": np.asarray(terms["deflection"]),
                "peak_rod_force": np.asarray(terms["peak_rod_force"]),
                "converged": np.asarray(result.converged),
                "iterations": np.asarray(result.iterations),
                "coefficients": coefficients,
            }
        )
    return c, rows, timing


def criteria_figure(c_a, a, c_b, b):
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    styles = {"zero": "-", "equilibrium": "--"}
    colours = {1.0: "C0", 3.0: "C1"}
    for start, row in a.items():
        for j, duration in enumerate(CONFIG["durations_s"]):
            kw = {"ls": styles[start], "color": colours.get(duration, "C2")}
            label = f"T = {duration:g} s, frame start {start}"
            axes[0, 0].loglog(c_a, np.rad2deg(row["deflection_max"][:, j]), label=label, **kw)
            axes[0, 1].loglog(c_a, np.rad2deg(row["residual_amplitude"][:, j]), label=label, **kw)
            axes[1, 0].loglog(c_a, 1e-3 * row["peak_rod_force"][:, j], label=label, **kw)
    for row in b:
        d = row["duration_s"]
        axes[0, 1].loglog(
            c_b, np.rad2deg(row["residual_amplitude"]), "o:", color=colours.get(d, "C2"),
            label=f"T = {d:g} s, frame-aware optimum (equilibrium)",
        )  # fmt: skip
        axes[1, 1].semilogx(
            c_b, row["rms_torque"] / 1e3, "o-", color=colours.get(d, "C2"),
            label=f"T = {d:g} s, frame-aware optimum",
        )  # fmt: skip
    for j, duration in enumerate(CONFIG["durations_s"]):
        axes[1, 1].axhline(
            a["equilibrium"]["criterion"][0, j] / 1e3, color=colours.get(duration, "C2"),
            ls="--", lw=1, label=f"T = {duration:g} s, RMS-torque optimum",
        )  # fmt: skip
    labels = (
        "max |φ − φ_eq(α)| (deg)",
        "residual amplitude A_res (deg)",
        "peak |F1| (kN)",
        "RMS torque (kN m)",
    )
    for ax, label in zip(axes.flat, labels, strict=True):
        ax.set_xlabel("stiffness c (N/m)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7)
    axes[0, 1].legend(fontsize=6)
    axes[1, 1].legend(fontsize=7)
    fig.suptitle("RMS-torque optimum (boom mode) and the frame's response against stiffness")
    fig.tight_layout()
    return fig


def trajectories_figure(c_b, b, degree):
    plt = pyplot()
    fig, axes = plt.subplots(len(b), 2, figsize=(11, 3.6 * len(b)), squeeze=False)
    for i, row in enumerate(b):
        duration = row["duration_s"]
        t = np.linspace(0.0, duration, 401)
        for k, ci in enumerate(c_b):
            motion = _motion(row["coefficients"][k], duration, degree)
            params = jboom.BoomParameters(stiffness=ci)
            alpha, alpha_ddot = np.asarray(motion(t)), np.asarray(motion(t, 2))
            torque = np.asarray(jboom.boom_torque(params, alpha, alpha_ddot))
            colour = pyplot().cm.viridis(k / max(1, len(c_b) - 1))
            axes[i, 0].plot(t, np.rad2deg(alpha), color=colour, label=f"c = {ci:.0e}")
            axes[i, 1].plot(t, torque / 1e3, color=colour)
        axes[i, 0].set_ylabel(f"α (deg), T = {duration:g} s")
        axes[i, 1].set_ylabel("drive torque M (kN m)")
        for ax in axes[i]:
            ax.set_xlabel("time t (s)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Frame-aware optimum (torque + residual vibration) at several stiffness values")
    fig.tight_layout()
    return fig


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="results/stiffness_study")
    parser.add_argument("--docs", action="store_true", help="copy the figures to docs/figures")
    args = parser.parse_args(argv)
    space = jboom.SplineSpace(n_control=CONFIG["n_control"], degree=CONFIG["degree"])
    a0, a1 = np.deg2rad(CONFIG["alpha_start_deg"]), np.deg2rad(CONFIG["alpha_end_deg"])
    manoeuvres = [jboom.Manoeuvre(a0, a1, d) for d in CONFIG["durations_s"]]
    c_a, a, timing_a = part_a(manoeuvres, space)
    c_b, b, timing_b = part_b(space)

    summary = {"stiffness_a": c_a, "stiffness_b": c_b, "timing_s": {"a": timing_a, "b": timing_b}}
    for start, row in a.items():
        rel = np.abs(row["residual_open_loop"] / row["residual_amplitude"] - 1)
        summary[f"a_{start}"] = {
            "rms_torque_range": [float(row["criterion"].min()), float(row["criterion"].max())],
            "rms_torque_per_T": row["criterion"][0].tolist(),
            "criterion_spread_over_c": float(
                np.max(np.abs(row["criterion"] / row["criterion"][:1] - 1))
            ),
            "residual_deg": np.rad2deg(row["residual_amplitude"]).T.tolist(),
            "deflection_max_deg": np.rad2deg(row["deflection_max"]).T.tolist(),
            "deflection_rms_deg": np.rad2deg(row["phi_deviation_rms"]).T.tolist(),
            "peak_rod_force_N": row["peak_rod_force"].T.tolist(),
            "phi_min_deg": np.rad2deg(row["phi_min"]).T.tolist(),
            "psi_min_deg": np.rad2deg(row["psi_min"]).T.tolist(),
            "geometry_ok": row["geometry_ok"].T.tolist(),
            "all_converged": bool(np.all(row["converged"])),
            "all_frame_ok": bool(np.all(row["frame_ok"])),
            "residual_open_loop_vs_batch_max_rel": float(np.max(rel)),
        }
    summary["b"] = [
        {
            "duration_s": row["duration_s"],
            "loss_fixed_steps": row["loss_fixed_steps"],
            "rms_torque": row["rms_torque"].tolist(),
            "criterion": row["criterion"].tolist(),
            "residual_deg": np.rad2deg(row["residual_amplitude"]).tolist(),
            "deflection_rms_deg": np.rad2deg(row["phi_deviation_rms"]).tolist(),
            "peak_rod_force_N": row["peak_rod_force"].tolist(),
            "converged": row["converged"].tolist(),
            "iterations": row["iterations"].tolist(),
        }
        for row in b
    ]
    arrays = {"stiffness_a": c_a, "stiffness_b": c_b}
    for start, row in a.items():
        arrays.update({f"a_{start}_{k}": v for k, v in row.items()})
    for row in b:
        tag = f"b_T{row['duration_s']:g}"
        arrays.update({f"{tag}_{k}": v for k, v in row.items() if isinstance(v, np.ndarray)})
    figures = {
        "stiffness_criteria.png": figure_png(criteria_figure(c_a, a, c_b, b), dpi=80),
        "stiffness_trajectories.png": figure_png(trajectories_figure(c_b, b, space.degree), dpi=80),
    }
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
    print(json_bytes({"out": str(out), **summary["timing_s"]}).decode())


if __name__ == "__main__":
    main()
