"""The `jboom` command line.

`jboom optimize` optimises the boom's luffing motion (default: the paper's case, 45 deg -> 85 deg
in 1 s, RMS torque criterion) and writes arrays, configuration, provenance and figures to the
output folder. Errors in the input give a message naming the value and a non-zero exit status,
and nothing is written.
"""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path

import click

from ._config import FRAME_SOLVERS
from ._errors import JboomError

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


def _quick_compile_flags() -> list[str]:
    """XLA flags for programs that run once: the CPU backend's LLVM optimisation level 0, and
    (on jaxlib 0.10, where it was measured) XLA's classic loop emitters instead of its newer
    fusion emitters, which compile several times slower. An unknown flag aborts XLA, so the
    second is set only for the jaxlib versions known to have it."""
    from importlib.metadata import PackageNotFoundError, version

    flags = ["--xla_backend_optimization_level=0"]
    try:
        jaxlib = tuple(int(part) for part in version("jaxlib").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return flags
    if jaxlib == (0, 10):
        flags.append("--xla_cpu_use_fusion_emitters=false")
    return flags


def _configure_jax(quick_compile: bool = False) -> None:
    """Configure JAX for the command line, before jboom's modules import it.

    - float64 everywhere (the library itself never changes JAX's global configuration);
    - JAX's persistent compilation cache in `~/.cache/jboom/jax` (or `JBOOM_CACHE_DIR`), so a
      second run of the same command skips XLA compilation; `JBOOM_NO_CACHE=1` turns it off.
      Compiled programs that hold host callbacks cannot be cached, and equinox's runtime
      checks are host callbacks unless `EQX_ON_ERROR=nan`: the CLI sets that (unless the
      environment already chooses), which turns a failed internal check into NaNs, and every
      result is checked for finiteness and solver success before it is written.
    - `quick_compile` (`jboom optimize`): XLA flags that trade run time for compile time
      (`_quick_compile_flags`), unless JAX was imported before this call (e.g. by a test) or
      `XLA_FLAGS` already sets them. Such a command runs each of its programs once, in
      milliseconds, after seconds of compilation. Measured on this project's 2-core CPU (jax
      0.10.2): the optimiser compiles in 0.34 s instead of 1.44 s and the simulation in 0.59 s
      instead of 1.99 s, their runs take 0.47 ms and 5.2 ms instead of 0.50 ms and 4.8 ms, and
      the results agree to round-off (6e-16 relative in the RMS torque). `jboom sweep`, whose
      programs run long, keeps XLA's defaults.
    """
    if os.environ.get("JBOOM_NO_CACHE", "") in ("", "0"):
        os.environ.setdefault("EQX_ON_ERROR", "nan")
    flags = os.environ.get("XLA_FLAGS", "")
    if quick_compile and "jax" not in sys.modules:
        extra = [f for f in _quick_compile_flags() if f.split("=")[0] not in flags]
        os.environ["XLA_FLAGS"] = " ".join([flags, *extra]).strip()
    import jax

    jax.config.update("jax_enable_x64", True)
    if os.environ.get("JBOOM_NO_CACHE", "") in ("", "0"):
        cache = os.environ.get("JBOOM_CACHE_DIR") or str(Path.home() / ".cache" / "jboom" / "jax")
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


def _parse_weights(values) -> dict:
    """`("deflection=1", "residual=10")` -> `{"deflection": 1.0, "residual": 10.0}`."""
    weights = {}
    for item in values:
        name, sep, number = item.partition("=")
        try:
            weights[name.strip()] = float(number)
        except ValueError:
            sep = ""
        if not sep:
            raise click.BadParameter(f"expected TERM=WEIGHT (e.g. residual=10), got {item!r}.")
    return weights


def _fail(error: Exception) -> None:
    click.echo(f"Error: {error}", err=True)
    sys.exit(1)


@click.group(context_settings={"help_option_names": ["-h", "--help"], "show_default": True})
@click.version_option(package_name="jboom")
def main() -> None:
    """jboom: optimal luffing motion of a crane boom on an elastic base."""


def _model_options(function):
    from ._config import OptimizeConfig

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
    callback=lambda ctx, param, value: _parse_weights(value),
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
        from ._config import OptimizeConfig, load_config_file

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
        _configure_jax(quick_compile=True)
        config = OptimizeConfig.from_mapping(values)
        from ._io import json_bytes, npz_bytes, write_directory
        from ._provenance import provenance
        from ._runs import run_optimize

        if not no_plots:  # ready matplotlib while XLA compiles (it releases the GIL)
            from ._plotting import warm_up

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
            from ._plotting import figure_png, overview_figure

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
        _fail(error)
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


from ._sweep_cli import plot, sweep  # noqa: E402

main.add_command(sweep)
main.add_command(plot)


if __name__ == "__main__":  # pragma: no cover
    main()
