"""Issue 27: how `auto`'s held-out scores move over the last iterations of its FISTA (DCT) and
ADMM (DCT + TV) held-out fits at 512², against the score differences that decide its choice.

For each bench case, one ``auto_reconstruct`` runs with the held-out fits' iterates captured; each
is scored on the held-out samples as ``auto`` scores them. Printed per solver call: the held-out
RMS at several iterations relative to the final one (``rel``), and per case the smallest relative
gap between the chosen candidate's raw score and any other candidate's (what a score change would
have to exceed to move the ranking).

    OMP_NUM_THREADS=1 python research/recon27/auto_timing_score_trace.py --maps PTO --fractions 0.1
"""
import argparse

import numpy as np

from afmscan.bench.recon_cases import sampled_cases
from afmscan.bench.recon_images import CALIBRATION, default_image_paths, discover_images, prepare_images
from afmscan.recon import _admm_kernel, dct_bp, tv
from afmscan.recon import auto as auto_mod
from afmscan.recon.noise import _scale_op
from afmscan.recon.offgrid import sample_operator
from afmscan.recon.operators import idct2

ap = argparse.ArgumentParser()
ap.add_argument("--maps", default=",".join(CALIBRATION))
ap.add_argument("--size", type=int, default=512)
ap.add_argument("--fractions", default="0.1,0.15,0.2")
ap.add_argument("--patterns", default="mupath,random")
a = ap.parse_args()

traces = []
_fista, _tvfit, _post, _kern = dct_bp._fista, tv._fit, _admm_kernel.post_kernel, dct_bp._kernels
state = {"n_full": None}


def fista(op, y, lam, w, n_iter, n_stages, *args, **kw):
    traces.append({"solver": "fista", "held": op.values.size < state["n_full"], "op": op,
                   "n_iter": n_iter, "it": []})
    return _fista(op, y, lam, w, n_iter, n_stages, *args, **kw)


class Rec:
    def __init__(self, k):
        self.k = k

    def fista_step(self, g, c, z, thr, beta):
        out = self.k.fista_step(g, c, z, thr, beta)
        t = traces[-1]
        if t["held"]:
            t["it"].append((float(thr.max()), idct2(c).astype(np.float64)))
        return out


def tvfit(op, **kw):
    traces.append({"solver": "admm", "held": op.values.size < state["n_full"], "op": op,
                   "n_iter": kw.get("n_iter"), "it": []})
    return _tvfit(op, **kw)


def post(*args):
    out = _post(*args)
    t = traces[-1]
    if t["held"]:
        t["it"].append((0.0, np.array(args[0], np.float64)))
    return out


dct_bp._fista = fista
dct_bp._kernels = lambda backend: Rec(_kern(backend))
tv._fit = tvfit
_admm_kernel.post_kernel = post

images, _ = prepare_images(discover_images(default_image_paths()), [a.size])
images = [im for im in images if im["name"] in a.maps.split(",")]
for im, case, mask in sampled_cases(images, [float(f) for f in a.fractions.split(",")], a.patterns.split(",")):
    z = im["z"]
    r, c = np.nonzero(mask)
    traces.clear()
    state["n_full"] = int(mask.sum())
    res = auto_mod.auto_reconstruct(z[mask], r, c, z.shape)
    op = sample_operator(z[mask], r, c, z.shape, "bilinear")
    held, _ = auto_mod.holdout_split(op.rows, op.cols, auto_mod.HOLDOUT_FRACTION, 0)
    test = op.subset(held)
    scores = sorted(cd["holdout_rms_m"] for cd in res.candidates)
    chosen = next(cd for cd in res.candidates if cd["chosen"])
    others = [cd["holdout_rms_m"] for cd in res.candidates if not cd["chosen"]]
    gap = min(abs(s - chosen["holdout_rms_m"]) for s in others) / chosen["holdout_rms_m"]
    print(f"== {case['image']} {case['pattern']} {case['fraction']:.2f}: chose {res.method}; "
          f"smallest relative score gap to the chosen one {gap:.1e}", flush=True)
    for t in traces:
        if not t["held"] or not t["it"]:
            continue
        offset, scale = _scale_op(t["op"])
        e = np.array([np.sqrt(np.mean((test.forward(x * scale + offset) - test.values) ** 2))
                      for _, x in t["it"]])
        n = len(e)
        if t["solver"] == "admm":
            marks = [i for i in (19, 29, 39, 49, 54, 58) if i < n - 1]
            print(f"  admm held-out ({n} its): rel. score vs last: " +
                  " ".join(f"{i + 1}:{e[i] / e[-1] - 1:+.1e}" for i in marks))
        else:
            thr = np.array([x for x, _ in t["it"]])
            ends = [i for i in range(n) if i == n - 1 or thr[i + 1] != thr[i]]
            starts = [0] + [i + 1 for i in ends[:-1]]
            parts = []
            for s0, s1 in list(zip(starts, ends))[-3:]:
                mid = s0 + (s1 - s0) // 2
                parts.append(f"[{s0 + 1}-{s1 + 1}] mid {e[mid] / e[s1] - 1:+.1e} "
                             f"prev-last {e[s1 - 1] / e[s1] - 1:+.1e}")
            print(f"  fista held-out ({n} its): last stages, score rel. to stage end: " +
                  "; ".join(parts))
