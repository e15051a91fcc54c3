"""Where the per-path offset estimate's error comes from (issue 27, per-path offsets).

For each map and seed of ``afmscan bench offsets`` (same mask, same injection): the recovered share of
lost PSNR with the joint estimate, with the true slopes or the true offsets put back in place of the
estimated ones, with both true, and with an oracle estimator that knows the true map's second-order
statistics (the generalised least-squares / kriging estimate of offsets and slopes under a Gaussian
image prior whose covariance is the true map's own autocovariance, and the true prior variances of
the offsets and slopes). Per path: the offset error against the path's isolation (overlapping paths
within ``MAX_GAP_PX`` rows) and its distance to the border.

    python research/recon27/offsets_diagnosis.py [--maps PTO,gold111_stm_Z] [--seeds 0,1,2] [--size 256]
        [--fraction 0.1] [--oracle] [--smoothings 0.03,0.1,0.3]
        [--edge 1:1,2:0.3 --edge-mode along --edge-floor 0.1 [--edge-refactor]]

``--edge n:k,...``: the joint estimate with an edge-aware thin-plate term (``path_offsets._joint``'s
``n_irls = n`` reweightings, Huber threshold ``edge_k = k`` robust sds of the curvatures), at each weight of
``--smoothings`` (default the fixed 0.1), as ``edge<n>:<k>@<weight>``; the CPU time of each in ``t_...``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from threadpoolctl import threadpool_limits

from afmscan.bench.offsets_bench import case_samples
from afmscan.bench.recon_bench import case_seed, default_image_paths, discover_images, prepare_images
from afmscan.recon import path_offsets as po
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics


def setup(z, fraction, seed, offset_rms_m=2e-9, slope_rms_m_per_px=1e-10):
    """The bench's case (afmscan.bench.offsets_bench.case_samples), positions as floats."""
    rows, cols, v, g, s, a, b = case_samples(z, fraction, seed, offset_rms_m, slope_rms_m_per_px)
    return rows.astype(float), cols.astype(float), v, g, s, a, b


def acov_true(z):
    """Biased (positive semi-definite) autocovariance of the mean-removed map, lags -(h-1)..h-1."""
    h, w = z.shape
    zc = z - z.mean()
    F = np.fft.rfft2(zc, (2 * h, 2 * w))
    ac = np.fft.irfft2(np.abs(F) ** 2, (2 * h, 2 * w)) / (h * w)
    return ac   # index [dr % 2h, dc % 2w]


def oracle_theta(z, rows, cols, v, g, s, sa, sb, nugget_rel=1e-4):
    """GLS of offsets and slopes under the true map's covariance (kriging oracle)."""
    h, w = z.shape
    ac = acov_true(z)
    ri, ci = rows.astype(int), cols.astype(int)
    Sig = ac[(ri[:, None] - ri[None, :]) % (2 * h), (ci[:, None] - ci[None, :]) % (2 * w)]
    Sig[np.diag_indices_from(Sig)] += nugget_rel * ac[0, 0]
    P = int(g.max()) + 1
    n = v.size
    B = np.zeros((n, 2 * P))
    B[np.arange(n), g] = 1.0
    B[np.arange(n), P + g] = s
    cf = cho_factor(Sig, lower=True, check_finite=False)
    SiB = cho_solve(cf, B, check_finite=False)
    Siv = cho_solve(cf, v - v.mean(), check_finite=False)
    H = B.T @ SiB + np.diag(np.concatenate([np.full(P, 1 / sa ** 2), np.full(P, 1 / sb ** 2)]))
    return np.linalg.solve(H, B.T @ Siv)


def psnr(z, im):
    return image_metrics(z, im)["psnr_db"]


