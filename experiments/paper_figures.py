"""Regenerate the paper's Figs. 2-8 (T = 1 s and 3 s) with jboom, each overlaid with the
independent reference: the Euler-Poisson BVP (8)-(9) solved by scipy's solve_bvp, and the frame's
response to the BVP torque integrated by scipy's solve_ivp (DOP853).

    python experiments/paper_figures.py [--out results/paper_figures] [--docs]

`--docs` also copies the figures and the agreement table into docs/figures/. With the
environment variable SMOKE=1 the sizes shrink so that the tests run the script in seconds.
Writes PNG figures, their data (`figN_*.csv`), `agreement.json`, `config.json` and
`provenance.json`; the folder appears at once when everything is done.
"""

from __future__ import annotations

import argparse
import io
import os
import shutil
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import scipy.integrate  # noqa: E402

import jboom  # noqa: E402
from jboom.io import (  # noqa: E402
    figure_png,
    json_bytes,
    provenance,  # noqa: E402
    pyplot,
    write_directory,
)
from jboom.reference import solve_rms_torque_bvp  # noqa: E402

SMOKE = os.environ.get("SMOKE", "") not in ("", "0")
DURATIONS = (1.0, 3.0)
MOUNTS = ((0.5, 1.0), (1.0, 1.0))  # (a1, a2) of the paper's Fig. 8 a and b
CONFIG = {
    "durations_s": DURATIONS,
    "alpha_start_deg": 45.0,
    "alpha_end_deg": 85.0,
    "mounts_m": MOUNTS,
    "frame_start": "zero",
    "n_control": 12 if SMOKE else 40,
    "degree": 5,
    "n_save": 201 if SMOKE else 1501,
    "bvp_tol": 1e-6 if SMOKE else 1e-10,
    "ivp_rtol": 1e-9 if SMOKE else 1e-12,
    "smoke": SMOKE,
}


def frame_reference(params: jboom.BoomParameters, torque, t_eval, phi_start):
    """Eq. (2b) driven by the reference torque, integrated with scipy (independent of diffrax)."""
    j2 = float(params.frame_inertia)
    k = float(params.frame_spring_stiffness)
    w = float(params.frame_gravity_moment)
    phi0 = float(params.frame_rest_angle)

    def rhs(t, y):
        return [y[1], (-torque(t) - w * np.cos(y[0]) - k * (y[0] - phi0)) / j2]

    sol = scipy.integrate.solve_ivp(
        rhs,
        (t_eval[0], t_eval[-1]),
        [phi_start, 0.0],
        method="DOP853",
        t_eval=t_eval,
        rtol=CONFIG["ivp_rtol"],
        atol=1e-14,
    )
    if not sol.success:
        raise RuntimeError(f"reference solve_ivp failed: {sol.message}")
    return sol.y[0]


def rod_force_reference(torque, psi, a1, a2):
    """Eq. (3), written out in numpy."""
    return torque * np.sqrt(a1**2 + a2**2 - 2 * a1 * a2 * np.cos(psi)) / (a1 * a2 * np.sin(psi))


def solve_case(duration: float):
    params = jboom.BoomParameters()
    a0, a1 = np.deg2rad(CONFIG["alpha_start_deg"]), np.deg2rad(CONFIG["alpha_end_deg"])
    manoeuvre = jboom.Manoeuvre(a0, a1, duration)
    space = jboom.SplineSpace(n_control=CONFIG["n_control"], degree=CONFIG["degree"])
    result = jboom.optimize_motion(params, manoeuvre, space)
    sim = jboom.simulate(
        params, result.motion, frame_start=CONFIG["frame_start"], n_save=CONFIG["n_save"]
    )
    jboom.check_simulation(sim)
    t = np.asarray(sim.t)
    bvp = solve_rms_torque_bvp(
        inertia=float(params.driven_inertia),
        static_moment=float(params.static_moment),
        duration=duration,
        alpha_start=a0,
        alpha_end=a1,
        tol=CONFIG["bvp_tol"],
    )
    phi_ref = frame_reference(params, bvp.torque, t, float(params.frame_rest_angle))
    jboom_side = {
        "alpha": np.asarray(sim.alpha),
        "alpha_dot": np.asarray(sim.alpha_dot),
        "alpha_ddot": np.asarray(sim.alpha_ddot),
        "torque": np.asarray(sim.torque),
        "phi": np.asarray(sim.phi),
        "psi": np.asarray(sim.psi),
    }
    reference = {
        "alpha": bvp.alpha(t),
        "alpha_dot": bvp.alpha(t, 1),
        "alpha_ddot": bvp.alpha(t, 2),
        "torque": bvp.torque(t),
        "phi": phi_ref,
        "psi": bvp.alpha(t) - phi_ref,
    }
    for a_1, a_2 in MOUNTS:
        mounted = jboom.BoomParameters(boom_mount=a_1, frame_mount=a_2)
        key = f"rod_force_{a_1:g}_{a_2:g}"
        jboom_side[key] = np.asarray(jboom.rod_force(mounted, sim.torque, sim.psi))
        reference[key] = rod_force_reference(reference["torque"], reference["psi"], a_1, a_2)
    agreement = {
        "duration_s": duration,
        "rms_torque_jboom": float(result.criterion),
        "rms_torque_bvp": bvp.rms_torque,
        "rms_relative_error": abs(float(result.criterion) - bvp.rms_torque) / bvp.rms_torque,
        "optimizer_iterations": int(result.iterations),
        "optimizer_converged": bool(result.converged),
        "bvp_nodes": bvp.n_nodes,
        "bvp_max_residual": bvp.max_residual,
    }
    for name in jboom_side:
        err = np.max(np.abs(jboom_side[name] - reference[name]))
        agreement[f"max_abs_error_{name}"] = float(err)
        agreement[f"max_abs_{name}"] = float(np.max(np.abs(reference[name])))
    return t, jboom_side, reference, agreement


