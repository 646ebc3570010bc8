"""The `jboom` command line.

`jboom optimize` optimizes the boom's luffing motion (default: the paper's case, 45 deg -> 85 deg
in 1 s, RMS torque criterion) and writes arrays, configuration, provenance and figures to the
output folder. Errors in the input give a message naming the value and a non-zero exit status,
and nothing is written. The output folder is checked before anything is computed
(`jboom._io.folders`): a folder holding anything but a `jboom optimize` result is refused
unless `--overwrite` is given. `jboom sweep` and `jboom plot` are in `sweep.py`, `jboom validate`
in `validate.py`.
"""

from __future__ import annotations

import threading

import click

from .._errors import JboomError
from .._io.folders import MANIFEST, check_output_folder, manifest_bytes
from ._common import (
    Command,
    command_values,
    configure_jax,
    fail,
    result_options,
    schema_options,
)
from .design import design
from .sweep import plot, sweep
from .validate import validate


@click.group(context_settings={"help_option_names": ["-h", "--help"], "show_default": True})
@click.version_option(package_name="jboom")
def main() -> None:
    """jboom: optimal luffing motion of a crane boom on an elastic base."""


@main.command(cls=Command)
@schema_options("optimize")
@result_options("optimize")
def optimize(config_file, out, overwrite, as_json, no_plots, **options):
    """Optimize the boom's motion for the minimum RMS drive torque (paper eq. 5), or for the
    torque-rate criterion (--rate-weight) or a weighted sum of terms (--weight); with
    --mode cylinder, the cylinder's command psi(t) for a rest-to-rest move."""
    try:
        values = command_values(config_file, options, "optimize")
        check_output_folder(out, "optimize", overwrite)  # before JAX is imported
        # Before any JAX array exists: the problem's checks build some
        configure_jax(quick_compile=True)
        from .._problems.problem import Problem

        config = Problem(values)
        from .._io.files import json_bytes, npz_bytes, write_directory
        from .._io.provenance import provenance
        from .._studies.optimize_run import optimize as run_optimize

        if not no_plots:  # ready matplotlib while XLA compiles (it releases the GIL)
            from .._io.plotting import warm_up

            plots_ready = threading.Thread(target=warm_up, daemon=True)
            plots_ready.start()
        run = run_optimize(config)
        arrays = run.arrays()
        files = {
            "summary.json": json_bytes(run.summary),
            "config.json": json_bytes(config.to_dict()),
            "provenance.json": json_bytes(provenance()),
            "arrays.npz": npz_bytes(arrays),
        }
        if not no_plots:
            from .._io.plotting import figure_png, overview_figure

            plots_ready.join()
            name = run.summary["criterion_name"].replace("_", " ")
            title = (
                f"{name} optimum: {config.alpha_start:g}° → {config.alpha_end:g}° in "
                f"{config.duration:g} s, c = {config.stiffness:g} N/m"
            )
            if config.mode == "cylinder":
                title += "\ncylinder mode: the command is ψ(t), frame at rest at both ends"
            files["overview.png"] = figure_png(overview_figure(arrays, title))
        files[MANIFEST] = manifest_bytes("optimize", files)
        check_output_folder(out, "optimize", overwrite)  # still so (nothing else wrote there)
        write_directory(out, files)
    except (JboomError, OSError) as error:
        fail(error)
    summary = dict(run.summary, output_dir=str(out), files=sorted(files))
    if as_json:
        import json

        click.echo(json.dumps(summary))
    else:
        s = summary
        click.echo(
            f"RMS torque {s['rms_torque']:.2f} N m (peak {s['peak_torque']:.0f} N m, RMS rate "
            f"{s['rms_torque_rate']:.0f} N m/s), criterion {s['criterion']:.2f} N m, converged "
            f"in {s['iterations']} iterations; frame angle {s['phi_min']:.3f}..{s['phi_max']:.3f}"
            f" deg, residual vibration {s['residual_amplitude']:.4f} deg. Results in {out}/"
        )
        if "discretisation_error" in s:
            curves = max(s["trajectory_errors"].values())
            note = (
                ""
                if s["trajectories_within_tolerance"]
                else f" (above curve_rtol {s['curve_rtol']:g})"
            )
            click.echo(
                f"{s['n_control']} control points ({s['n_control_choice']}, checked with "
                f"{s['check_n_control']}): estimated relative errors: criterion "
                f"{s['discretisation_error']:.1e}, curves {curves:.1e}{note}, simulation "
                f"{s['simulation_error']:.1e} (docs/accuracy.md)."
            )


main.add_command(sweep)
main.add_command(plot)
main.add_command(validate)
main.add_command(design)


if __name__ == "__main__":  # pragma: no cover
    main()
