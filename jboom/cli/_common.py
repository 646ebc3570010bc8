"""What every `jboom` command shares: its options generated from the schema
(`schema_options`) and their values merged with a `--config` file (`command_values`), the
output folder's options (`output_options`), JAX's configuration for the command line, the
`--weight TERM=W` parser, and the error exit."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click

from .._problems.schema import OPTIONS, Option, load_config_file, merge_values, options_for

#: How `jboom sweep` reads a value of an option that may be swept.
AXIS_HELP = "A value, or an axis START:STOP:N[:log] or A,B,..."
#: How `jboom sweep` reads an option that splits the grid into groups.
GROUP_HELP = "A value, or a list A,B,... (or a range, for integers): one compiled group each."
GROUP_HELP_BOOL = (
    "Alone it is true; a list false,true gives one compiled group each (a config file: "
    "[false, true])."
)
#: The prefix of the `jboom sweep` flag that sets a boolean group option false (`--no-monotone`).
NO = "no_"


def quick_compile_flags() -> list[str]:
    """XLA flags for programs that run once: the CPU backend's LLVM optimization level 0, and
    (on jaxlib 0.10) XLA's classic loop emitters instead of its newer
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


def configure_jax(quick_compile: bool = False) -> None:
    """Configure JAX for the command line, before jboom's modules import it.

    - float64 everywhere (the library itself never changes JAX's global configuration);
    - JAX's persistent compilation cache in `~/.cache/jboom/jax` (or `JBOOM_CACHE_DIR`), so a
      second run of the same command skips XLA compilation; `JBOOM_NO_CACHE=1` turns it off.
      Compiled programs that hold host callbacks cannot be cached, and equinox's runtime
      checks are host callbacks unless `EQX_ON_ERROR=nan`: the CLI sets that (unless the
      environment already chooses), which turns a failed internal check into NaNs, and every
      result is checked for finiteness and solver success before it is written.
    - `quick_compile` (`jboom optimize`): XLA flags that trade run time for compile time
      (`quick_compile_flags`), unless JAX was imported before this call (e.g. by a test) or
      `XLA_FLAGS` already sets them. Such a command runs each of its programs once, in
      milliseconds, after seconds of compilation; the results agree with XLA's defaults to
      round-off (`experiments/benchmark_optimize.py` times the cold command). `jboom sweep`, whose
      programs run long, keeps XLA's defaults.
    """
    if os.environ.get("JBOOM_NO_CACHE", "") in ("", "0"):
        os.environ.setdefault("EQX_ON_ERROR", "nan")
    flags = os.environ.get("XLA_FLAGS", "")
    if quick_compile and "jax" not in sys.modules:
        extra = [f for f in quick_compile_flags() if f.split("=")[0] not in flags]
        os.environ["XLA_FLAGS"] = " ".join([flags, *extra]).strip()
    import jax

    jax.config.update("jax_enable_x64", True)
    if os.environ.get("JBOOM_NO_CACHE", "") in ("", "0"):
        cache = os.environ.get("JBOOM_CACHE_DIR") or str(Path.home() / ".cache" / "jboom" / "jax")
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


def parse_weights(values, axes: bool = False) -> dict:
    """`("deflection=1", "residual=10")` -> `{"deflection": 1.0, "residual": 10.0}`; a term
    given twice is an error naming it. With `axes` (`jboom sweep`), a weight that is not one
    number stays text: a range or list, `residual=0,1,10`."""
    weights, given = {}, {}
    for item in values:
        name, sep, number = item.partition("=")
        name = name.strip()
        try:
            weight = float(number)
        except ValueError:
            weight = number.strip()
            if not (axes and weight):
                sep = ""
        if not sep:
            raise click.BadParameter(f"expected TERM=WEIGHT (e.g. residual=10), got {item!r}.")
        if name in weights:
            raise click.BadParameter(
                f"the weight of {name!r} is given twice ({given[name]} and {item}); give it once."
            )
        weights[name], given[name] = weight, item
    return weights


def output_options(default: Path, help_text: str):
    """A decorator adding `--out DIR` (default `default`, described by `help_text`) and
    `--overwrite` (`jboom._io.folders.check_output_folder`)."""

    def decorate(function):
        function = click.option(
            "--overwrite",
            is_flag=True,
            help="Replace an --out folder that holds anything but this command's result "
            "(a user's files, the other command's result). A folder in use by a running "
            "sweep is refused even then.",
        )(function)
        return click.option(
            "--out",
            type=click.Path(file_okay=False, path_type=Path),
            default=default,
            show_default=True,
            help=help_text,
        )(function)

    return decorate


def result_options(command: str):
    """A decorator adding the options of a command that writes one result folder: `--config`,
    `--out DIR` (default `results/COMMAND`) with `--overwrite`, `--json` and `--no-plots`."""

    def decorate(function):
        function = click.option("--no-plots", is_flag=True, help="Do not draw figures.")(function)
        function = click.option(
            "--json", "as_json", is_flag=True, help="Print a JSON summary on stdout."
        )(function)
        function = output_options(
            Path("results") / command,
            "Output folder, replaced as a whole when the run succeeds: it must be missing, "
            f"empty, or hold a jboom {command} result and nothing else (else refused before "
            "anything is computed; see --overwrite).",
        )(function)
        return click.option(
            "--config",
            "config_file",
            type=click.Path(dir_okay=False, path_type=Path),
            help="JSON or TOML file of option keys (docs/problem.md); command-line options "
            "override it key by key, --weight term by term.",
        )(function)

    return decorate


