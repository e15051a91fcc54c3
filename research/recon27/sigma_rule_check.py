"""Issue 27: variants of the σ calibration's rule on the calibration maps (the rule is tuned there
only): one gmrf fit per bench case (256², μ-paths and random, 10/15/20 %, the bench's seeds),
then :func:`afmscan.recon.sigma_calibration.calibrate_sigma` with each variant (every how many
paths are held out, hold-out folds, the band centres aimed at, the slope weight's cap), scored
against the map over the unsampled pixels: the cases in both of issue 27's bands, and the mean
and worst miss ``max(|f1 - 0.68| / 0.08, |f2 - 0.94| / 0.04)``.

    python research/recon27/sigma_rule_check.py [--set calibration] [--fractions 0.1,0.15,0.2] [--size 256]
        [--seeds 0,1,2,3,4] [--every 8,6,5,4] [--folds 1] [--tmax 4,40] [--centres all|default]

Stop 35's choice (``sigma_calibration``'s docstring): ``--seeds 0,1,2,3,4 --every 8,6,5,4 --tmax 4,40``.
"""
import argparse
import itertools

import numpy as np

from afmscan.bench.recon_cases import sampled_cases
from afmscan.bench.recon_images import default_image_paths, discover_images, image_set, prepare_images
from afmscan.recon import sigma_calibration as sc
from afmscan.recon.gmrf import gmrf
from afmscan.recon.uncertainty import TARGET_1SIGMA, TARGET_2SIGMA, truth_calibration

CENTRES = (((0.68, 0.08), (0.94, 0.04)), ((0.70, 0.08), (0.95, 0.04)))


def _ints(text):
    return tuple(int(v) for v in text.split(","))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--set", default="calibration")
    ap.add_argument("--fractions", default="0.1,0.15,0.2")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--every", default=str(sc.CALIBRATION_EVERY))
    ap.add_argument("--folds", default="1")
    ap.add_argument("--tmax", default=f"{sc.SLOPE_WEIGHT_MAX:g}")
    ap.add_argument("--centres", default="default", choices=("all", "default"))
    a = ap.parse_args()
    variants = {"every": _ints(a.every), "folds": _ints(a.folds),
                "centres": CENTRES if a.centres == "all" else CENTRES[:1],
                "tmax": tuple(float(v) for v in a.tmax.split(","))}
    images, _ = prepare_images(discover_images(default_image_paths()), [a.size])
    images = [im for im in images if a.set == "all" or image_set(im["name"]) == a.set]
    combos = list(itertools.product(*variants.values()))
    score = {k: [] for k in combos}
    for seed in _ints(a.seeds):
        for im, case, m in sampled_cases(images, [float(f) for f in a.fractions.split(",")], ["mupath", "random"],
                                         seed=seed):
            z = im["z"]
            r, c = np.nonzero(m)
            x, info = gmrf(z[m], r, c, z.shape, return_info=True)
            fit = dict(range_px=info["range_px"], smoothing=info["smoothing"], n_samples=0, tol=sc.REFIT_TOL)
            line = []
            for combo in combos:
                every, folds, centres, tmax = combo
                sc.TARGET_CENTRES = centres
                sc.SLOPE_WEIGHTS = (0.0,) + tuple(float(v) for v in
                                                  10.0 ** np.arange(-4.0, np.log10(tmax) + 1e-9, 0.2))
                sd, _ = sc.calibrate_sigma(z[m], r, c, z.shape, x, info["uncertainty_m"],
                                           lambda v, rr, cc: gmrf(v, rr, cc, z.shape, **fit),
                                           sigma_n_m=info["sigma_n_m"], every=every, folds=folds)
                cov = truth_calibration(z, x, sd, r, c)
                f1, f2 = cov["within_1sigma"], cov["within_2sigma"]
                ok = TARGET_1SIGMA[0] <= f1 <= TARGET_1SIGMA[1] and TARGET_2SIGMA[0] <= f2 <= TARGET_2SIGMA[1]
                score[combo].append((ok, max(abs(f1 - 0.68) / 0.08, abs(f2 - 0.94) / 0.04)))
                line.append(f"{f1:.3f}/{f2:.3f}{'' if ok else '*'}")
            print(f"{case['image']:14s} {case['pattern']:7s} {case['fraction']:.2f} seed {seed} " + " ".join(line),
                  flush=True)
    for combo in combos:
        ok = [o for o, _ in score[combo]]
        miss = [q for _, q in score[combo]]
        print(f"every {combo[0]}, folds {combo[1]}, centres {combo[2][0][0]}/{combo[2][1][0]}, t <= {combo[3]:g}: "
              f"{sum(ok)}/{len(ok)} in both bands, mean miss {np.mean(miss):.2f}, worst {np.max(miss):.2f}")


if __name__ == "__main__":
    main()
