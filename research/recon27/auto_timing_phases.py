"""Issue 27: where `auto`'s time goes at 512² (target <= 1 s on one core), per case and per step.

Wraps the solvers ``auto`` calls (the thin-plate fits with their conjugate-gradient solves and
iteration counts, the DCT ℓ1 paths and refits, the DCT + TV ADMM) and its held-out scoring, and
prints the process CPU time of each call of one warm run per case (the bench's maps, masks and
seeds). There is one held-out split (no folds): the held-out fits come first, then the refit of
the winner on all the samples (``n`` is the number of samples of each fit). Run with one thread:

    OMP_NUM_THREADS=1 python research/recon27/auto_timing_phases.py --maps PTO,gold111_stm_Z \
        --fractions 0.1,0.2
"""
import argparse
import importlib
import time

import numpy as np

from afmscan.bench.recon_cases import sampled_cases
from afmscan.bench.recon_images import CALIBRATION, default_image_paths, discover_images, prepare_images

# the modules (the package re-exports functions of the same names)
auto, thin_plate, dct_bp, tv = (importlib.import_module("afmscan.recon." + m)
                                for m in ("auto", "thin_plate", "dct_bp", "tv"))

ap = argparse.ArgumentParser()
ap.add_argument("--maps", default=",".join(CALIBRATION))
ap.add_argument("--size", type=int, default=512)
ap.add_argument("--fractions", default="0.1,0.2")
ap.add_argument("--patterns", default="mupath,random")
a = ap.parse_args()

calls = []


def wrap(mod, name, label):
    f = getattr(mod, name)

    def timed(*args, **kw):
        c0 = time.process_time()
        out = f(*args, **kw)
        calls.append((label(args, kw, out), time.process_time() - c0))
        return out
    setattr(mod, name, timed)


wrap(thin_plate, "_fit", lambda a_, k, o: f"spline {k.get('energy')} s={k.get('smoothing')} n={a_[0].n} "
                                            f"tol={k.get('tol')} warm={k.get('x0') is not None}")
wrap(dct_bp, "_fit", lambda a_, k, o: f"DCT l1 {k.get('weights')} n={a_[0].n} iters={k.get('n_iter')} "
                                        f"stages={k.get('n_stages')} warm={k.get('x0') is not None}")
wrap(tv, "_fit", lambda a_, k, o: f"DCT+TV ADMM n={a_[0].n} iters<={k.get('n_iter')}")
wrap(thin_plate._MGSolver, "solve", lambda a_, k, o: f"  of which CG: {o[1]} iterations")
wrap(auto, "_heldout_errors", lambda a_, k, o: "score")

images, _ = prepare_images(discover_images(default_image_paths()), [a.size])
images = [im for im in images if im["name"] in a.maps.split(",")]
warm = False
for im, case, mask in sampled_cases(images, [float(f) for f in a.fractions.split(",")],
                                    a.patterns.split(",")):
    z = im["z"]
    r, c = np.nonzero(mask)
    if not warm:
        auto.auto_reconstruct(z[mask], r, c, z.shape)
        warm = True
    calls.clear()
    c0 = time.process_time()
    res = auto.auto_reconstruct(z[mask], r, c, z.shape)
    total = time.process_time() - c0
    print(f"== {case['image']} {case['pattern']} {case['fraction']:.2f}: {total:.3f} s CPU, chose "
          f"{res.method} {res.params.get('sparse', '')} ({res.holdout['kind']} held out)")
    scores = [t for lab, t in calls if lab == "score"]
    held = None                 # a solve ends before its fit: print it after the fit
    for lab, t in calls:
        if lab == "score":
            continue
        if lab.startswith(" "):
            held = (lab, t)
            continue
        print(f"   {t:6.3f} s  {lab}")
        if held is not None:
            print(f"   {held[1]:6.3f} s  {held[0]}")
            held = None
    top = sum(t for lab, t in calls if lab != "score" and not lab.startswith(" "))
    print(f"   {sum(scores):6.3f} s  held-out scoring (RMS, per-path errors, SSIM) of {len(scores)} "
          f"candidates\n   {total - top - sum(scores):6.3f} s  the rest (split, operators, blends)",
          flush=True)
