"""`jboom design`: the cylinder's mounting points (a1, a2) for a boom-mode motion.

The motion is the optimum of the problem that the options of `jboom optimize` describe (the
paper's case by default); `jboom.design_mounting` then minimises the objective over the mounts
under the limits. The output folder holds the arrays, the configuration, provenance, the JSON
summary and a figure (the cylinder at the design beside the given mounting), written all at
once or not at all. With `--sensitivities` the summary has a `sensitivities` block (the
derivatives of the optimum with respect to the model parameters, `jboom.design_sensitivities`)
and the folder a bar chart of their elasticities. Bad input gives a message naming the value, a
non-zero exit status, and nothing written.
"""

from __future__ import annotations

import click

from .._errors import JboomError, OptimizationError, ParameterError
from .._io.folders import MANIFEST, check_output_folder, manifest_bytes
from ._common import Command, command_values, configure_jax, fail, result_options, schema_options

#: The units of the summary's values.
UNITS = {
    "a1": "m",
    "a2": "m",
    "objective_value": "N (peak, rms) or m/s (speed)",
    "peak_force": "N",
    "rms_force": "N",
    "peak_power": "W (max |M psi'| = max |F1 L'|: the same for every mounting)",
    "peak_stroke_speed": "m/s",
    "cylinder_length_min": "m",
    "cylinder_length_max": "m",
    "smoothing_bound": "objective's unit (smooth maximum minus the samples' maximum, at most)",
    "torque_weight": "1/m (co-design: J = sqrt(F^2 + (w C_delta)^2))",
    "torque_criterion": "N m (C_delta of the motion)",
    "criterion": "N m (the problem's criterion of the motion)",
    "rms_torque": "N m",
    "objective_force": "N (co-design: the rod-force part F of J)",
    "gain": "relative (co-design: 1 - J / J of the sequential design)",
    "constraints": "value, limit, margin in SI units (m, m/s; bounds in m); multiplier: "
    "d(optimal objective)/d(limit)",
    "sensitivities": "d_objective, d_a1, d_a2: d(optimum)/d(parameter), per parameter unit "
    "(its own units block); elasticity: (theta/y) dy/dtheta",
}


@click.command(cls=Command)
@schema_options("design")
@result_options("design")
def design(config_file, out, overwrite, as_json, no_plots, **options):
    """Design the cylinder's mounts a1 (boom) and a2 (frame) for the optimal motion of the
    problem: minimise the peak or RMS rod force (eq. 3) or the peak stroke speed, within
    bounds on the mounts and limits on the cylinder's length, stroke ratio and speed. With
    --codesign, the motion and the mounts together (peak or RMS rod force)."""
    try:
        values = command_values(config_file, options, "design")
        from .._problems.schema import check_keys, options_for

        check_keys(values, "design")
        design_options = options_for("design", section="design")
        names = [o.name for o in design_options]
        settings = {o.name: o.check(values.get(o.name, o.default)) for o in design_options}
        check_output_folder(out, "design", overwrite)  # before JAX is imported
        configure_jax(quick_compile=True)
        from .._problems.problem import Problem

        problem = Problem({k: v for k, v in values.items() if k not in names})
        from .._io.files import json_bytes, npz_bytes, write_directory
        from .._io.provenance import provenance

        with_sensitivities = settings.pop("sensitivities")
        codesign = settings.pop("codesign")
        if codesign:
            from .._problems.codesign import codesign_mounting

            if settings.pop("stiffness_range") is not None:
                raise ParameterError(
                    "--codesign designs for the problem's stiffness: drop --stiffness-range "
                    "(a robust design is a mounting design for a given motion)."
                )
            if with_sensitivities:
                raise ParameterError(
                    "--sensitivities differentiates a mounting design for a given motion: drop "
                    "--codesign, or drop --sensitivities."
                )
            settings.pop("robust")
            result = codesign_mounting(problem, **settings)
        else:
            from .._problems.mounting import design_mounting

            if settings.pop("torque_weight"):
                raise ParameterError(
                    "--torque-weight weighs the motion's torque term in a co-design: give "
                    "--codesign, or drop it (the mounting alone does not change the torque)."
                )
            result = design_mounting(problem, **settings)
        if not result.converged:
            raise OptimizationError(
                f"the {'co-design' if codesign else 'mounting design'} did not converge "
                f"({result.outer_iterations} outer iterations); relax the limits or widen the "
                "bounds."
            )
        summary = dict(result.summary(), units=UNITS)
        if with_sensitivities:
            from .._problems.design_sensitivity import design_sensitivities

            summary["sensitivities"] = design_sensitivities(result).summary()
        arrays = result.arrays()
        config = {**problem.to_dict(), **{k: v for k, v in settings.items() if v is not None}}
        if with_sensitivities:
            config["sensitivities"] = True
        if codesign:
            config["codesign"] = True
        files = {
            "summary.json": json_bytes(summary),
            "config.json": json_bytes(config),
            "provenance.json": json_bytes(provenance()),
            "arrays.npz": npz_bytes(arrays),
        }
        if not no_plots:
            from .._io.plotting import figure_png, mounting_figure

            what = (
                "co-design of motion and mounting" if codesign else "design for the optimal motion"
            )
            title = (
                f"{result.objective} {what} {problem.alpha_start:g}° → "
                f"{problem.alpha_end:g}° in {problem.duration:g} s"
            )
            files["mounting.png"] = figure_png(mounting_figure(arrays, title))
            if with_sensitivities:
                from .._io.plotting import sensitivity_figure

                chart = sensitivity_figure(
                    summary["sensitivities"], f"sensitivities of the {title}"
                )
                files["sensitivities.png"] = figure_png(chart)
        files[MANIFEST] = manifest_bytes("design", files)
        check_output_folder(out, "design", overwrite)  # still so (nothing else wrote there)
        write_directory(out, files)
    except (JboomError, OSError) as error:
        fail(error)
    summary = dict(summary, output_dir=str(out), files=sorted(files))
    if as_json:
        import json

        click.echo(json.dumps(summary))
    else:
        s = summary
        active = ", ".join(s["active_constraints"]) or "none"
        click.echo(
            f"Mounts a1 = {s['a1']:.4f} m, a2 = {s['a2']:.4f} m: peak rod force "
            f"{s['peak_force']:.0f} N (RMS {s['rms_force']:.0f} N), peak stroke speed "
            f"{s['peak_stroke_speed']:.4f} m/s, length {s['cylinder_length_min']:.4f}.."
            f"{s['cylinder_length_max']:.4f} m (ratio {s['stroke_ratio']:.4f}); active: "
            f"{active}; {s['iterations']} iterations. Results in {out}/"
        )
        if s.get("codesign"):
            click.echo(
                f"Co-design: objective {s['objective_value']:.0f} N against "
                f"{s['sequential']['objective_value']:.0f} N of the sequential design (gain "
                f"{100 * s['gain']:.2f} %); the motion's C_delta {s['torque_criterion']:.0f} N m "
                f"(sequential {s['sequential']['torque_criterion']:.0f} N m)."
            )
