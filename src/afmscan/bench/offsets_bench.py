"""Benchmark of the per-path offset correction (``afmscan bench offsets``).

On each real map (levelled, at ``size``²) and seed: a μ-path mask (:func:`afmscan.plan.patterns.mupaths`,
``fraction``, 51 px per 512 px), per-path offsets (``offset_rms_m``) and slopes along the path
(``slope_rms_m_per_px``) drawn from the seed and added to the samples; then the PSNR against the
map of the reconstruction from the clean samples, from the corrupted ones, and from the corrupted
ones after :func:`afmscan.recon.path_offsets.correct_path_offsets`, and the share of the lost PSNR
recovered. The correction is also run on the clean samples (the change is its harm on data
without offsets).
"""

from __future__ import annotations


import numpy as np

from ..plan.patterns import mupaths
from ..recon.api import reconstruct
from ..recon.auto import sample_groups
from ..recon.metrics import image_metrics
from ..recon.path_offsets import DEFAULT_ESTIMATOR, N_OUTER, correct_path_offsets, path_design
from .recon_bench import case_seed, default_image_paths, discover_images, prepare_images

__all__ = ["run_offsets_bench", "offsets_case", "case_samples", "format_offsets_table", "MIN_LOST_DB"]

#: A case counts towards the recovered share when the offsets cost at least this much PSNR (below
#: it the map's own reconstruction error hides them, and the share is a ratio of small numbers).
MIN_LOST_DB = 1.0


def case_samples(z, fraction, seed, offset_rms_m=2e-9, slope_rms_m_per_px=1e-10):
    """The samples of one case and its injected errors, before they are added.

    Returns ``rows, cols`` (pixels), ``v`` (the clean heights), ``g`` (path per sample), ``s``
    (position along its path, :func:`~afmscan.recon.path_offsets.path_design`) and the injected
    offset ``a`` (m) and slope ``b`` (m/px) per path: the corrupted heights are ``v + a[g] + b[g] s``.

    Examples
    --------
    >>> rows, cols, v, g, s, a, b = case_samples(np.zeros((64, 64)), 0.1, seed=0)
    >>> bool(v.size == rows.size == g.size == s.size), bool(a.size == b.size == g.max() + 1)
    (True, True)
    """
    L = max(1, round(51 * z.shape[1] / 512))
    mask = mupaths(z.shape, fraction, L, seed)[0]
    rows, cols = np.nonzero(mask)
    g = sample_groups(rows, cols)
    rng = np.random.default_rng([seed, 27])
    P = int(g.max()) + 1
    a = rng.normal(0.0, offset_rms_m, P)
    b = rng.normal(0.0, slope_rms_m_per_px, P)
    return rows, cols, z[mask], g, path_design(rows, cols, g), a, b


def offsets_case(z, *, fraction=0.1, offset_rms_m=2e-9, slope_rms_m_per_px=1e-10, seed=0, method="tps",
                 n_outer=N_OUTER, gate=True, estimator=DEFAULT_ESTIMATOR, joint_smoothing="cv"):
    """One case of the benchmark on the levelled map ``z`` (see the module docstring).

    Returns
    -------
    dict
        ``psnr_clean_db``, ``psnr_corrupted_db``, ``psnr_corrected_db``, ``recovered`` (share of
        the lost dB regained; None when less than :data:`MIN_LOST_DB` was lost), ``no_offset_change_db``,
        ``offset_error_rms_m`` (fitted minus injected, both in the plane gauge), ``time_s`` and ``cpu_s`` (wall
        and CPU time of the estimate on the corrupted samples).

    Examples
    --------
    >>> yy, xx = np.mgrid[0:48, 0:48]
    >>> r = offsets_case(2e-9 * np.sin(xx / 5.0) * np.cos(yy / 6.0), seed=1, n_outer=5)
    >>> r["psnr_corrupted_db"] < r["psnr_clean_db"]
    True
    """
    shape = z.shape
    rows, cols, v, g, s, a, b = case_samples(z, fraction, seed, offset_rms_m, slope_rms_m_per_px)
    vo = v + a[g] + b[g] * s

    def psnr(im):
        return image_metrics(z, im)["psnr_db"]

    clean = psnr(reconstruct(v, rows, cols, shape, method=method))
    bad = psnr(reconstruct(vo, rows, cols, shape, method=method))
    res = correct_path_offsets(vo, rows, cols, shape, method=method, n_outer=n_outer, gate=gate, seed=seed,
                               estimator=estimator, joint_smoothing=joint_smoothing)
    fixed = psnr(res.image)
    res0 = correct_path_offsets(v, rows, cols, shape, method=method, n_outer=n_outer, gate=gate, seed=seed,
                                estimator=estimator, joint_smoothing=joint_smoothing)
    # the injected errors in the same (no-plane) gauge as the fit
    X = np.column_stack([np.ones(v.size), rows, cols])
    inj = a[g] + b[g] * s
    inj_g = inj - X @ np.linalg.lstsq(X, inj, rcond=None)[0]
    fit = vo - res.values_m
    err = float(np.sqrt(np.mean((fit - inj_g) ** 2)))
    lost = clean - bad
    return {"psnr_clean_db": clean, "psnr_corrupted_db": bad, "psnr_corrected_db": fixed,
            "recovered": (fixed - bad) / lost if lost >= MIN_LOST_DB else None,
            "no_offset_change_db": psnr(res0.image) - clean, "offset_error_rms_m": err,
            "injected_rms_m": float(np.sqrt(np.mean(inj_g ** 2))), "applied": res.diagnostics["applied"],
            "applied_no_offset": res0.diagnostics["applied"], "n_paths": int(a.size),
            "joint_smoothing": res.diagnostics.get("joint_smoothing"),
            "time_s": res.diagnostics["time_s"], "cpu_s": res.diagnostics["cpu_s"]}


