"""Variants of the rule (alpha, floor g0, sigma, first share, rounds, lag) on the four calibration maps, ideal
sampling at pixel centres, 512^2, 10 %, reconstruction auto. Usage: python research/adaptive18/tune_proto.py "" "alpha=1" ...
Output of the run quoted in docs/adaptive.md: tune_proto.out."""
import sys, time, numpy as np
sys.path.insert(0, 'research/adaptive18')
from proto import select, coarse_estimate, activity
from afmscan.bench.recon_bench import prepare_images, discover_images
from afmscan.plan.patterns import mupaths
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics

def run(z, frac, L=51, first=0.4, nround=4, alpha=2.0, g0=0.5, sigma=2.0, seed=0, lag=0):
    H, W = z.shape
    n_seg = int(round(frac * H * W / L))
    rng = np.random.default_rng(seed)
    m = np.zeros((H, W), bool)
    n1 = int(round(first * n_seg))
    masks = []
    if lag:   # the first share in two a priori rounds
        a = n1 // 2
        _, m = select(m, np.ones((H, W)), a, L, alpha, rng=rng); masks.append(m.copy())
        _, m = select(m, np.ones((H, W)), n1 - a, L, alpha, rng=rng); masks.append(m.copy())
    else:
        _, m = select(m, np.ones((H, W)), n1, L, alpha, rng=rng); masks.append(m.copy())
    left = n_seg - n1
    per = int(np.ceil(left / nround))
    while left > 0:
        k = min(per, left)
        known = masks[-1 - lag]
        r, c = np.nonzero(known)
        est = coarse_estimate(z[r, c], r.astype(float), c.astype(float), (H, W))
        act = activity(est, sigma, g0)
        _, m = select(m, act, k, L, alpha, rng=rng); masks.append(m.copy())
        left -= k
    return m

names = ['SBS-PMMA_topo_fwd_m.npy','grid_topo_fwd_m.npy','gold111_stm_Z_fwd_m.npy','PTO_height_m.npy']
ims, _ = prepare_images(discover_images([f'/work/shared/data/afm/{n}' for n in names]), [512])
configs = [eval('dict(' + a + ')') for a in sys.argv[1:]]
meth = 'auto'
for kw in configs:
    frac = kw.pop('frac', 0.1)
    res = []
    for im in ims:
        z = im['z']
        m = run(z, frac, **kw)
        r, c = np.nonzero(m)
        q = image_metrics(z, reconstruct(z[r, c], r, c, z.shape, method=meth))
        res.append((q['psnr_db'], q['ssim']))
    res = np.array(res)
    print(kw, frac, ' '.join(f"{p:.2f}/{s:.3f}" for p, s in res), f"mean {res[:,0].mean():.2f}", flush=True)
