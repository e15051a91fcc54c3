"""Issue 26 exploration: the calibrated instrument on the realistic CS-20NG, scored as the instrument scores."""
import sys, time
import numpy as np
from afmscan.imaging import image_specimen
from afmscan.sim.specimens import cs20ng_specimen
from afmscan.sim.instrument import load_instrument
from afmscan.sim.reference_raster import simulate_reference_raster
from afmscan.recon.reference_level import reference_mupaths, level_reference_raster
from afmscan.recon.instrument_score import score_as_instrument
from afmscan.recon.api import reconstruct

spec = cs20ng_specimen()
inst = load_instrument(sys.argv[1] if len(sys.argv) > 1 else None)
seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
t = time.time()
run = image_specimen(spec, "mupath", 0.1, seed=seed, instrument=inst, recon="auto")
print("run", round(time.time() - t, 1), "s", {k: round(v, 2) for k, v in run.report["times_s"].items()})
z = run.specimen_z_m
ref = simulate_reference_raster(z, run.size_m, 4e-5, timing=inst.timing, z_errors=inst.z, seed=seed + 100)
ref2 = simulate_reference_raster(z, run.size_m, 4e-5, timing=inst.timing, z_errors=inst.z, seed=seed + 200)
print("raster vs raster", {k: v for k, v in score_as_instrument(ref, level_reference_raster(ref2)[0]).items() if k in ("psnr_db", "ssim", "shift_px")})
s = run.scan.samples
hp = reference_mupaths(s["height_m"], s["t_s"], s["target"].astype(int))
img = reconstruct(hp, s["row"], s["col"], z.shape, method="auto")
for w in (None, 0.3e-9, 1e-9, 2e-9):
    r = score_as_instrument(ref, img, rof_weight_m=w)
    print("cs rof", w, round(r["psnr_db"], 2), round(r["ssim"], 3), r["shift_px"])
r = score_as_instrument(ref, run.reconstruction_m)
print("cs raw samples", round(r["psnr_db"], 2), round(r["ssim"], 3))
ras = level_reference_raster(run.raster.image_m)[0]
r = score_as_instrument(ref, ras)
print("raster equal-time", round(run.report["equal_time_raster"]["line_rate_Hz"], 2), "Hz", round(r["psnr_db"], 2), round(r["ssim"], 3))
print("truth: cs", round(run.report["reconstruction"]["psnr_db"], 2), "raster", round(run.report["equal_time_raster"]["psnr_db"], 2))