def run_offsets_bench(image_paths=None, *, maps=None, size=256, fraction=0.1, seeds=(0, 1), offset_rms_m=2e-9,
                      slope_rms_m_per_px=1e-10, method="tps", n_outer=N_OUTER, gate=True, estimator=DEFAULT_ESTIMATOR,
                      joint_smoothing="cv", progress=None):
    """Run :func:`offsets_case` on every map and seed.

    Parameters
    ----------
    image_paths : list of path, optional
        Maps or folders (default: :func:`afmscan.bench.recon_bench.default_image_paths`).
    maps : sequence of str, optional
        Only these map names.
    size, fraction, seeds, offset_rms_m, slope_rms_m_per_px, method, n_outer, gate, estimator, joint_smoothing
        See :func:`offsets_case` and :func:`afmscan.recon.path_offsets.correct_path_offsets`.
    progress : callable, optional
        Called with each finished row.

    Returns
    -------
    dict
        ``rows`` (one per map and seed: ``name``, ``seed`` and the case's figures), ``summary``
        (medians and means of ``recovered`` over the cases that lost at least :data:`MIN_LOST_DB`,
        of ``no_offset_change_db`` over all cases), ``config``.
    """
    paths = discover_images(image_paths or default_image_paths())
    images, _ = prepare_images(paths, (size,))
    if maps:
        images = [im for im in images if im["name"] in set(maps)]
    rows = []
    for im in images:
        for sd in seeds:
            seed_of_case = case_seed(im["name"], sd)
            r = {"name": im["name"], "seed": int(sd),
                 **offsets_case(im["z"], fraction=fraction, offset_rms_m=offset_rms_m,
                                slope_rms_m_per_px=slope_rms_m_per_px, seed=seed_of_case, method=method,
                                n_outer=n_outer, gate=gate, estimator=estimator,
                                joint_smoothing=joint_smoothing)}
            rows.append(r)
            if progress:
                progress(r)
    rec = [r["recovered"] for r in rows if r["recovered"] is not None]
    harm = [r["no_offset_change_db"] for r in rows]
    summary = {"n_cases": len(rows), "n_affected": len(rec),
               "recovered_median": float(np.median(rec)) if rec else None,
               "recovered_mean": float(np.mean(rec)) if rec else None,
               "no_offset_change_db_mean": float(np.mean(harm)) if harm else None,
               "no_offset_change_db_min": float(np.min(harm)) if harm else None,
               "target_recovered": 0.8,
               "cpu_s_median": float(np.median([r["cpu_s"] for r in rows])) if rows else None,
               "cpu_s_max": float(np.max([r["cpu_s"] for r in rows])) if rows else None}
    config = {"size": size, "fraction": fraction, "seeds": list(seeds), "offset_rms_m": offset_rms_m,
              "slope_rms_m_per_px": slope_rms_m_per_px, "method": method, "n_outer": n_outer, "gate": gate,
              "estimator": estimator, "joint_smoothing": joint_smoothing}
    return {"rows": rows, "summary": summary, "config": config}


def format_offsets_table(result):
    """The benchmark as a text table."""
    lines = [f"{'map':<16} {'seed':>4} {'clean':>7} {'corrupt':>8} {'fixed':>7} {'recov':>6} "
             f"{'no-off':>7} {'err nm':>7} {'inj nm':>7} {'s':>5} {'cpu s':>5}"]
    for r in result["rows"]:
        rec = "-" if r["recovered"] is None else f"{100 * r['recovered']:.0f}%"
        lines.append(f"{r['name']:<16} {r['seed']:>4} {r['psnr_clean_db']:7.2f} {r['psnr_corrupted_db']:8.2f} "
                     f"{r['psnr_corrected_db']:7.2f} {rec:>6} {r['no_offset_change_db']:+7.2f} "
                     f"{1e9 * r['offset_error_rms_m']:7.2f} {1e9 * r['injected_rms_m']:7.2f} {r['time_s']:5.1f} "
                     f"{r.get('cpu_s', float('nan')):5.1f}")
    s = result["summary"]
    if s["recovered_median"] is None:
        return "\n".join(lines + ["no case lost enough PSNR to the offsets to score the recovery"])
    est = result.get("config", {}).get("estimator")
    lines.append((f"estimator {est}: " if est else "")
                 + f"recovered (cases losing >= {MIN_LOST_DB:g} dB, n={s['n_affected']}): "
                 f"median {100 * s['recovered_median']:.0f} %, mean {100 * s['recovered_mean']:.0f} % (target 80 %); no-offset PSNR change: mean "
                 f"{s['no_offset_change_db_mean']:+.2f} dB, worst {s['no_offset_change_db_min']:+.2f} dB"
                 + (f"; CPU per estimate median {s['cpu_s_median']:.1f} s, max {s['cpu_s_max']:.1f} s"
                    if s.get("cpu_s_median") is not None else ""))
    return "\n".join(lines)
