"""The `jboom` command line.

`jboom optimize` optimises the boom's luffing motion (default: the paper's case, 45 deg -> 85 deg
in 1 s, RMS torque criterion) and writes arrays, configuration, provenance and figures to the
output folder. Errors in the input give a message naming the value and a non-zero exit status,
and nothing is written.
"""

from __future__ import annotations

import threading
from pathlib import Path

import click

from .._errors import JboomError
from .._problems.config import FRAME_SOLVERS
from ._common import configure_jax, fail, parse_weights
from .sweep import plot, sweep

#: Options of `jboom optimize` that map onto `OptimizeConfig` fields, with their help.
_MODEL_OPTIONS = (
    ("duration", float, "Duration T of the motion, s."),
    ("alpha_start", float, "Start boom angle, degrees."),
    ("alpha_end", float, "End boom angle, degrees."),
    ("boom_mass", float, "Boom mass m1, kg."),
    ("frame_mass", float, "Frame mass m2, kg."),
    ("payload_mass", float, "Payload m at the boom tip, kg."),
    ("boom_length", float, "Boom length l1, m."),
    ("frame_length", float, "Frame length l2, m."),
    ("gravity", float, "Gravity g, m/s^2."),
    ("stiffness", float, "Base stiffness c, N/m."),
    ("frame_rest_angle", float, "Frame rest angle phi0, degrees."),
    ("boom_inertia", float, "Boom inertia J1, kg m^2 [default: m1 l1^2/3]."),
    ("frame_inertia", float, "Frame inertia J2, kg m^2 [default: m2 l2^2/3]."),
    ("frame_gravity_arm", float, "Arm of the frame's weight in (2b), m [default: l2]."),
    ("boom_mount", float, "Cylinder mount on the boom a1, m."),
    ("frame_mount", float, "Cylinder mount on the frame a2, m."),
    ("n_control", int, "Number of B-spline control points."),
    ("degree", int, "B-spline degree (>= 4 keeps the torque rate continuous)."),
    (
        "rate_weight",
        float,
        "delta (s) of the torque-rate criterion sqrt(mean(M^2 + delta^2 M'^2)).",
    ),
    ("max_iterations", int, "Optimiser iteration cap."),
    (
        "gtol",
        float,
        "Convergence tolerance on the Newton decrement [default: 1e-8; 1e-6 with simulated terms].",
    ),
    ("n_save", int, "Number of saved time points."),
    ("max_speed", float, "Bound on the boom's speed |alpha'|, deg/s (boom mode)."),
    ("max_torque", float, "Bound on the drive torque |M|, N m (boom mode)."),
    ("max_rod_force", float, "Bound on the cylinder's rod force |F1|, N (boom mode)."),
)


#: Defaults that differ in cylinder mode: the frame starts in equilibrium, and the spline's
#: resolution follows the frame's frequency (`jboom.optimise_cylinder_motion`).
_CYLINDER_DEFAULTS = {"frame_start": "equilibrium", "n_control": None}


@click.group(context_settings={"help_option_names": ["-h", "--help"], "show_default": True})
@click.version_option(package_name="jboom")
def main() -> None:
    """jboom: optimal luffing motion of a crane boom on an elastic base."""


def _model_options(function):
    from .._problems.config import OptimizeConfig

    defaults = OptimizeConfig.__dataclass_fields__
    for name, kind, help_text in reversed(_MODEL_OPTIONS):
        default = defaults[name].default
        function = click.option(
            "--" + name.replace("_", "-"),
            name,
            type=kind,
            default=default,
            show_default=default is not None,
            help=help_text,
        )(function)
    return function


@main.command()
@_model_options
@click.option(
    "--frame-start",
    type=click.Choice(["zero", "equilibrium"]),
    default="zero",
    help="Frame start: phi(0) = phi0 (the paper) or static equilibrium under the load.",
)
@click.option(
    "--mode",
    type=click.Choice(["boom", "cylinder"]),
    default="boom",
    help="What the trajectory commands: the boom angle alpha(t) (the paper) or the cylinder's "
    "relative angle psi(t) (a rest-to-rest move ending with the frame at rest in equilibrium; "
    "the frame starts in equilibrium; docs/cylinder-mode.md).",
)
@click.option(
    "--ends",
    type=click.Choice(["rest", "smooth"]),
    default="rest",
    help="End conditions: rest (a = a0/aT, a' = 0) or smooth (also a'' = 0: no torque jump).",
)
@click.option(
    "--zero-residual/--no-zero-residual",
    default=False,
    help="End the move with the frame at rest in its equilibrium (no residual vibration), "
    "exactly up to a reported violation (boom mode; docs/constraints.md).",
)
@click.option(
    "--constraint-method",
    type=click.Choice(["auto", "augmented_lagrangian", "sqp"]),
    default="auto",
    help="How constraints are solved: auto (SQP for --zero-residual alone with a "
    "simulation-free criterion, else the augmented Lagrangian), augmented_lagrangian or sqp "
    "(docs/constraints.md).",
)
@click.option(
    "--frame-solver",
    type=click.Choice(FRAME_SOLVERS),
    default="dopri8",
    help="The criterion's frame simulation: equal Dopri8 steps (diffrax), or the end state by "
    "variation of constants (duhamel: boom mode, --weight residual as the only simulated "
    "term; faster to compile and run; docs/criteria.md).",
)
@click.option(
    "--monotone/--no-monotone",
    default=False,
    help="No reverse motion: monotone spline control points, so alpha never passes its ends.",
)
@click.option(
    "--weight",
    "weights",
    multiple=True,
    metavar="TERM=W",
    callback=lambda ctx, param, value: parse_weights(value),
    help="Weight of a criterion term (repeatable): torque (default 1), torque_rate, "
    "deflection, residual, peak_rod_force, rms_rod_force. Each term is normalised (docs/criteria.md).",
)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False, path_type=Path),
    help="JSON or TOML file of configuration keys (command-line options override it).",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("results/optimize"),
    help="Output folder (replaced as a whole when the run succeeds).",
)
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@click.option("--no-plots", is_flag=True, help="Do not draw figures.")
@click.pass_context
def optimize(ctx, config_file, out, as_json, no_plots, **options):
    """Optimise the boom's motion for the minimum RMS drive torque (paper eq. 5), or for the
    torque-rate criterion (--rate-weight) or a weighted sum of terms (--weight); with
    --mode cylinder, the cylinder's command psi(t) for a rest-to-rest move."""
    from click.core import ParameterSource

    try:
        from .._problems.config import OptimizeConfig, load_config_file

        values = load_config_file(config_file) if config_file else {}
        given = set(values)
        for name, value in options.items():
            if name not in values or ctx.get_parameter_source(name) != ParameterSource.DEFAULT:
                values[name] = value
                if ctx.get_parameter_source(name) != ParameterSource.DEFAULT:
                    given.add(name)
        if values.get("mode") == "cylinder":
            # Cylinder mode's own defaults, for what the user did not give.
            values.update({k: v for k, v in _CYLINDER_DEFAULTS.items() if k not in given})
        # Before any JAX array exists: the configuration's checks build some
        configure_jax(quick_compile=True)
        config = OptimizeConfig.from_mapping(values)
        from .._io.files import json_bytes, npz_bytes, write_directory
        from .._io.provenance import provenance
        from .._studies.optimize_run import run_optimize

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


main.add_command(sweep)
main.add_command(plot)


if __name__ == "__main__":  # pragma: no cover
    main()
