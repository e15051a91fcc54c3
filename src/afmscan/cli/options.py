"""Option types and option groups shared by the commands (one place for each rule).

Values with units (``5um``, ``1Hz``, ``40us``, ``512x512``) are parsed here into SI floats
or pixel counts; the library checks ranges and raises :class:`~afmscan._shared.errors.InputError`.
"""

from __future__ import annotations

import click
from .._shared.errors import InputError
from .._shared.fileio import protect_input
from ..control import MPCConfig
from ..plan.adaptive import adaptive_config as _config
from ..sim.instrument import load_instrument
from ..sim.reference_feed import ReferenceFeed
from ..stage.npxy100a import load_stage as _load
from .. import units

__all__ = ["PATTERN_CHOICES", "length", "time", "frequency", "shape", "model_option", "load_stage", "number_list",
           "input_path", "output_path", "protect_inputs",
           "mpc_options", "mpc_config", "feed_options", "feed_config", "plan_options", "adaptive_options",
           "adaptive_config", "force_option", "json_option", "config_option"]


def _unit_callback(parser_name):
    """A click callback that parses a value with units (``afmscan.units.<parser_name>``)."""
    def callback(ctx, param, value):
        try:
            return None if value is None else getattr(units, parser_name)(value)
        except ValueError as exc:
            raise click.BadParameter(str(exc)) from None
    return callback


#: Every pattern name, spelled here so that ``--help`` needs no import of the planner (a test
#: checks it equals :data:`afmscan.plan.planner.PATTERNS`).
PATTERN_CHOICES = ("random", "mupath", "lines", "raster", "adaptive", "spiral", "square-spiral", "lissajous", "rosette",
                   "cycloid", "zigzag", "rotated-lines")

length = _unit_callback("parse_length")
time = _unit_callback("parse_time")
frequency = _unit_callback("parse_frequency")
shape = _unit_callback("parse_shape")


def number_list(text, kind, name):
    """``"1,2,3"`` -> ``[kind(1), kind(2), kind(3)]``; ``kind=str`` keeps the words; None -> None.

    An empty list (``''``) or an empty item (``1,,2``) is refused, never taken for the default.
    """
    if text is None:
        return None
    items = [t.strip() for t in str(text).split(",")]
    if not any(items):
        raise InputError(f"{name} is empty: give a comma-separated list, or leave the option out for the default")
    if "" in items:
        raise InputError(f"{name} {text!r} has an empty item: give a comma-separated list without empty entries")
    if kind is str:
        return items
    try:
        return [kind(t) for t in items]
    except ValueError:
        raise InputError(f"{name} must be a comma-separated list of numbers, got {text!r}") from None


class _OutputPath(click.Path):
    """A path something is written to: never empty (an unset ``$OUT`` is not the current folder)."""

    def convert(self, value, param, ctx):
        if isinstance(value, (str, bytes)) and not value:
            self.fail("an empty path is not a file or folder name", param, ctx)
        return super().convert(value, param, ctx)


class _InputPath(click.Path):
    """A path the run reads: noted so that no output of the run replaces it (``_shared.fileio``)."""

    def convert(self, value, param, ctx):
        if isinstance(value, (str, bytes)) and not value:
            self.fail("an empty path is not a file name", param, ctx)
        rv = super().convert(value, param, ctx)
        protect_input(rv)
        return rv


def output_path(**kw):
    """The type of an option naming an output (file or folder; ``click.Path`` keywords)."""
    return _OutputPath(**kw)


def input_path(**kw):
    """The type of an option or argument naming an input (``click.Path`` keywords)."""
    return _InputPath(**kw)


def protect_inputs(paths):
    """Note ``paths`` (inputs given other than by :func:`input_path`, e.g. split lists) as inputs."""
    for p in paths or ():
        protect_input(p)
    return paths


model_option = click.option(
    "--model", "model_path", type=input_path(dir_okay=False), default=None,
    help="Stage model .npz (from 'afmscan model --save' or 'afmscan identify'); default: the built-in NPXY100A.")

force_option = click.option("--force", is_flag=True,
                            help="Overwrite existing output files (never an input; docs/errors.md).")

json_option = click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")


def load_stage(model_path):
    """The stage model of ``--model`` (or the built-in NPXY100A)."""
    return _load(model_path)


def mpc_options(f):
    """``--tuning --horizon --weighting --gamma --j-max``: the MPC tuning (library defaults)."""
    for opt in reversed([
        # the names are the library's (control.mpc.TUNINGS, which checks them); not imported here
        # so that --help stays fast
        click.option("--tuning", default=None, metavar="NAME",
                     help="A named tuning: default, paper-table1 (the paper's N = 12, R = 5000 I) or paper-contrast "
                          "(the Figs. 5-7 contrast; see docs/control.md). The options below change it."),
        click.option("--horizon", type=int, default=None, help="MPC horizon N (default: the tuning's; 4)."),
        click.option("--weighting", type=click.Choice(["inverse-optimal", "output"]), default=None,
                     help="State weight: the paper's inverse-optimal Q (eq. 8, the default), or C'C on the output "
                          "(then gamma defaults to that weighting's)."),
        click.option("--gamma", type=float, default=None,
                     help="R = gamma I (default: the tuning's; 1500, see docs/control.md)."),
        click.option("--j-max", "j_max", type=int, default=None,
                     help="FGM iterations (default: the tuning's; 20)."),
    ]):
        f = opt(f)
    return f


def mpc_config(tuning, horizon, weighting, gamma, j_max):
    """The :class:`~afmscan.control.MPCConfig` of the MPC options (unset ones: the tuning's)."""
    return MPCConfig.named(tuning, weighting=weighting, gamma=gamma, horizon=horizon, J_max=j_max)