FIGURES = [
    ("fig2_alpha", "alpha", np.rad2deg(1.0), "boom angle α (deg)"),
    ("fig3_alpha_dot", "alpha_dot", 1.0, "angular speed α' (rad/s)"),
    ("fig4_alpha_ddot", "alpha_ddot", 1.0, "angular acceleration α'' (rad/s²)"),
    ("fig5_torque", "torque", 1e-3, "drive torque M (kN m)"),
    ("fig6_phi", "phi", np.rad2deg(1.0), "frame angle φ (deg)"),
    ("fig7_psi", "psi", np.rad2deg(1.0), "relative angle ψ (deg)"),
]


def _csv(columns: dict[str, np.ndarray]) -> bytes:
    buffer = io.StringIO()
    np.savetxt(
        buffer,
        np.column_stack(list(columns.values())),
        delimiter=",",
        header=",".join(columns),
        comments="",
        fmt="%.12e",
    )
    return buffer.getvalue().encode()


def _panel(ax, t, ours, ref, scale, label, title):
    ax.plot(t, scale * ref, color="0.6", lw=3.5, label="BVP reference (scipy)")
    ax.plot(t, scale * ours, color="C0", lw=1.4, label="jboom (B-spline + diffrax)")
    ax.set_title(title)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)


def make_figures(cases) -> dict[str, bytes]:
    plt = pyplot()
    files = {}
    letters = "ab"
    for stem, key, scale, label in FIGURES:
        fig, axes = plt.subplots(1, len(cases), figsize=(10, 3.6))
        columns = {}
        for i, (ax, (t, ours, ref, _)) in enumerate(zip(axes, cases, strict=True)):
            T = DURATIONS[i]
            _panel(ax, t, ours[key], ref[key], scale, label, f"({letters[i]}) T = {T:g} s")
            columns[f"t_T{T:g}"] = t
            columns[f"{key}_jboom_T{T:g}"] = ours[key]
            columns[f"{key}_bvp_T{T:g}"] = ref[key]
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        files[f"{stem}.png"] = figure_png(fig)
        files[f"{stem}.csv"] = _csv(columns)
    fig, axes = plt.subplots(len(MOUNTS), len(cases), figsize=(10, 6.5), squeeze=False)
    columns = {}
    for r, (a_1, a_2) in enumerate(MOUNTS):
        key = f"rod_force_{a_1:g}_{a_2:g}"
        for c, (t, ours, ref, _) in enumerate(cases):
            T = DURATIONS[c]
            title = f"({letters[r]}) a1 = {a_1:g} m, a2 = {a_2:g} m, T = {T:g} s"
            _panel(axes[r, c], t, ours[key], ref[key], 1e-3, "rod force F1 (kN)", title)
            columns[f"t_T{T:g}"] = t
            columns[f"{key}_jboom_T{T:g}"] = ours[key]
            columns[f"{key}_bvp_T{T:g}"] = ref[key]
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    files["fig8_rod_force.png"] = figure_png(fig)
    files["fig8_rod_force.csv"] = _csv(columns)
    return files


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/paper_figures"))
    parser.add_argument("--docs", action="store_true", help="copy figures into docs/figures/")
    args = parser.parse_args(argv)
    cases = [solve_case(T) for T in DURATIONS]
    agreement = [case[3] for case in cases]
    files = make_figures(cases)
    files["agreement.json"] = json_bytes(agreement)
    files["config.json"] = json_bytes(CONFIG)
    files["provenance.json"] = json_bytes(provenance())
    write_directory(args.out, files)
    if args.docs:
        docs = Path(__file__).resolve().parent.parent / "docs" / "figures"
        docs.mkdir(parents=True, exist_ok=True)
        for name in files:
            if name.endswith(".png") or name == "agreement.json":
                shutil.copyfile(args.out / name, docs / name)
    for row in agreement:
        print(
            f"T = {row['duration_s']:g} s: RMS torque jboom {row['rms_torque_jboom']:.6f}, "
            f"BVP {row['rms_torque_bvp']:.6f} N m, rel. error {row['rms_relative_error']:.2e}; "
            f"max |alpha error| {row['max_abs_error_alpha']:.2e} rad"
        )
    return {"agreement": agreement, "out": str(args.out)}


if __name__ == "__main__":
    main()
