"""Issue 27: cache what the σ calibration needs per bench case, to try its rules without refitting.

Per case (256², μ-paths and random, the bench's seeds): the gmrf fit (mean, raw posterior std,
fitted noise), and the refits on the samples minus every 8th whole path (offsets 7 and 3 of
:func:`afmscan.recon.sigma_calibration.holdout_split`), written to ``OUT/<map>_<pattern>_<frac>.npz``
with the map itself (the truth: scored by ``sigma_rule_check.py --cache``; a rule is chosen on the
calibration maps only).

    python research/recon27/sigma_cache.py OUT [--set calibration|reported|all] [--size 256]
        [--fractions 0.1,0.15,0.2] [--patterns mupath,random] [--seed 0]
"""
import argparse
import os
import time

import numpy as np

from afmscan.bench.recon_cases import sampled_cases
from afmscan.bench.recon_images import default_image_paths, discover_images, image_set, prepare_images
from afmscan.recon import sigma_calibration as sc
from afmscan.recon.gmrf import gmrf

OFFSETS = (7, 3)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--set", default="all")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--fractions", default="0.1,0.15,0.2")
    ap.add_argument("--patterns", default="mupath,random")
    ap.add_argument("--seed", type=int, default=0, help="the bench's seed (0: its cases)")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    images, _ = prepare_images(discover_images(default_image_paths()), [a.size])
    images = [im for im in images if a.set == "all" or image_set(im["name"]) == a.set]
    for im, case, m in sampled_cases(images, [float(f) for f in a.fractions.split(",")], a.patterns.split(","),
                                     seed=a.seed):
        name = f"{case['image']}_{case['pattern']}_{case['fraction']:.2f}" + (f"_s{a.seed}" if a.seed else "") + ".npz"
        path = os.path.join(a.out, name)
        if os.path.exists(path):
            continue
        t0 = time.perf_counter()
        z = im["z"]
        r, c = np.nonzero(m)
        v = z[m]
        x, info = gmrf(v, r, c, z.shape, return_info=True)
        fit = dict(range_px=info["range_px"], smoothing=info["smoothing"], n_samples=0, tol=sc.REFIT_TOL)
        refits = []
        for off in OFFSETS:
            held, kind, _ = sc.holdout_split(r.astype(float), c.astype(float), sc.HOLDOUT_EVERY, off)
            refits.append(gmrf(v[~held], r[~held], c[~held], z.shape, **fit))
        np.savez_compressed(path, z=z, x=x, std=info["uncertainty_m"], rows=r, cols=c,
                            sigma_n=info["sigma_n_m"], offsets=np.array(OFFSETS), refits=np.array(refits),
                            set=case["set"], pattern=case["pattern"], fraction=case["fraction"])
        print(f"{name} {time.perf_counter() - t0:.1f} s", flush=True)


if __name__ == "__main__":
    main()
