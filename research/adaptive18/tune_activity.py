"""Variants (usage: python research/adaptive18/tune_activity.py "kind='grad'" ...; output tune_activity.out): variants of the activity on the calibration maps, ideal sampling, pipelined (lag 1)."""
import sys, numpy as np
from scipy import ndimage
from afmscan.bench.recon_bench import prepare_images, discover_images
from afmscan.plan.adaptive import select_mupaths, round_schedule
from afmscan.sim.adaptive_scan import fast_estimate
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics

def act_map(est, kind, sigma, floor, beta):
    if kind == 'flat':
        return np.ones_like(est)
    if kind == 'grad':
        g = ndimage.gaussian_gradient_magnitude(est, sigma)
    elif kind == 'std':
        m = ndimage.uniform_filter(est, 2 * int(sigma) + 1); m2 = ndimage.uniform_filter(est ** 2, 2 * int(sigma) + 1)
        g = np.sqrt(np.maximum(m2 - m * m, 0))
    elif kind == 'lap':
        g = np.abs(ndimage.gaussian_laplace(est, sigma))
    elif kind == 'gradlap':
        g = ndimage.gaussian_gradient_magnitude(est, sigma); l = np.abs(ndimage.gaussian_laplace(est, sigma))
        g = g / g.mean() + l / l.mean()
    g = g / g.mean()
    return g ** beta + floor if kind != 'flat' else np.ones_like(est)

def run(z, frac, L=51, kind='grad', sigma=2.0, floor=0.5, beta=1.0, alpha=2.0, first=0.4, rsize=0.15, seed=0):
    H, W = z.shape
    n = int(round(frac * H * W / L))
    counts = round_schedule(n, first, rsize, True)
    m = np.zeros((H, W), bool); masks = []
    for k, c in enumerate(counts):
        if k < 2:
            act = np.ones((H, W))
        else:
            known = masks[k - 2]; r, cc = np.nonzero(known)
            est = fast_estimate(z[r, cc], r, cc, (H, W))
            act = act_map(est, kind, sigma, floor, beta)
        segs = select_mupaths(m, act, c, L, alpha=alpha, seed=[seed, k])
        for r, c0, l in segs: m[r, c0:c0 + l] = True
        masks.append(m.copy())
    return m

names = ['SBS-PMMA_topo_fwd_m.npy','grid_topo_fwd_m.npy','gold111_stm_Z_fwd_m.npy','PTO_height_m.npy']
ims, _ = prepare_images(discover_images([f'/work/shared/data/afm/{n}' for n in names]), [512])
for a in sys.argv[1:]:
    kw = eval('dict(' + a + ')'); frac = kw.pop('frac', 0.1)
    res = []
    for im in ims:
        z = im['z']; m = run(z, frac, **kw); r, c = np.nonzero(m)
        q = image_metrics(z, reconstruct(z[r, c], r, c, z.shape))
        res.append((q['psnr_db'], q['ssim']))
    res = np.array(res)
    print(a, frac, ' '.join(f"{p:.2f}/{s:.3f}" for p, s in res), f"mean {res[:,0].mean():.2f}", flush=True)
