"""Issue 27: variants of the σ calibration's rule on the calibration maps (the rule is tuned there
only): one gmrf fit per bench case (256², μ-paths and random, 10/15/20 %), then
:func:`afmscan.recon.sigma_calibration.calibrate_sigma` with each variant (hold-out folds, the
band centres aimed at, the slope weight's cap), scored against the map over the unsampled pixels.

    python research/recon27/sigma_rule_check.py [--set calibration] [--fractions 0.1,0.15,0.2] [--size 256]
        [--folds 1,2] [--tmax 4,1000] [--centres all|default]
"""
import argparse
import itertools

import numpy as np

from afmscan.bench.recon_cases import case_mask, make_cases
from afmscan.bench.recon_images import default_image_paths, discover_images, prepare_images
from afmscan.recon import sigma_calibration as sc
from afmscan.recon.gmrf import gmrf
from afmscan.recon.uncertainty import TARGET_1SIGMA, TARGET_2SIGMA, truth_calibration

VARIANTS = {
    "folds": (1, 2),
    "centres": (((0.68, 0.08), (0.94, 0.04)), ((0.70, 0.08), (0.95, 0.04))),
    "tmax": (4.0, 1e3),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--set", default="calibration")
    ap.add_argument("--fractions", default="0.1,0.15,0.2")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--folds", default="1,2")
    ap.add_argument("--tmax", default="4,1000")
    ap.add_argument("--centres", default="all", choices=("all", "default"))
    a = ap.parse_args()
    VARIANTS["folds"] = tuple(int(v) for v in a.folds.split(","))
    VARIANTS["tmax"] = tuple(float(v) for v in a.tmax.split(","))
    if a.centres == "default":
        VARIANTS["centres"] = VARIANTS["centres"][:1]
    images, _ = prepare_images(discover_images(default_image_paths()), [a.size])
    by = {im["name"]: im for im in images}
    cases = [c for c in make_cases(images, [float(f) for f in a.fractions.split(",")], ["mupath", "random"], ["gmrf"])
             if a.set == "all" or c["set"] == a.set]
    combos = list(itertools.product(*VARIANTS.values()))
    score = {k: [] for k in combos}
    for case in cases:
        z = by[case["image"]]["z"]
        m = case_mask(z.shape, case)
        r, c = np.nonzero(m)
        x, info = gmrf(z[m], r, c, z.shape, return_info=True)
        fit = dict(range_px=info["range_px"], smoothing=info["smoothing"], n_samples=0, tol=sc.REFIT_TOL)
        line = []
        for combo in combos:
            folds, centres, tmax = combo
            sc.TARGET_CENTRES = centres
            sc.SLOPE_WEIGHTS = (0.0,) + tuple(float(v) for v in 10.0 ** np.arange(-4.0, np.log10(tmax) + 1e-9, 0.2))
            sd, _ = sc.calibrate_sigma(z[m], r, c, z.shape, x, info["uncertainty_m"],
                                       lambda v, rr, cc: gmrf(v, rr, cc, z.shape, **fit),
                                       sigma_n_m=info["sigma_n_m"], folds=folds)
            cov = truth_calibration(z, x, sd, r, c)
            ok = (TARGET_1SIGMA[0] <= cov["within_1sigma"] <= TARGET_1SIGMA[1]
                  and TARGET_2SIGMA[0] <= cov["within_2sigma"] <= TARGET_2SIGMA[1])
            score[combo].append(ok)
            line.append(f"{cov['within_1sigma']:.3f}/{cov['within_2sigma']:.3f}{'' if ok else '*'}")
        print(f"{case['image']:14s} {case['pattern']:7s} {case['fraction']:.2f} " + " ".join(line), flush=True)
    for combo in combos:
        print(f"folds {combo[0]}, centres {combo[1][0][0]}/{combo[1][1][0]}, t <= {combo[2]:g}: "
              f"{sum(score[combo])}/{len(score[combo])} in both bands")


if __name__ == "__main__":
    main()