def feed_options(f):
    """``--preview/--no-preview --lead/--no-lead``: how references known ahead are fed (library defaults)."""
    for opt in reversed([
        click.option("--preview/--no-preview", "preview", default=None,
                     help="The MPC (and the linear law) see the next N setpoints of a path, raster or ramp "
                          "(default off; docs/patterns.md)."),
        click.option("--lead/--no-lead", "lead", default=None,
                     help="Feed a path, raster or ramp early by the closed loop's lag, so the stage is where the "
                          "path is (default off; docs/patterns.md)."),
    ]):
        f = opt(f)
    return f


def adaptive_options(f):
    """``--first-round --round-size --no-pipeline``: the rounds of ``--pattern adaptive`` (library defaults)."""
    for opt in reversed([
        click.option("--first-round", type=float, default=None,
                     help="adaptive: share of the μ-path budget in the spread-out first round (default 0.4)."),
        click.option("--round-size", type=float, default=None,
                     help="adaptive: share of the μ-path budget chosen per later round (default 0.15)."),
        click.option("--no-pipeline", is_flag=True, default=False,
                     help="adaptive: wait for each round's choice from all data so far (the wait is charged) "
                          "instead of choosing it while the previous round is scanned."),
    ]):
        f = opt(f)
    return f


def feed_config(preview, lead):
    """The :class:`~afmscan.sim.reference_feed.ReferenceFeed` of the feed options (unset ones: the library's)."""
    base = ReferenceFeed()
    return ReferenceFeed(base.preview if preview is None else bool(preview), base.lead if lead is None else bool(lead))


def adaptive_config(first_round, round_size, no_pipeline):
    """The :class:`~afmscan.plan.adaptive.AdaptiveConfig` of the adaptive options (None if none is set)."""
    return _config(first_round, round_size, False if no_pipeline else None)


def plan_options(f):
    """The options of a sub-sampling plan (``plan``, ``scan``)."""
    for opt in reversed([
        click.option("--shape", default=None, callback=shape,
                     help="Pixels, ROWSxCOLS (default: plan 512x512; scan the specimen's own grid)."),
        click.option("--size", default="5um", callback=length, show_default=True, help="Image width."),
        click.option("--pattern", type=click.Choice(PATTERN_CHOICES), default="mupath", show_default=True,
                     help="Target pattern (random, mupath, lines, raster) or continuous path (docs/patterns.md)."),
        click.option("--fraction", type=float, default=0.1, show_default=True, help="Sampled fraction."),
        click.option("--mupath-length", default=None, callback=length,
                     help="μ-path length (default: a tenth of the image width, 500 nm at 5 um as in the paper)."),
        click.option("--ordering", type=click.Choice(["best", "serpentine", "greedy", "greedy+2opt"]),
                     default="best", show_default=True),
        click.option("--line-rate", default="1Hz", callback=frequency, show_default=True,
                     help="Raster line rate that sets the scan speed of μ-paths, lines and paths (2 x width x rate)."),
        click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True),
    ]):
        f = opt(f)
    return f


def _instrument(ctx, param, value):
    """Read ``--instrument`` (a shipped profile's name or a TOML file) before any other work."""
    return load_instrument(value)


instrument_option = click.option(
    "--instrument", default=None, metavar="NAME|FILE.toml", callback=_instrument,
    help="Instrument profile: timing, z loop and height errors (default npxy100a-2019, calibrated on the seed "
         "authors' instrument; 'ideal' is an ideal AFM; or a TOML file; docs/instrument.md).")


def _config_keys(command):
    """The keys a ``--config`` file of ``command`` may set: each option's long name (without
    ``--``) -> its parameter name; ``--config`` itself and ``--help`` excluded."""
    keys = {}
    for p in command.params:
        if not isinstance(p, click.Option) or p.name == "config_file":
            continue
        for o in p.opts:
            if o.startswith("--"):
                keys[o[2:]] = p.name
    return keys


def _config_value(value, param):
    """A TOML value as the option takes it: lists joined with commas, numbers of options with
    units as text (a bare number is in SI units)."""
    if isinstance(value, list):
        return ",".join(str(v) for v in value)
    if param.callback is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
        return repr(value)
    return value


def _read_config(ctx, param, value):
    """Read ``--config FILE.toml`` before the other options: its keys become their defaults
    (an option given on the command line wins). Unknown keys are refused, naming the key."""
    if value is None:
        return None
    from ..imaging.job import config_file_record  # only with --config: the options module stays light for --help

    try:
        data = config_file_record(value)[0]["settings"]
    except InputError as exc:
        raise click.BadParameter(str(exc)) from None
    keys = _config_keys(ctx.command)
    params = {p.name: p for p in ctx.command.params}
    given = {}
    for k, v in data.items():
        name = keys.get(k.replace("_", "-"))
        if name is None:
            import difflib          # only for the error message

            near = difflib.get_close_matches(k.replace("_", "-"), list(keys), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise click.BadParameter(f"{value}: unknown key {k!r}{hint}; the keys are the long options of 'afmscan "
                                     f"{ctx.command.name}' without '--', docs/config.md")
        if isinstance(v, dict):
            raise click.BadParameter(f"{value}: key {k!r} is a table; give it a value (the file is flat)")
        given[name] = _config_value(v, params[name])
    ctx.default_map = {**(ctx.default_map or {}), **given}
    return value


config_option = click.option(
    "--config", "config_file", type=input_path(dir_okay=False), default=None, is_eager=True, callback=_read_config,
    metavar="FILE.toml",
    help="Read the options from a TOML file (keys: the long option names without '--', e.g. fraction = 0.2, "
         "line-rate = \"2Hz\"); options on the command line win. Copied into the run folder; docs/config.md.")
