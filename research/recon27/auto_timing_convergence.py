"""Issue 27: how far `auto`'s FISTA (DCT) and ADMM (DCT + TV) runs are from convergence at 512².

For each bench case, one ``auto_reconstruct`` is run with the solvers' per-iteration relative
change recorded (FISTA: ``||c_k - c_{k-1}|| / ||c_k||`` of the DCT coefficients, per continuation
stage; ADMM: ``||x_k - x_{k-1}|| / ||x_k||`` of the image). Each solver call prints its label
(held-out path, held-out DCT + TV, refit), the relative change at a few iterations, and for FISTA
the change at the end of every stage; ``obj`` is the relative change of the objective per iteration
(FISTA: ``1/2 ||A D^T c - y||² + λ_k ||w ∘ c||_1`` at the stage's λ; ADMM: ``1/2 ||A x - y||² +
λ_tv TV(x) + λ ||w ∘ D x||_1``, normalised heights) at the same iterations.

    OMP_NUM_THREADS=1 python research/recon27/auto_timing_convergence.py --maps PTO --fractions 0.1
"""
import argparse
import math

import numpy as np

from afmscan.bench.recon_cases import sampled_cases
from afmscan.bench.recon_images import CALIBRATION, default_image_paths, discover_images, prepare_images
from afmscan.recon import _admm_kernel, dct_bp, tv
from afmscan.recon import auto as auto_mod
from afmscan.recon.operators import dct2, gradient, idct2

ap = argparse.ArgumentParser()
ap.add_argument("--maps", default=",".join(CALIBRATION))
ap.add_argument("--size", type=int, default=512)
ap.add_argument("--fractions", default="0.1,0.15,0.2")
ap.add_argument("--patterns", default="mupath,random")
ap.add_argument("--tols", default="1e-4,1e-3", help="print the iterations a per-stage stop at each would save")
a = ap.parse_args()
tols = [float(t) for t in a.tols.split(",")]

traces = []
_fista, _tvfit, _post, _admm = dct_bp._fista, tv._fit, _admm_kernel.post_kernel, tv.admm
_kern = dct_bp._kernels


def fista(op, y, lam, w, n_iter, n_stages, *args, **kw):
    traces.append({"solver": "fista", "n_iter": n_iter, "n_stages": n_stages,
                   "warm": kw.get("x0") is not None, "it": [], "obj": [], "op": op, "y": y})
    return _fista(op, y, lam, w, n_iter, n_stages, *args, **kw)


class Rec:
    def __init__(self, k):
        self.k = k

    def fista_step(self, g, c, z, thr, beta):
        d2, c2 = self.k.fista_step(g, c, z, thr, beta)
        t = traces[-1]
        t["it"].append((float(thr.max()), math.sqrt(d2 / c2) if c2 > 0 else np.inf))
        r = t["op"].forward(idct2(c).astype(np.float64)) - t["y"]
        t["obj"].append(0.5 * float(r @ r) + float(np.sum(thr * np.abs(c), dtype=np.float64)))
        return d2, c2


def tvfit(op, **kw):
    traces.append({"solver": "admm", "n_iter": kw.get("n_iter"), "warm": kw.get("x0") is not None,
                   "it": [], "obj": []})
    return _tvfit(op, **kw)


def admm(y, op, shape, **kw):
    traces[-1].update(op=op, y=np.asarray(y, np.float64), kw=kw)
    return _admm(y, op, shape, **kw)


def post(*args):
    dx2, nx2 = _post(*args)
    t = traces[-1]
    t["it"].append((0.0, math.sqrt(dx2 / nx2) if nx2 > 0 else np.inf))
    x = np.asarray(args[0], np.float64)
    kw = t["kw"]
    r = t["op"].forward(x) - t["y"]
    g = gradient(x, kw["direction"])
    tv_ = np.sum(np.sqrt(sum(gi * gi for gi in g)))
    t["obj"].append(0.5 * float(r @ r) + kw["lam_tv"] * float(tv_)
                    + kw["lam_dct"] * float(np.sum(kw["w"] * np.abs(dct2(x)))))
    return dx2, nx2


dct_bp._fista = fista
dct_bp._kernels = lambda backend: Rec(_kern(backend))
tv._fit = tvfit
tv.admm = admm
_admm_kernel.post_kernel = post

images, _ = prepare_images(discover_images(default_image_paths()), [a.size])
images = [im for im in images if im["name"] in a.maps.split(",")]
for im, case, mask in sampled_cases(images, [float(f) for f in a.fractions.split(",")], a.patterns.split(",")):
    z = im["z"]
    r, c = np.nonzero(mask)
    traces.clear()
    res = auto_mod.auto_reconstruct(z[mask], r, c, z.shape)
    print(f"== {case['image']} {case['pattern']} {case['fraction']:.2f}: chose {res.method}")
    for t in traces:
        rel = [e[1] for e in t["it"]]
        n = len(rel)
        ob = np.array(t["obj"])
        dob = np.r_[np.inf, np.abs(np.diff(ob)) / np.abs(ob[1:])]
        if t["solver"] == "admm":
            pick = [i for i in (9, 19, 29, 39, 49, 59, n - 1) if i < n]
            save = {tol: next((n - 1 - i for i in range(20, n) if rel[i] <= tol), 0) for tol in tols}
            print(f"  admm warm={t['warm']} ran {n}/{t['n_iter']}: " +
                  " ".join(f"{i + 1}:{rel[i]:.1e}" for i in sorted(set(pick))) +
                  "  saved at tol " + " ".join(f"{k:g}:{v}" for k, v in save.items()) +
                  "\n    obj: " + " ".join(f"{i + 1}:{dob[i]:.1e}" for i in sorted(set(pick))))
        else:
            per = n_it = t["n_iter"] // t["n_stages"]
            ends = []
            for s in range(t["n_stages"]):
                i = min(n, (s + 1) * per + (0 if s < t["n_stages"] - 1 else t["n_iter"] - n_it * t["n_stages"])) - 1
                if i >= 0 and i < n and (not ends or ends[-1][0] != i):
                    ends.append((i, rel[i]))
            thr = [e[0] for e in t["it"]]
            stage_end = [i for i in range(n) if i == n - 1 or thr[i + 1] != thr[i]]
            stage_start = [0] + [i + 1 for i in stage_end[:-1]]
            save = {tol: sum(next((s1 - i for i in range(s0, s1 + 1) if rel[i] <= tol), 0)
                             for s0, s1 in zip(stage_start, stage_end)) for tol in tols}
            print(f"  fista warm={t['warm']} ran {n}/{t['n_iter']} ({t['n_stages']} stages), "
                  "stage ends: " + " ".join(f"{i + 1}:{r_:.1e}" for i, r_ in ends) +
                  "  saved by a per-stage stop at tol " + " ".join(f"{k:g}:{v}" for k, v in save.items()) +
                  "\n    obj at stage ends: " + " ".join(f"{i + 1}:{dob[i]:.1e}" for i, _ in ends))
