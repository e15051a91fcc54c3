"""Raster against raster on the calibrated instrument: the simulated 1 Hz reference twice (two seeds),
scored by the protocol, and the flat-top scatter of one (the data: 23.5 +- 1 dB, SSIM 0.71 +- 0.03,
flat noise 0.32 nm)."""
import sys
from dataclasses import replace
import numpy as np
from afmscan.sim.specimens import cs20ng_specimen
from afmscan.sim.instrument import load_instrument
from afmscan.sim.reference_raster import simulate_reference_raster
from afmscan.recon.reference_level import level_reference_raster
from afmscan.recon.instrument_score import score_as_instrument
from afmscan.io.level import level_plane

spec = cs20ng_specimen()
z = level_plane(spec.z_m)
cal = load_instrument()
for arg in sys.argv[1:] or ["z_noise_m_rms=6e-10"]:
    kv = dict(p.split("=") for p in arg.split(";"))
    ze = replace(cal.z, **{k: float(v) for k, v in kv.items() if hasattr(cal.z, k)})
    tm = replace(cal.timing, **{k: float(v) for k, v in kv.items() if hasattr(cal.timing, k)})
    out = []
    for seed in (0, 1):
        a = simulate_reference_raster(z, (5e-6, 5e-6), 4e-5, timing=tm, z_errors=ze, seed=10 + seed, start_s=-512)
        b = simulate_reference_raster(z, (5e-6, 5e-6), 4e-5, timing=tm, z_errors=ze, seed=20 + seed, start_s=0)
        r = score_as_instrument(a, level_reference_raster(b)[0])
        la = level_reference_raster(a)[0]
        flat = z > -1e-9
        resid = la - np.median(la[flat])
        out.append((r["psnr_db"], r["ssim"], float(np.std(resid[flat]))))
    o = np.array(out)
    print(arg, "rr %.2f dB / %.3f, flat scatter %.2f nm" % (o[:, 0].mean(), o[:, 1].mean(), o[:, 2].mean() * 1e9), flush=True)
