"""Each error source of the calibrated profile alone, on the realistic CS-20NG (512², 10 % μ-paths, 1 Hz),
scored as the instrument scores (against a simulated 1 Hz reference raster of the same instrument)."""
import sys
from dataclasses import replace
from afmscan.imaging import image_specimen
from afmscan.sim.specimens import cs20ng_specimen
from afmscan.sim.instrument import load_instrument
from afmscan.sim.reference_raster import simulate_reference_raster
from afmscan.recon.reference_level import level_reference_raster
from afmscan.recon.instrument_score import score_as_instrument

spec = cs20ng_specimen()
cal = load_instrument()
ideal = load_instrument("ideal")
seed = int(sys.argv[1]) if len(sys.argv) > 1 else 0
only = sys.argv[2].split(",") if len(sys.argv) > 2 else None

def variant(name):
    if name == "ideal":
        return ideal
    if name == "all":
        return cal
    if name == "timing":
        return replace(ideal, timing=cal.timing)
    if name == "zloop":
        return replace(ideal, timing=replace(ideal.timing, z_bandwidth_Hz=cal.timing.z_bandwidth_Hz))
    if name == "descent":
        return replace(ideal, timing=replace(ideal.timing, z_descent_max_m_per_s=cal.timing.z_descent_max_m_per_s))
    groups = {"tip": ("tip",), "noise": ("z_noise",), "drift": ("z_drift",), "slope": ("path_slope",),
              "engage": ("engage",), "xydrift": ("xy_drift",)}
    return replace(ideal, z=cal.z.only(*groups[name]))

names = only or ["ideal", "timing", "zloop", "descent", "tip", "noise", "drift", "slope", "engage", "xydrift", "all"]
for name in names:
    inst = variant(name)
    # the product's own run and scoring (path referencing on for every variant, so that they compare),
    # with the authors' reconstruction, basis pursuit in the DCT
    run = image_specimen(spec, pattern="mupath", fraction=0.1, seed=seed, instrument=inst, recon="bp", path_reference="max")
    a = run.report["as_instrument"]
    z = run.specimen_z_m
    ref = simulate_reference_raster(z, run.size_m, 4e-5, timing=inst.timing, z_errors=inst.z, seed=seed + 100)
    ref2 = simulate_reference_raster(z, run.size_m, 4e-5, timing=inst.timing, z_errors=inst.z, seed=seed + 200)
    rr = score_as_instrument(ref, level_reference_raster(ref2)[0])
    cs, ras = a["reconstruction"], a["equal_time_raster"]
    print(f"{name:8s} CS {cs['psnr_db']:6.2f}/{cs['ssim']:.3f}  raster@{run.report['equal_time_raster']['line_rate_Hz']:.1f}Hz "
          f"{ras['psnr_db']:6.2f}/{ras['ssim']:.3f}  gain {a['gain_db']:+6.2f}  rr {rr['psnr_db']:6.2f}/{rr['ssim']:.3f}"
          f"  truth CS {run.report['reconstruction']['psnr_db']:.2f} raster {run.report['equal_time_raster']['psnr_db']:.2f}"
          f" time {run.report['times_s']['total']:.2f}", flush=True)
