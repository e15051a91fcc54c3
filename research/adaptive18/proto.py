"""Prototype: ideal pixel-centre sampling, fixed vs spread vs adaptive μ-paths."""
import sys, time, numpy as np
from scipy import ndimage
from afmscan.bench.recon_bench import prepare_images, discover_images
from afmscan.plan.patterns import mupaths
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics

def segment_dist_update(d, r, c0, L, R):
    H, W = d.shape
    r0, r1 = max(0, r - R), min(H, r + R + 1)
    q0, q1 = max(0, c0 - R), min(W, c0 + L + R)
    rr = np.arange(r0, r1)[:, None] - r
    cc = np.arange(q0, q1)[None, :]
    dc = np.maximum(0, np.maximum(c0 - cc, cc - (c0 + L - 1)))
    dist = np.sqrt(rr**2 + dc**2)
    np.minimum(d[r0:r1, q0:q1], dist, out=d[r0:r1, q0:q1])
    return r0, r1

def select(measured, act, n, L, alpha=2.0, dcap=None, rng=None):
    """Greedy: n segments maximising sum over path of act * d^alpha; d updated after each pick."""
    H, W = measured.shape
    m = measured.copy()
    d = ndimage.distance_transform_edt(~m) if m.any() else np.full((H, W), float(max(H, W)))
    if dcap is None: dcap = float(max(H, W))
    def info(rows):
        return act[rows] * np.minimum(d[rows], dcap) ** alpha
    I = info(slice(None))
    if rng is not None:
        I = I * (1 + 1e-6 * rng.random(I.shape))
    def scores(rows):
        I_ = I[rows]; m_ = m[rows]
        cs = np.concatenate([np.zeros((I_.shape[0], 1)), np.cumsum(I_, 1)], 1)
        cm = np.concatenate([np.zeros((I_.shape[0], 1), int), np.cumsum(m_, 1)], 1)
        s = cs[:, L:] - cs[:, :-L]
        ok = (cm[:, L:] - cm[:, :-L]) == 0
        return np.where(ok, s, -np.inf)
    S = scores(slice(None))
    segs = []
    for k in range(n):
        idx = int(np.argmax(S)); r, c0 = divmod(idx, S.shape[1])
        if not np.isfinite(S[r, c0]): break
        segs.append((r, c0, L))
        m[r, c0:c0 + L] = True
        R = int(np.ceil(min(d.max(), dcap))) + 1
        r0, r1 = segment_dist_update(d, r, c0, L, R)
        I[r0:r1] = act[r0:r1] * np.minimum(d[r0:r1], dcap) ** alpha
        S[r0:r1] = scores(slice(r0, r1))
    return np.array(segs, np.int64).reshape(-1, 3), m

def coarse_estimate(z_vals, rows, cols, shape):
    H, W = shape
    img = reconstruct(z_vals, (rows - 0.5) / 2, (cols - 0.5) / 2, (H // 2, W // 2), method='tps', tol=1e-4)
    return ndimage.zoom(img, 2, order=1)

def activity(est, sigma=2.0, g0=0.5):
    g = ndimage.gaussian_gradient_magnitude(est, sigma)
    return g / max(g.mean(), 1e-30) + g0

def run(z, frac, mode, L=51, first=0.4, nround=4, alpha=2.0, g0=0.5, sigma=2.0, seed=0):
    H, W = z.shape
    n_seg = int(round(frac * H * W / L))
    if mode == 'fixed':
        mask, segs = mupaths((H, W), frac, L, seed)
        return mask
    rng = np.random.default_rng(seed)
    m = np.zeros((H, W), bool)
    if mode == 'spread':
        segs, m = select(m, np.ones((H, W)), n_seg, L, alpha, rng=rng)
        return m
    n1 = int(round(first * n_seg))
    segs, m = select(m, np.ones((H, W)), n1, L, alpha, rng=rng)
    left = n_seg - n1
    per = int(np.ceil(left / nround))
    while left > 0:
        k = min(per, left)
        r, c = np.nonzero(m)
        est = coarse_estimate(z[r, c], r.astype(float), c.astype(float), (H, W))
        act = activity(est, sigma, g0)
        segs, m = select(m, act, k, L, alpha, rng=rng)
        left -= k
    return m

if __name__ == '__main__':
    names = sys.argv[1].split(',')
    modes = sys.argv[2].split(',')
    kw = eval('dict(' + (sys.argv[3] if len(sys.argv) > 3 else '') + ')')
    meth = kw.pop('meth', 'auto'); frac = kw.pop('frac', 0.1)
    ims, _ = prepare_images(discover_images([f'/work/shared/data/afm/{n}' for n in names]), [512])
    for im in ims:
        z = im['z']
        out = []
        for mode in modes:
            t = time.perf_counter()
            m = run(z, frac, mode, **kw)
            ts = time.perf_counter() - t
            r, c = np.nonzero(m)
            img = reconstruct(z[r, c], r, c, z.shape, method=meth)
            q = image_metrics(z, img)
            out.append(f"{mode}: {q['psnr_db']:.2f} dB {q['ssim']:.3f} ({m.mean():.4f}, {ts:.1f}s)")
        print(im['name'], ' | '.join(out), flush=True)
