"""Issue 27: features of every auto candidate on the recon bench's cases, for choosing a selection
rule. Research (monkeypatches auto._heldout_errors, the one place auto scores a candidate).

For each map x size x pattern x fraction (the bench's cases and seeds) runs auto once and records,
for every candidate fitted on the training samples: its held-out RMS, its per-group held-out MSE,
the held-out error of its along-path differences (``diff``: what background mottle changes), its
high-pass energy in the gaps against the reference spline's (``hf``), and its true PSNR / SSIM on
the whole map (the training fits, not the refit: a proxy of what the choice gives). Pickle to the
path given.

    python research/recon27/select_study.py OUT.pkl SIZES FRACTIONS PATTERNS SET [SEED]
"""
import pickle
import sys

import numpy as np
from scipy import ndimage

from afmscan.bench import recon_bench as rb
from afmscan.recon import auto
from afmscan.recon.metrics import image_metrics

out_path = sys.argv[1]
sizes = [int(s) for s in sys.argv[2].split(",")]
fracs = [float(s) for s in sys.argv[3].split(",")]
pats = sys.argv[4].split(",")
want_set = sys.argv[5]
hseed = int(sys.argv[6]) if len(sys.argv) > 6 else 0
paths = rb.discover_images(rb.default_image_paths())
images, _ = rb.prepare_images(paths, sizes)

state = {}
_orig = auto._heldout_errors


def diff_err(test, groups, x):
    p = test.forward(x)
    same = groups[1:] == groups[:-1]
    d = (np.diff(p) - np.diff(test.values))[same]
    return float(np.sqrt(np.mean(d * d))) if d.size else 0.0


def ssim1d(test, groups, x, win=7):
    """The held-out view of the image's SSIM (auto.heldout_ssim on ``x`` read at the held-out samples)."""
    return auto.heldout_ssim(test.forward(x), test.values, groups, win)


def hf(x, gaps):
    h = x - ndimage.gaussian_filter(x, 1.5)
    return float(np.sqrt(np.mean(h[gaps] ** 2)))


def _heldout_errors(test, groups, x):
    out = _orig(test, groups, x)
    e, per_group = out[0], out[1]
    t, gaps = state["truth"], state["gaps"]
    m = image_metrics(t, x)
    state["log"].append({"held": e, "groups": per_group.copy(), "diff": diff_err(test, groups, x),
                         "hf": hf(x, gaps), "s1": ssim1d(test, groups, x), "psnr": m["psnr_db"], "ssim": m["ssim"]})
    return out


auto._heldout_errors = _heldout_errors
rows = []
for im, case, mask in rb.sampled_cases([im for im in images if im["name"] != "minicircle_small" and (want_set == "all" or rb.image_set(im["name"]) == want_set)], fracs, pats):
    z, pat, frac = im["z"], case["pattern"], case["fraction"]
    r, c = np.nonzero(mask)
    state.update(truth=z, gaps=~mask, log=[])
    res = auto.auto_reconstruct(z[r, c], r.astype(float), c.astype(float), z.shape, seed=hseed)
    by_held = {q["held"]: q for q in state["log"]}
    cands = []
    for cd in res.candidates:
        q = by_held.get(cd["holdout_rms_m"])
        if q is not None:
            cands.append({"name": cd["name"], "params": {k: str(v) for k, v in cd["params"].items()
                                                         if k in ("lam", "alpha", "tau", "smoothing", "energy", "sparse")},
                          **q})
    rows.append({"image": im["name"], "set": rb.image_set(im["name"]), "size": im["size"], "pattern": pat,
                 "fraction": frac, "chose": res.method, "kind": res.holdout["kind"], "cands": cands})
    ref = cands[0]
    best = max(cands, key=lambda q: q["psnr"])
    print(f"{im['name']:16s} {im['size']} {pat} {frac:.2f}: chose {res.method:6s} best {best['name']} "
          f"{best['params'].get('alpha', '')} {best['psnr'] - ref['psnr']:+.2f}/{best['ssim'] - ref['ssim']:+.3f}",
          flush=True)
pickle.dump(rows, open(out_path, "wb"))