def isolation(rows, cols, g, D):
    """Per path: number of overlapping paths within D rows, nearest such row gap, distance to border."""
    P = int(g.max()) + 1
    r = np.array([rows[g == p].mean() for p in range(P)])
    lo = np.array([cols[g == p].min() for p in range(P)])
    hi = np.array([cols[g == p].max() for p in range(P)])
    dr = np.abs(r[:, None] - r[None, :])
    ov = (np.minimum(hi[:, None], hi[None, :]) - np.maximum(lo[:, None], lo[None, :])) >= 2
    near = ov & (dr >= 0.5) & (dr <= D + 0.5)
    nn = np.where(ov & (dr >= 0.5), dr, np.inf).min(1)
    return near.sum(1), nn, r, lo, hi


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", default="PTO,gold111_stm_Z")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--fraction", type=float, default=0.1)
    ap.add_argument("--oracle", action="store_true")
    ap.add_argument("--smoothings", default="")
    ap.add_argument("--json", default=None)
    ap.add_argument("--edge", default="")
    ap.add_argument("--edge-mode", default="along")
    ap.add_argument("--edge-floor", type=float, default=0.1)
    ap.add_argument("--edge-scale", default="mad")
    ap.add_argument("--edge-refactor", action="store_true")
    args = ap.parse_args()
    names = args.maps.split(",")
    paths = [p for p in discover_images(default_image_paths()) if any(p.stem.startswith(nm) for nm in names)]
    images, _ = prepare_images(paths, (args.size,))
    out = []
    for im in images:
        if im["name"] not in names:
            continue
        z = im["z"]
        shape = z.shape
        for sd in [int(x) for x in args.seeds.split(",")]:
            seed = case_seed(im["name"], sd)
            rows, cols, v, g, s, a, b = setup(z, args.fraction, seed)
            vo = v + a[g] + b[g] * s
            ok = np.ones(a.size, bool)
            red = po._Reduced(vo, rows, cols, shape, g, ok, po.SMOOTHING, "bilinear")
            P = a.size
            th_true = red.gauge(np.concatenate([a, b]))

            def rec(th):
                corr = red.B(red.gauge(th))
                return psnr(z, reconstruct(vo - corr, rows, cols, shape, method="tps"))

            clean = psnr(z, reconstruct(v, rows, cols, shape, method="tps"))
            bad = psnr(z, reconstruct(vo, rows, cols, shape, method="tps"))
            lost = clean - bad
            ae, be, info = po._joint(vo, rows, cols, shape, g, s, ok, True, po.MAX_GAP_PX)
            th_e = red.gauge(np.concatenate([ae, be]))
            row = {"name": im["name"], "seed": sd, "clean": clean, "bad": bad, "lost": lost,
                   "prior_sd_a_nm": 1e9 * info["offset_prior_sd_m"],
                   "prior_sd_b_nm": 1e9 * info["slope_prior_sd_m_per_px"],
                   "sigma_nm": 1e9 * info["sigma_m"]}
            cases = {"joint": th_e,
                     "est_a+true_b": np.concatenate([th_e[:P], th_true[P:]]),
                     "true_a+est_b": np.concatenate([th_true[:P], th_e[P:]]),
                     "est_a+zero_b": np.concatenate([th_e[:P], np.zeros(P)]),
                     "true_a+zero_b": np.concatenate([th_true[:P], np.zeros(P)]),
                     "true": th_true}
            # joint with the true prior sds
            pri = dict(info, offset_prior_sd_m=2e-9, slope_prior_sd_m_per_px=1e-10)
            a2, b2, i2 = po._joint(vo, rows, cols, shape, g, s, ok, True, po.MAX_GAP_PX, priors=pri)
            cases["joint_true_priors"] = red.gauge(np.concatenate([a2, b2]))
            a3, b3, _ = po._joint(vo, rows, cols, shape, g, s, ok, False, po.MAX_GAP_PX)
            cases["joint_offsets_only"] = red.gauge(np.concatenate([a3, b3]))
            for sm in [float(x) for x in args.smoothings.split(",") if x]:
                a4, b4, _ = po._joint(vo, rows, cols, shape, g, s, ok, True, po.MAX_GAP_PX, smoothing=sm)
                cases[f"joint_sm{sm:g}"] = red.gauge(np.concatenate([a4, b4]))
            for var in [x for x in args.edge.split(",") if x]:
                n_irls, k = var.split(":")
                for sm in [float(x) for x in args.smoothings.split(",") if x] or [po.JOINT_SMOOTHING]:
                    t0 = time.process_time()
                    a5, b5, i5 = po._joint(vo, rows, cols, shape, g, s, ok, True, po.MAX_GAP_PX, smoothing=sm,
                                           n_irls=int(n_irls), edge_k=float(k), edge_mode=args.edge_mode,
                                           edge_floor=args.edge_floor, edge_scale=args.edge_scale,
                                           edge_refactor=args.edge_refactor)
                    cases[f"edge{var}@{sm:g}"] = red.gauge(np.concatenate([a5, b5]))
                    row[f"t_edge{var}@{sm:g}"] = time.process_time() - t0
                    row[f"cg_edge{var}@{sm:g}"] = i5.get("n_cg_irls")
            if args.oracle:
                with threadpool_limits(1):
                    cases["oracle_gp"] = red.gauge(oracle_theta(z, rows, cols, vo, g, s, 2e-9, 1e-10))
            for k, th in cases.items():
                pk = rec(th)
                ea = th[:P] - th_true[:P]
                eb = th[P:] - th_true[P:]
                # rms error of the corrections at the samples
                ec = red.B(th) - red.B(th_true)
                row[k] = {"rec": (pk - bad) / lost if lost > 0 else None, "psnr": pk,
                          "err_a_nm": 1e9 * float(np.sqrt(np.mean(ea ** 2))),
                          "err_b_pm": 1e12 * float(np.sqrt(np.mean(eb ** 2))),
                          "err_corr_nm": 1e9 * float(np.sqrt(np.mean(ec ** 2)))}
            # per-path isolation
            nnear, nn, r, lo, hi = isolation(rows, cols, g, po.MAX_GAP_PX)
            ea = np.abs(th_e[:P] - th_true[:P])
            border = (r < 13) | (r > shape[0] - 14)
            iso = nnear == 0
            row["paths"] = {"n": P, "isolated": int(iso.sum()), "border": int(border.sum()),
                            "err_isolated_nm": 1e9 * float(np.sqrt(np.mean(ea[iso] ** 2))) if iso.any() else None,
                            "err_linked_nm": 1e9 * float(np.sqrt(np.mean(ea[~iso] ** 2))),
                            "err_border_nm": 1e9 * float(np.sqrt(np.mean(ea[border] ** 2))) if border.any() else None,
                            "err_inner_nm": 1e9 * float(np.sqrt(np.mean(ea[~border] ** 2))),
                            "corr_err_vs_nn": float(np.corrcoef(ea[np.isfinite(nn)], nn[np.isfinite(nn)])[0, 1]),
                            "err_by_nnear": {int(k): 1e9 * float(np.sqrt(np.mean(ea[np.minimum(nnear, 6) == k] ** 2)))
                                             for k in np.unique(np.minimum(nnear, 6))}}
            print(json.dumps(row, default=float), flush=True)
            out.append(row)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, default=float, indent=1)


if __name__ == "__main__":
    main()