class Command(click.Command):
    """A click command that refuses an option given twice (click would keep the last value
    silently); repeatable options (`--weight`) check their own repeats."""

    def parse_args(self, ctx, args):
        options = [p for p in self.params if isinstance(p, click.Option) and not p.multiple]
        flags = {}  # an option's name (--no-NAME of jboom sweep: NAME's) -> its flags
        for param in options:
            flags.setdefault(_option_name(param.name), []).extend(
                (*param.opts, *param.secondary_opts)
            )
        seen = {}
        for i, arg in enumerate(args):
            if arg == "--":
                break
            flag = arg.split("=", 1)[0]
            for param in options:
                if flag in (*param.opts, *param.secondary_opts):
                    takes_value = not param.is_flag and "=" not in arg and i + 1 < len(args)
                    takes_value = takes_value and not args[i + 1].startswith("--")
                    given = f"{arg} {args[i + 1]}" if takes_value else arg
                    name = _option_name(param.name)
                    if name in seen:
                        raise click.UsageError(
                            f"option {'/'.join(flags[name])} is given twice ({seen[name]}, "
                            f"then {given}); give it once.",
                            ctx,
                        )
                    seen[name] = given
        return super().parse_args(ctx, args)


def _option_name(name: str) -> str:
    """The schema option of a click parameter's name: `NAME` for `jboom sweep`'s `no_NAME`."""
    return name[len(NO) :] if name.startswith(NO) and name not in OPTIONS else name


def fail(error: Exception) -> None:
    click.echo(f"Error: {error}", err=True)
    sys.exit(1)


def _help(option: Option, command: str) -> str:
    """The help text: the schema's, the unit and range, and the default (shown here: the
    click default is `None`, so that an option not given leaves a file's key alone)."""
    detail = [part for part in (option.unit, option.range_text()) if part and part != "any"]
    if option.kind in (bool, dict) or option.choices:
        detail = [option.unit] if option.unit else []
    text = option.help + (f" ({'; '.join(detail)})" if detail else "") + "."
    if command == "sweep" and option.sweep == "axis":
        text += f" {AXIS_HELP}" + (" for each TERM." if option.kind is dict else "")
    if command == "sweep" and option.sweep == "group":
        text += " " + (GROUP_HELP_BOOL if option.kind is bool else GROUP_HELP)
    if command == "sweep" and option.sweep == "no":
        text += " jboom sweep: the default only (the batched solver does not run it yet)."
    default = option.default_note(command)
    return f"{text}  [default: {default}]" if default else text


def _sweep_boolean(option: Option, help_text: str):
    """`jboom sweep`'s options of a boolean group option: `--NAME` (true), `--NAME false,true`
    (a list: one group each) and `--no-NAME` (false), read by `command_values`."""
    flag = option.flag[2:]
    given = click.option(
        option.flag,
        option.name,
        is_flag=False,
        flag_value="true",
        default=None,
        metavar="[LIST]",
        help=help_text,
    )
    negated = click.option(
        f"--no-{flag}", NO + option.name, is_flag=True, default=None, help=f"{option.name} false."
    )
    return lambda function: given(negated(function))


def _click_option(option: Option, command: str):
    help_text = _help(option, command)
    if option.kind is bool and command == "sweep" and option.sweep == "group":
        return _sweep_boolean(option, help_text)
    if option.kind is bool:
        flag = option.flag[2:]
        return click.option(f"--{flag}/--no-{flag}", option.name, default=None, help=help_text)
    if option.kind is dict:
        return click.option(
            option.flag,
            option.name,
            multiple=True,
            metavar="TERM=W",
            callback=lambda ctx, param, value: parse_weights(value, command == "sweep"),
            help=help_text,
        )
    if option.kind is tuple:
        return click.option(
            option.flag,
            option.name,
            type=float,
            nargs=2,
            default=None,
            metavar="LO HI",
            help=help_text,
        )
    if command == "sweep" and option.sweep in ("axis", "group"):
        kind = str  # a value, a range or a list: read by the sweep's axes
    elif option.choices:
        kind = click.Choice(option.choices)
    else:
        kind = option.kind
    return click.option(option.flag, option.name, type=kind, default=None, help=help_text)


def schema_options(command: str):
    """A decorator adding the click options of every schema entry that `command` takes."""

    def decorate(function):
        for option in reversed(options_for(command)):
            function = _click_option(option, command)(function)
        return function

    return decorate


def _number_or_text(text: str, option: Option):
    """A plain number is a fixed value (an integer for an integer option); anything else (a
    range, a list, a name of a choice) stays text."""
    if option.choices or ":" in text or "," in text:
        return text
    try:
        number = float(text)
    except ValueError:
        return text
    return int(number) if option.kind is int and number.is_integer() else number


def _boolean_or_list(text: str, option: Option):
    """`true`/`false` (any case) as a boolean; a list (`false,true`) stays text (an axis)."""
    if "," in text:
        return text
    words = {"true": True, "false": False}
    if text.strip().lower() not in words:
        raise click.BadParameter(
            f"expected true, false or a list false,true, got {text!r}.",
            param_hint=f"'{option.flag}'",
        )
    return words[text.strip().lower()]


def command_values(config_file: Path | None, options: dict, command: str) -> dict:
    """The values of a command: the `--config` file's keys, overridden by the options given
    on the command line key by key (`weights` term by term: `merge_values`)."""
    given = {}
    for name, value in options.items():
        if value is None or (name == "weights" and not value):
            continue  # not given
        if _option_name(name) != name:  # --no-NAME of jboom sweep (the parser refuses both)
            given[_option_name(name)] = False
            continue
        option = OPTIONS[name]
        if command == "sweep" and isinstance(value, str) and option.kind is bool:
            value = _boolean_or_list(value, option)
        elif command == "sweep" and isinstance(value, str) and option.sweep in ("axis", "group"):
            value = _number_or_text(value, option)
        given[name] = value
    values = load_config_file(config_file) if config_file else {}
    return merge_values(values, given)
