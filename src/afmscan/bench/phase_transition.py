"""Phase-transition maps: the empirical recovery probability over δ = m/n and ρ = k/m.

For each sampling pattern (a pixel mask from :mod:`afmscan.plan`, continuous paths rasterised
to the pixels they visit) and each reconstruction method (:func:`afmscan.recon.api.reconstruct`),
the recovery probability of synthetic images (:mod:`afmscan.bench.phase_families`) is measured
on a δ × ρ grid, and the 50 % transition fitted per δ column by a logistic in ρ
(:func:`afmscan.bench.phase_bench.fit_logistic`). ``m`` is the number of pixels of the pattern's mask at the column's
fraction, ``n`` the grid's pixels, ``k`` the sparsity of the image.

One sweep case is one δ column of one (pattern, method): its ρ cells are run from the lowest
up, and once :data:`STOP_AFTER` consecutive cells have no success the cells above are not
run (recorded with ``"ran": false`` and left out of the fit: recovery only gets harder with ρ).
The columns run through :class:`afmscan._shared.sweeps.SweepRunner` (dask, result cache,
progress bar; :func:`afmscan.bench.phase_bench.run_phase`): this module is the code a cached column
depends on (its source digest is part of the cache key), the fits and reports are not. Every trial's generator is seeded by ``(seed, pattern, δ index, ρ index,
trial)``; the methods share the images and masks of a trial.

The methods solve to the precision exact recovery needs through their public options
(:func:`solver_settings`): the library's defaults are tuned for noisy maps (λ from the noise
estimate, 150 single-precision iterations) and stop far from the equality-constrained
solution (relative error ~0.6 where the exact solver recovers to 1e-6).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .._shared.cache import source_digest
from .._shared.errors import InputError
from .phase_families import FAMILIES, make_image, score
from ..plan.paths import plan_path
from ..plan.planner import is_continuous, PATTERNS, plan_scan
from ..recon.api import METHODS, reconstruct
import os
import time

__all__ = ["DEFAULT_PATTERNS", "DEFAULT_METHODS", "METHOD_FAMILY", "STOP_AFTER", "PhaseConfig", "solver_settings",
           "grid_values", "pattern_mask", "phase_cases", "run_column", "check_config", "column_key_extra",
           "case_for_key", "KeyedColumn"]

#: The default patterns: random pixels, μ-paths, whole lines, a spiral (continuous path).
DEFAULT_PATTERNS = ("random", "mupath", "lines", "spiral")
#: The default methods.
DEFAULT_METHODS = ("bp", "wbp", "bp-tv", "tv")
#: The family each method is scored on (``--family auto``): DCT-sparse for the DCT ℓ1 methods
#: and the baselines, piecewise constant for those with a TV term.
METHOD_FAMILY = {"bp": "dct", "wbp": "dct", "tv": "pwc", "vtv": "pwc", "bp-tv": "pwc", "bp-vtv": "pwc"}
#: A column stops after this many consecutive ρ cells without a success.
STOP_AFTER = 2
#: Version of the case computation (a new one recomputes every cached column).
CASE_VERSION = 1
#: Field width of the plans (only the pixel grid matters here): 5 µm.
_FIELD_M = 5e-6


@dataclass(frozen=True)
class PhaseConfig:
    """What ``afmscan bench phase`` runs (see :func:`check_config` for the limits).

    Attributes
    ----------
    n_side : int
        The images are ``n_side`` x ``n_side`` pixels.
    delta_range, rho_range : (float, float)
        Lowest and highest δ (the pattern's target fraction) and ρ of the grid.
    n_delta, n_rho : int
        Grid points (evenly spaced, ends included).
    trials : int
        Trials per cell.
    patterns, methods : tuple of str
    family : str
        ``"auto"`` (:data:`METHOD_FAMILY`), ``"dct"`` or ``"pwc"`` for every method.
    iterations : int
        Iterations of every solver (see :func:`solver_settings`).
    mupath_px : int
        μ-path length in pixels.
    seed : int
    """

    n_side: int = 32
    delta_range: tuple = (0.05, 0.95)
    n_delta: int = 20
    rho_range: tuple = (0.02, 0.97)
    n_rho: int = 20
    trials: int = 10
    patterns: tuple = DEFAULT_PATTERNS
    methods: tuple = DEFAULT_METHODS
    family: str = "auto"
    iterations: int = 1000
    mupath_px: int = 3
    seed: int = 0
    extra: dict = field(default_factory=dict, compare=False)

    def family_of(self, method):
        """The image family ``method`` is scored on."""
        return METHOD_FAMILY.get(method, "dct") if self.family == "auto" else self.family


def check_config(cfg):
    """Check a :class:`PhaseConfig` once, at the boundary; returns it.

    Raises
    ------
    InputError
        Naming the option and its limit.

    Examples
    --------
    >>> check_config(PhaseConfig(n_side=16)).n_side
    16
    >>> check_config(PhaseConfig(n_side=4))
    Traceback (most recent call last):
    ...
    afmscan._shared.errors.InputError: --size must be between 8 and 256 pixels, got 4
    """
    if not (8 <= cfg.n_side <= 256):
        raise InputError(f"--size must be between 8 and 256 pixels, got {cfg.n_side}")
    for name, (lo, hi), top in (("--deltas", cfg.delta_range, 1.0), ("--rhos", cfg.rho_range, 1.0)):
        if not (0.0 < lo <= hi <= top):
            raise InputError(f"{name} must be LOW,HIGH with 0 < LOW <= HIGH <= 1, got {lo:g},{hi:g}")
    for name, v, lo, hi in (("--delta-steps", cfg.n_delta, 1, 200), ("--rho-steps", cfg.n_rho, 2, 200),
                            ("--trials", cfg.trials, 1, 10_000), ("--iterations", cfg.iterations, 10, 100_000)):
        if not (lo <= v <= hi):
            raise InputError(f"{name} must be between {lo} and {hi}, got {v}")
    for p in cfg.patterns:
        if p in ("raster", "adaptive") or p not in PATTERNS:
            raise InputError(f"--patterns: {p!r} is not a fixed sub-sampling pattern; use "
                             f"{', '.join(x for x in PATTERNS if x not in ('raster', 'adaptive'))}")
    for m in cfg.methods:
        if m == "auto" or m not in METHODS:
            raise InputError(f"--methods: unknown method {m!r}; use {', '.join(x for x in METHODS if x != 'auto')}")
    if cfg.family not in ("auto",) + FAMILIES:
        raise InputError(f"--family must be auto, {' or '.join(FAMILIES)}, got {cfg.family!r}")
    if not (1 <= cfg.mupath_px <= cfg.n_side):
        raise InputError(f"--mupath-px must be between 1 and --size {cfg.n_side}, got {cfg.mupath_px}")
    if not (cfg.patterns and cfg.methods):
        raise InputError("--patterns and --methods need at least one entry each")
    return cfg


def solver_settings(method, iterations):
    """The public options that make ``method`` solve to the precision exact recovery needs.

    ``bp``/``wbp`` (FISTA with continuation): λ = 1e-6 of the measured range (basis pursuit
    in the limit), ``iterations`` iterations over ``iterations // 100`` continuation stages,
    double precision, stop at a relative coefficient change of 1e-9. The ADMM methods
    (``tv``, ``vtv``, ``bp-tv``, ``bp-vtv``): λ = 1e-3 (smaller gains nothing on pixel
    samples, where TV does not recover edges exactly), ``iterations // 2`` iterations
    (ADMM converges faster on these images than FISTA to exact sparsity), double precision,
    tolerance 1e-7. Baselines and ``tps``: their defaults.

    Examples
    --------
    >>> solver_settings("bp", 1000)["n_stages"], solver_settings("tv", 1000)["n_iter"], solver_settings("linear", 1000)
    (10, 500, {})
    """
    if method in ("bp", "wbp"):
        return {"lam": 1e-6, "n_iter": int(iterations), "n_stages": max(1, int(iterations) // 100), "tol": 1e-9,
                "dtype": np.float64}
    if method in ("tv", "vtv", "bp-tv", "bp-vtv"):
        return {"lam": 1e-3, "n_iter": max(10, int(iterations) // 2), "tol": 1e-7, "dtype": np.float64}
    return {}


def grid_values(lo, hi, count):
    """``count`` evenly spaced values from ``lo`` to ``hi`` (``lo`` alone for one).

    Examples
    --------
    >>> grid_values(0.1, 0.5, 3).tolist(), grid_values(0.3, 0.9, 1).tolist()
    ([0.1, 0.30000000000000004, 0.5], [0.3])
    """
    return np.linspace(lo, hi, count) if count > 1 else np.array([lo], float)


def _seed_words(seed, pattern, i_delta, i_rho, trial):
    return [int(seed), zlib.crc32(pattern.encode()), int(i_delta), int(i_rho), int(trial)]


@lru_cache(maxsize=256)
def _path_mask(pattern, n_side, fraction):
    plan = plan_path((n_side, n_side), _FIELD_M, pattern, fraction, speed_m_per_s=1e-5)
    mask = plan.mask.copy()
    mask.setflags(write=False)
    return mask


def pattern_mask(pattern, n_side, fraction, rng, mupath_px=3):
    """The pixel mask of ``pattern`` at ``fraction`` on an ``n_side``² grid.

    Target patterns come from :func:`afmscan.plan.planner.plan_scan` (seeded by ``rng``);
    continuous paths from :func:`afmscan.plan.paths.plan_path` (deterministic: the same mask
    for every trial).

    Returns
    -------
    ndarray of bool or None
        None when the pattern cannot reach ``fraction`` on this grid.

    Examples
    --------
    >>> m = pattern_mask("random", 32, 0.25, np.random.default_rng(0))
    >>> m.shape, int(m.sum())
    ((32, 32), 256)
    """
    try:
        if is_continuous(pattern):
            return _path_mask(pattern, int(n_side), float(fraction))
        seed = int(rng.integers(0, 2**31 - 1))
        plan = plan_scan((n_side, n_side), _FIELD_M, pattern, float(fraction), seed,
                         mupath_length_m=mupath_px * _FIELD_M / n_side, ordering="serpentine",
                         compare_orderings=False)
        return plan.mask
    except InputError as exc:
        if "out of reach" in str(exc):
            return None
        raise


def _trial(case, rho, i_rho, trial):
    """One trial: ``(m, k reached, success, figure)`` or None when the pattern cannot reach δ."""
    n_side, family = case["n_side"], case["family"]
    ss = np.random.SeedSequence(_seed_words(case["seed"], case["pattern"], case["i_delta"], i_rho, trial))
    rng_mask, rng_img = (np.random.default_rng(s) for s in ss.spawn(2))
    mask = pattern_mask(case["pattern"], n_side, case["delta"], rng_mask, case["mupath_px"])
    if mask is None:
        return None
    m = int(mask.sum())
    k = max(1, int(round(rho * m)))
    x, k = make_image(family, n_side, k, rng_img)
    rows, cols = np.nonzero(mask)
    est = reconstruct(x[rows, cols], rows, cols, (n_side, n_side), case["method"],
                      **solver_settings(case["method"], case["iterations"]))
    ok, fig = score(family, x, est)
    return m, k, ok, fig


def run_column(case):
    """Run one δ column (see the module docstring); the sweep's case function.

    Returns
    -------
    dict
        ``reachable``; ``delta`` (mean m/n), ``m_mean``, ``seconds`` and ``cpu_s`` (the column's wall and
        process CPU time: on a busy machine the CPU time is the cost)
        and one entry per ρ cell: ``rho_target``, ``rho`` (mean k/m reached), ``successes``,
        ``trials``, ``ran``, ``figure_median`` (relative error or PSNR).

    Examples
    --------
    >>> case = phase_cases(PhaseConfig(n_side=16, n_delta=1, delta_range=(0.5, 0.5), n_rho=2, trials=2,
    ...                                patterns=("random",), methods=("bp",), iterations=200))[0]
    >>> col = run_column(case)
    >>> col["reachable"], col["delta"], [c["trials"] for c in col["cells"]]
    (True, 0.5, [2, 2])
    """
    t0, c0 = time.perf_counter(), time.process_time()
    n = case["n_side"] ** 2
    rhos = grid_values(*case["rho_range"], case["n_rho"])
    cells, ms, misses = [], [], 0
    for i_rho, rho in enumerate(rhos):
        if misses >= STOP_AFTER:
            cells.append({"rho_target": float(rho), "rho": None, "successes": 0, "trials": 0, "ran": False,
                          "figure_median": None})
            continue
        out = [_trial(case, float(rho), i_rho, t) for t in range(case["trials"])]
        if any(o is None for o in out):
            return {"reachable": False, "delta": None, "m_mean": None, "cells": [],
                    "seconds": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}
        wins = sum(o[2] for o in out)
        ms.extend(o[0] for o in out)
        cells.append({"rho_target": float(rho), "rho": float(np.mean([o[1] / o[0] for o in out])),
                      "successes": int(wins), "trials": len(out), "ran": True,
                      "figure_median": float(np.median([o[3] for o in out]))})
        misses = misses + 1 if wins == 0 else 0
    return {"reachable": True, "delta": float(np.mean(ms)) / n, "m_mean": float(np.mean(ms)), "cells": cells,
            "seconds": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}


def phase_cases(cfg):
    """The sweep cases (one per pattern, method and δ column): integers, names and the user's numbers.

    Examples
    --------
    >>> cases = phase_cases(PhaseConfig(n_delta=3, patterns=("random",), methods=("bp", "tv")))
    >>> len(cases), cases[-1]["method"], cases[-1]["family"], cases[-1]["i_delta"]
    (6, 'tv', 'pwc', 2)
    """
    deltas = grid_values(*cfg.delta_range, cfg.n_delta)
    cases = []
    for pattern in cfg.patterns:
        for method in cfg.methods:
            for i, d in enumerate(deltas):
                cases.append({"pattern": pattern, "method": method, "family": cfg.family_of(method),
                              "n_side": cfg.n_side, "i_delta": i, "delta_range": list(cfg.delta_range),
                              "n_delta": cfg.n_delta, "delta": float(d), "rho_range": list(cfg.rho_range),
                              "n_rho": cfg.n_rho, "trials": cfg.trials, "iterations": cfg.iterations,
                              "mupath_px": cfg.mupath_px, "seed": cfg.seed})
    return cases


def column_key_extra():
    """The cache key's context: the kind, :data:`CASE_VERSION` and the digest of the code a column runs.

    The digest is of each module's syntax tree without its docstrings
    (:func:`afmscan._shared.cache.source_digest` with ``docstrings=False``): a documentation
    change keeps the cached columns, a code change recomputes them.

    Examples
    --------
    >>> sorted(column_key_extra())
    ['code', 'kind', 'version']
    """
    here = os.path.dirname(os.path.abspath(__file__))
    src = os.path.dirname(here)
    files = [os.path.join(here, f) for f in ("phase_transition.py", "phase_families.py")]
    files += [os.path.join(src, "recon", f) for f in ("dct_bp.py", "tv.py", "_admm.py", "_admm_kernel.py",
                                                            "_fista_kernel.py", "api.py", "baselines.py",
                                                            "operators.py", "offgrid.py", "noise.py")]
    files += [os.path.join(src, "plan", f) for f in ("patterns.py", "planner.py", "paths.py", "grid.py")]
    return {"kind": "bench-phase", "version": CASE_VERSION, "code": source_digest(*files, docstrings=False)}


def case_for_key(case):
    """The part of a case its cache key hashes: ``delta`` is computed, its index stands for it."""
    return {k: v for k, v in case.items() if k != "delta"}


class KeyedColumn:
    """The case function: rebuilds ``delta`` from its index (the key holds the index only)."""

    def __call__(self, case):
        case = dict(case)
        case["delta"] = float(grid_values(*case["delta_range"], case["n_delta"])[case["i_delta"]])
        return run_column(case)
