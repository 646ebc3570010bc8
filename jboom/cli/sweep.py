"""The `jboom sweep` and `jboom plot` commands.

`jboom sweep --stiffness 1e5:1e7:64:log [--payload-mass 0,450,900] --out DIR` optimizes and
simulates every point of the cartesian product of the given ranges and lists, in chunks, and
resumes an interrupted run in the same folder. Its options are `jboom optimize`'s (the
schema's), plus the runner's. `jboom plot DIR` draws the criteria against the
swept parameters.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .._errors import JboomError
from .._io.folders import check_output_folder
from .._studies.processes import detect_launch, join
from ._common import (
    Command,
    command_values,
    configure_jax,
    fail,
    output_options,
    schema_options,
)

#: the exit status of `jboom sweep --strict` when a point failed
STRICT_EXIT = 3


def failure_text(summary: dict) -> str:
    """The failed points of a sweep's summary in words, e.g. `"1 singular_geometry"`."""
    return ", ".join(f"{n} {name}" for name, n in summary["failures"].items())


@click.command(cls=Command)
@schema_options("sweep")
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False, path_type=Path),
    help="JSON or TOML file of option keys (docs/problem.md; a text or list value of a "
    "swept option is an axis); command-line options override it key by key, --weight term "
    "by term.",
)
@output_options(
    Path("results/sweep"),
    "Output folder: missing, empty, or a sweep's (the same sweep resumes in it; another "
    "sweep's, or any other folder, is refused before anything is computed: see "
    "--overwrite). Locked while the sweep runs.",
)
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@click.option("--no-progress", is_flag=True, help="No progress bar on stderr.")
@click.option(
    "--strict",
    is_flag=True,
    help=f"Exit with status {STRICT_EXIT} if any point failed (its status is not ok); the "
    "results are written either way.",
)
def sweep(config_file, out, overwrite, as_json, no_progress, strict, **options):
    """Optimize and simulate every point of a parameter grid (batched, chunked, resumable).

    Each point gets a status (ok, max_iterations, stalled, diverged, singular_geometry,
    frame_failed); the summary counts the failed points by status, and their values that are
    not meaningful are NaN in the dataset.

    Example: jboom sweep --stiffness 1e5:1e7:64:log --duration 1,3 --out results/stiffness

    Numeric options (the model, the manoeuvre, --rate-weight, each --weight TERM=) vary
    between the lanes of one compiled program; --n-control, --degree, --ends, --mode,
    --frame-start, --constraint-method, --monotone and --zero-residual take lists too (e.g.
    --ends rest,smooth, --mode boom,cylinder, --monotone false,true), each combination of
    their values a group with its own compiled program. A grid of more than 1e6 points or beyond the
    machine's memory is refused unless --force.

    \b
    The --out folder:
    - missing or empty: the sweep starts there;
    - the same sweep (same configuration hash in its sweep.json): it resumes, computing only
      the chunks not on disk; a damaged or foreign chunk file is moved to chunks/damaged/
      and computed again;
    - another sweep, a jboom optimize result, or anyone's other files: refused, nothing is
      computed or written; --overwrite removes what it holds and starts afresh;
    - in use by a running sweep (its lock, .jboom-lock): refused, --overwrite or not; a lock
      left by a dead process is taken over.
    Temporary files left by a killed run are removed at the next run.

    \b
    Across machines (docs/sweeps.md): run the same command in every process, e.g.
      srun jboom sweep ... --out /shared/results/big
      mpirun -n 4 jboom sweep ... --coordinator HOST0:PORT --out /shared/results/big
    or start each with --num-processes N --process-id I --coordinator HOST0:PORT. The
    processes (jax.distributed) share out the chunks not on disk into the one --out folder;
    process 0 assembles the dataset. A rerun with any number of processes resumes.
    """
    try:
        values = command_values(config_file, options, "sweep")
        launch = detect_launch(values)
        if not launch.several:  # across processes, process 0 checks it and tells the others
            check_output_folder(out, "sweep", overwrite)  # before JAX is imported
        configure_jax()
        join(launch)
        from .._studies.sweep import SweepConfig, run_sweep

        config = SweepConfig.from_mapping(values)
        summary = run_sweep(
            config, out, progress=not no_progress and launch.process_id == 0, overwrite=overwrite
        )
    except (JboomError, OSError) as error:
        fail(error)
    if launch.process_id != 0:
        click.echo(
            json.dumps(summary)
            if as_json
            else f"process {launch.process_id} of {launch.num_processes}: computed "
            f"{summary['chunks_computed']} of {summary['chunks']} chunks "
            f"({summary['points_computed']} points) in {summary['seconds']:.1f} s; process 0 "
            f"assembles {out}/sweep.nc"
        )
        return
    failed = failure_text(summary)
    if as_json:
        click.echo(json.dumps(summary))
    else:
        click.echo(
            f"{summary['points']} points: {summary['ok']} ok, {summary['failed']} failed"
            f"{f' ({failed})' if failed else ''}; in {summary['seconds']:.1f} s "
            f"({summary['chunks_computed']} of {summary['chunks']} chunks computed now). "
            f"Results in {out}/sweep.nc"
        )
    if failed:
        click.echo(
            f"Warning: {summary['failed']} of {summary['points']} points failed ({failed}); "
            "their values that are not meaningful are NaN, and the dataset's status variable "
            "says which points (docs/sweeps.md).",
            err=True,
        )
        if strict:
            sys.exit(STRICT_EXIT)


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
    """Draw a sweep's criteria against its swept parameters (curves for one numeric
    parameter, heatmaps for two; a categorical parameter such as --ends or --n-control, or a
    further numeric one, gives one curve or panel per value)."""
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
