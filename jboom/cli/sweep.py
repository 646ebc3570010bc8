"""The `jboom sweep` and `jboom plot` commands.

`jboom sweep --stiffness 1e5:1e7:64:log [--payload-mass 0,450,900] --out DIR` optimises and
simulates every point of the cartesian product of the given ranges and lists, in chunks, and
resumes an interrupted run in the same folder. `jboom plot DIR` draws the criteria against the
swept parameters.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from .._errors import JboomError
from .._problems.config import FRAME_SOLVERS
from ._common import configure_jax, fail, parse_weights

#: Options of `jboom sweep` that are fixed for the whole sweep (not sweepable).
_FIXED_OPTIONS = (
    ("n_control", int, "Number of B-spline control points."),
    ("degree", int, "B-spline degree."),
    ("max_iterations", int, "Optimiser iteration cap."),
    ("gtol", float, "Convergence tolerance on the Newton decrement."),
)
_RUNNER_OPTIONS = (
    ("chunk_size", int, "Points per chunk (one batched call, one file) [default: 64]."),
    ("steps_per_period", int, "Equal frame steps per natural period [default: 16]."),
    ("min_steps", int, "Minimum frame steps per motion [default: 64]."),
    ("n_save", int, "Save alpha, phi, M at this many times per point (0: none) [default: 0]."),
)


def _sweep_options(function):
    from .._studies.sweep import SWEEPABLE

    for name, kind, help_text in reversed(_RUNNER_OPTIONS + _FIXED_OPTIONS):
        function = click.option("--" + name.replace("_", "-"), name, type=kind, help=help_text)(
            function
        )
    for name in reversed(list(SWEEPABLE)):
        unit = SWEEPABLE[name][0]
        function = click.option(
            "--" + name.replace("_", "-"),
            name,
            type=str,
            help=f"{name.replace('_', ' ')} ({unit}): a value, START:STOP:N[:log] or A,B,...",
        )(function)
    return function


def _value(name: str, text: str):
    """A plain number is a fixed value; anything else (range, list) is parsed as an axis."""
    from .._studies.sweep import SWEEPABLE

    if name in SWEEPABLE and ":" not in text and "," not in text:
        try:
            return float(text)
        except ValueError:
            pass
    return text


@click.command()
@_sweep_options
@click.option(
    "--frame-start",
    type=click.Choice(["zero", "equilibrium"]),
    help="Frame start: phi(0) = phi0 (the paper) or static equilibrium [default: zero].",
)
@click.option(
    "--weight",
    "weights",
    multiple=True,
    metavar="TERM=W",
    help="Weight of a criterion term (repeatable), as for `jboom optimize`: torque (default "
    "1), torque_rate, deflection, residual, peak_rod_force, rms_rod_force.",
)
@click.option("--rate-weight", type=float, help="delta (s) in the torque term [default: 0].")
@click.option(
    "--frame-solver",
    type=click.Choice(FRAME_SOLVERS),
    help="The criterion's frame simulation, as for `jboom optimize`: equal Dopri8 steps, or "
    "the end state by variation of constants (--weight residual alone) [default: dopri8].",
)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False, path_type=Path),
    help="JSON or TOML file of sweep keys (command-line options override it).",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("results/sweep"),
    show_default=True,
    help="Output folder (a killed run resumes in it).",
)
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@click.option("--no-progress", is_flag=True, help="No progress bar on stderr.")
def sweep(config_file, out, as_json, no_progress, weights, **options):
    """Optimise and simulate every point of a parameter grid (batched, chunked, resumable).

    Example: jboom sweep --stiffness 1e5:1e7:64:log --duration 1,3 --out results/stiffness
    """
    try:
        from .._problems.config import load_config_file

        values = load_config_file(config_file) if config_file else {}
        if weights:
            given = values.get("weights", {})  # a bad type is reported by the config's check
            given = {**given, **parse_weights(weights)} if isinstance(given, dict) else given
            values["weights"] = given
        for name, value in options.items():
            if value is not None:
                values[name] = _value(name, value) if isinstance(value, str) else value
        configure_jax()
        from .._studies.sweep import run_sweep, sweep_config_from_mapping

        config = sweep_config_from_mapping(values)
        summary = run_sweep(config, out, progress=not no_progress)
    except (JboomError, OSError) as error:
        fail(error)
    if as_json:
        click.echo(json.dumps(summary))
    else:
        click.echo(
            f"{summary['points']} points, {summary['converged']} converged, "
            f"{summary['all_ok']} with a regular frame and geometry, in "
            f"{summary['seconds']:.1f} s ({summary['chunks_computed']} of "
            f"{summary['chunks']} chunks computed now). Results in {out}/sweep.nc"
        )


#: variables `jboom plot` draws, in panel order
PLOTTED = ("criterion", "peak_rod_force", "phi_deviation_rms", "residual_amplitude")


@click.command()
@click.argument("directory", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    help="PNG file [default: DIRECTORY/sweep.png].",
)
@click.option(
    "--variable",
    "variables",
    multiple=True,
    help=f"Variable to draw (repeatable) [default: {', '.join(PLOTTED)}].",
)
def plot(directory, out, variables):
    """Draw a sweep's criteria against its swept parameters (curves for one parameter,
    heatmaps for two; further parameters give one curve per value)."""
    try:
        from .._io.dataset import load_sweep
        from .._io.plotting import figure_png
        from .._io.sweep_plot import sweep_figure

        dataset = load_sweep(directory)
        figure = sweep_figure(dataset, variables or PLOTTED)
        target = out or directory / "sweep.png"
        from .._io.files import write_atomic

        write_atomic(target, figure_png(figure))
    except (JboomError, OSError) as error:
        fail(error)
    click.echo(f"wrote {target}")
