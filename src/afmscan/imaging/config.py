"""The settings of one imaging run, in one frozen object with the library's defaults.

:class:`ImageConfig` is what :func:`afmscan.imaging.image_specimen` and
:func:`afmscan.imaging.image_file` take instead of twenty keyword arguments; its defaults are
the only place the defaults of ``afmscan image`` live (the command's options default to
``None``, i.e. "the library's", and a test checks that their help texts quote the constants
below). An ``--config FILE.toml`` of ``afmscan image`` sets the command's options, which
become the fields here (``docs/config.md`` has the table).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, is_dataclass, replace

from .._shared.errors import InputError
from .._shared.validate import check_choice, check_fraction
from ..io.level import LEVELLING  # the one levelling table (one meaning per name)
from ..plan.planner import PATTERNS, is_continuous
from ..recon.api import DEFAULT_METHOD, get_method
from .as_instrument import PATH_PATTERNS

__all__ = ["ImageConfig", "DEFAULT_PATTERN", "DEFAULT_FRACTION", "DEFAULT_CONTROLLER", "DEFAULT_LINE_RATE_HZ",
           "DEFAULT_SEED", "DEFAULT_LEVELLING", "LEVELLING", "DEFAULT_PATH_REFERENCE", "CONTROLLERS", "PATH_REFERENCES"]

#: The sub-sampling pattern of a run (``afmscan.plan.planner.PATTERNS`` lists them all).
DEFAULT_PATTERN = "mupath"
#: Share of the grid's pixels the pattern visits.
DEFAULT_FRACTION = 0.1
#: The stage's controller.
DEFAULT_CONTROLLER = "mpc"
CONTROLLERS = ("mpc", "linear")
#: Raster line rate that sets the scan speed (tip speed 2 x width x rate) and the reference raster time.
DEFAULT_LINE_RATE_HZ = 1.0
DEFAULT_SEED = 0
#: Levelling of the specimen before it is scanned (one of :data:`LEVELLING`).
DEFAULT_LEVELLING = "plane"
#: Per-path referencing of the samples (``afmscan.imaging.run.image_specimen``).
DEFAULT_PATH_REFERENCE = "auto"
PATH_REFERENCES = ("auto", "max", "none")


@dataclass(frozen=True)
class ImageConfig:
    """Every setting of an imaging run (library defaults; see :func:`afmscan.imaging.image_specimen`).

    Attributes
    ----------
    pattern : str
        A target pattern (``mupath``, ``random``, ``lines``, ``raster``, ``adaptive``) or a
        continuous path (``spiral``, ``square-spiral``, ``lissajous``, ``rosette``, ``cycloid``,
        ``zigzag``, ``rotated-lines``).
    fraction : float
        Share of the grid's pixels the pattern visits (ignored for ``raster``).
    controller : {"mpc", "linear"}
    recon : str or None
        Reconstruction method (None: :data:`afmscan.recon.api.DEFAULT_METHOD`).
    line_rate_Hz : float
        Raster line rate that sets the scan speed and the reference raster time.
    frame_time_s : float or None
        Duration of a continuous path (or a raster frame) instead of ``line_rate_Hz``.
    seed : int
    shape : (int, int) or None
        Pixel grid of the simulated scan (None: the specimen's).
    levelling : {"plane", "plane+rows", "none"}
    equal_time_raster : bool
        Also simulate the raster that takes as long as the sub-sampled scan.
    mpc : MPCConfig or None
        The controller's tuning (None: :class:`afmscan.control.MPCConfig`'s defaults).
    adaptive : AdaptiveConfig or None
        Options of ``pattern="adaptive"`` (None: the library's).
    feed : ReferenceFeed or None
        Preview and lead of the references known ahead (None: neither).
    instrument : str, Instrument or None
        Instrument profile (None: :data:`afmscan.sim.instrument.DEFAULT_INSTRUMENT`).
    path_reference : {"auto", "max", "none"}
    path_offsets : bool
    path_drift : bool
        Continuous paths: estimate the trace's z drift from where it passes close to itself and
        remove it when held-out chunks of the trace say it helps
        (:func:`afmscan.recon.path_drift.correct_trace_drift`); other patterns ignore it.
    uncertainty : bool
        Give a reconstruction without a σ of its own (every method but ``gmrf``) one: the GMRF
        posterior std's shape calibrated on the method's held-out residuals
        (:func:`afmscan.recon.methods.borrowed_uncertainty`; about a GMRF fit and a second run
        of the method, so off by default). Not with ``path_offsets``.
    as_instrument : bool
        Also score against the instrument's simulated reference raster.
    scoring : InstrumentScoring or None
    timing : ScanTiming or None
        Default: the instrument's.
    path_params : dict or None
        Extra parameters of a continuous path (``bands``, ``angle_rad``).

    Examples
    --------
    >>> cfg = ImageConfig(fraction=0.2, seed=3)
    >>> cfg.pattern, cfg.fraction, cfg.line_rate_Hz
    ('mupath', 0.2, 1.0)
    >>> ImageConfig.from_changes(cfg, seed=4).seed
    4
    >>> ImageConfig(pattern="hexagons").check()
    Traceback (most recent call last):
    ...
    afmscan._shared.errors.InputError: unknown pattern 'hexagons'; use one of random, mupath, lines, raster, adaptive, spiral, square-spiral, lissajous, rosette, cycloid, zigzag, rotated-lines
    """

    pattern: str = DEFAULT_PATTERN
    fraction: float = DEFAULT_FRACTION
    controller: str = DEFAULT_CONTROLLER
    recon: str | None = None
    line_rate_Hz: float = DEFAULT_LINE_RATE_HZ
    frame_time_s: float | None = None
    seed: int = DEFAULT_SEED
    shape: tuple | None = None
    levelling: str = DEFAULT_LEVELLING
    equal_time_raster: bool = True
    mpc: object = None
    adaptive: object = None
    feed: object = None
    instrument: object = None
    path_reference: str = DEFAULT_PATH_REFERENCE
    path_offsets: bool = False
    path_drift: bool = True
    uncertainty: bool = False
    as_instrument: bool = True
    scoring: object = None
    timing: object = None
    path_params: dict | None = None

    @classmethod
    def from_changes(cls, base=None, **changes):
        """``base`` (default ``ImageConfig()``) with ``changes``; None values keep the base's.

        An unknown name is refused with an :class:`~afmscan._shared.errors.InputError` naming it.
        """
        base = cls() if base is None else base
        if not isinstance(base, ImageConfig):
            raise TypeError(f"the settings are an ImageConfig (or keyword arguments), not {type(base).__name__}: "
                            f"ImageConfig(pattern=..., fraction=...)")
        names = {f.name for f in fields(cls)}
        for k in changes:
            if k not in names:
                raise InputError(f"unknown imaging setting {k!r}; the settings are {', '.join(sorted(names))}")
        given = {k: v for k, v in changes.items() if v is not None}
        return replace(base, **given) if given else base

    @property
    def method(self):
        """The reconstruction method this run uses (``recon`` or the library's default)."""
        return self.recon or DEFAULT_METHOD

    def check(self):
        """Check every setting that needs no specimen; returns ``self`` (or raises InputError).

        The one place these rules live: :func:`afmscan.imaging.image_file` calls it before any
        file is read, :func:`afmscan.imaging.image_specimen` before anything is simulated.
        """

        p = self.pattern
        check_choice("pattern", p, PATTERNS)
        if p != "raster":
            check_fraction(self.fraction, "--fraction")
        if self.controller not in CONTROLLERS:
            raise InputError(f"--controller must be {' or '.join(CONTROLLERS)}, got {self.controller!r}")
        get_method(self.method)                         # a bad name fails here
        check_choice("levelling", self.levelling, LEVELLING)
        if self.path_reference not in PATH_REFERENCES:
            raise InputError(f"path_reference must be {', '.join(PATH_REFERENCES[:-1])} or {PATH_REFERENCES[-1]}, "
                             f"got {self.path_reference!r}")
        if self.path_offsets and p not in PATH_PATTERNS:
            raise InputError(f"--path-offsets applies to the path patterns ({', '.join(PATH_PATTERNS)}), not {p!r}")
        if self.adaptive is not None and p != "adaptive":
            raise InputError(f"--first-round, --round-size and --no-pipeline apply to --pattern adaptive, not {p!r}")
        if self.frame_time_s is not None and not (is_continuous(p) or p == "raster"):
            raise InputError(f"--frame-time applies to continuous paths and the raster, not to {p!r}")
        return self

    def summary(self):
        """The settings as JSON-able values (nested configs as dicts, an instrument by name)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if is_dataclass(v) and not isinstance(v, type):
                v = getattr(v, "name", None) if f.name == "instrument" else asdict(v)
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        out["recon"] = self.method
        return out
