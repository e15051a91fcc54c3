"""Option types and option groups shared by the commands (one place for each rule).

Values with units (``5um``, ``1Hz``, ``40us``, ``512x512``) are parsed here into SI floats
or pixel counts; the library checks ranges and raises :class:`~afmscan._shared.errors.InputError`.
"""

from __future__ import annotations

import click

__all__ = ["PATTERN_CHOICES", "length", "time", "frequency", "shape", "model_option", "load_stage", "number_list",
           "mpc_options", "mpc_config", "plan_options", "force_option", "json_option"]


def _unit_callback(parser_name):
    """A click callback that parses a value with units (``afmscan.units.<parser_name>``)."""
    def callback(ctx, param, value):
        from .. import units

        try:
            return None if value is None else getattr(units, parser_name)(value)
        except ValueError as exc:
            raise click.BadParameter(str(exc)) from None
    return callback


#: Every pattern name, spelled here so that ``--help`` needs no import of the planner (a test
#: checks it equals :data:`afmscan.plan.planner.PATTERNS`).
PATTERN_CHOICES = ("random", "mupath", "lines", "raster", "spiral", "square-spiral", "lissajous", "rosette",
                   "cycloid", "zigzag", "rotated-lines")

length = _unit_callback("parse_length")
time = _unit_callback("parse_time")
frequency = _unit_callback("parse_frequency")
shape = _unit_callback("parse_shape")


def number_list(text, kind, name):
    """``"1,2,3"`` -> ``[kind(1), kind(2), kind(3)]``; ``kind=str`` keeps the words."""
    from .._shared.errors import InputError

    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise InputError(f"{name} is empty")
    if kind is str:
        return items
    try:
        return [kind(t) for t in items]
    except ValueError:
        raise InputError(f"{name} must be a comma-separated list of numbers, got {text!r}") from None


model_option = click.option(
    "--model", "model_path", type=click.Path(dir_okay=False), default=None,
    help="Stage model .npz (from 'afmscan model --save' or 'afmscan identify'); default: the built-in NPXY100A.")

force_option = click.option("--force", is_flag=True, help="Overwrite existing output files.")

json_option = click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")


def load_stage(model_path):
    """The stage model of ``--model`` (or the built-in NPXY100A)."""
    from ..stage.model import load_stage as _load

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
    from ..control import MPCConfig

    return MPCConfig.named(tuning, weighting=weighting, gamma=gamma, horizon=horizon, J_max=j_max)


def plan_options(f):
    """The options of a sub-sampling plan (``plan``, ``scan``)."""
    for opt in reversed([
        click.option("--shape", default="512x512", callback=shape, show_default=True, help="Pixels, ROWSxCOLS."),
        click.option("--size", default="5um", callback=length, show_default=True, help="Image width."),
        click.option("--pattern", type=click.Choice(PATTERN_CHOICES), default="mupath", show_default=True,
                     help="Target pattern (random, mupath, lines, raster) or continuous path (docs/patterns.md)."),
        click.option("--fraction", type=float, default=0.1, show_default=True, help="Sampled fraction."),
        click.option("--mupath-length", default="500nm", callback=length, show_default=True),
        click.option("--ordering", type=click.Choice(["best", "serpentine", "greedy", "greedy+2opt"]),
                     default="best", show_default=True),
        click.option("--line-rate", default="1Hz", callback=frequency, show_default=True,
                     help="Raster line rate that sets the scan speed of μ-paths, lines and paths (2 x width x rate)."),
        click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True),
    ]):
        f = opt(f)
    return f
