"""Issue 27: held-out score of auto's DCT + TV (ADMM) fit after 30 and 60 iterations, with the
default penalties (k = 1, :data:`afmscan.recon._admm.RHO_SCALE`) halved and doubled, relative to
400 iterations with the defaults (calibration maps, 512²).

    OMP_NUM_THREADS=1 python research/recon27/auto_timing_rho_probe.py
"""
import numpy as np
from afmscan.bench.recon_cases import case_mask, make_cases
from afmscan.bench.recon_images import default_image_paths, discover_images, prepare_images
from afmscan.recon import auto as A, tv, dct_bp
from afmscan.recon.noise import _default_weight_op, _scale_op
from afmscan.recon.offgrid import sample_operator
images, _ = prepare_images(discover_images(default_image_paths()), [512])
images = [im for im in images if im["name"] in ("PTO", "gold111_stm_Z", "SBS-PMMA")]
cases = make_cases(images, [0.1, 0.2], ["mupath", "random"], ["auto"])
zs = {im["name"]: im["z"] for im in images}
for case in cases:
    z = zs[case["image"]]; m = case_mask(z.shape, case); r, c = np.nonzero(m)
    op = sample_operator(z[m], r, c, z.shape, "bilinear")
    held, _ = A.holdout_split(op.rows, op.cols, A.HOLDOUT_FRACTION, 0)
    train, test = op.subset(~held), op.subset(held)
    best = {"err": np.inf, "x": None}
    def cb(lam, x):
        e = np.sqrt(np.mean((test.forward(x) - test.values) ** 2))
        if e < best["err"]: best.update(err=e, x=x)
        return False
    dct_bp._fit(train, weights="frequency", n_iter=80, n_stages=8, keep_stages=3, callback=cb)
    sc = lambda x: np.sqrt(np.mean((test.forward(x) - test.values) ** 2))
    ref = sc(tv._fit(train, mode="isotropic", lam_dct_on=True, n_iter=400, tol=0, x0=best["x"]))
    out = []
    for k in (0.5, 1.0, 2.0):
        for n in (30, 60):
            off, s = _scale_op(train); lam = _default_weight_op(train, s, None)
            rho = tuple(k * q * lam for q in (3.0, 10.0, 10.0))
            x = tv._fit(train, mode="isotropic", lam_dct_on=True, n_iter=n, tol=0, x0=best["x"], rho=rho)
            out.append(f"k{k}/{n}:{sc(x)/ref-1:+.1e}")
    print(case["image"], case["pattern"], case["fraction"], " ".join(out), flush=True)
