"""Issue 27, "more samples, worse image" on continuous paths: PSNR against the specimen at 10 %
and 20 % per pattern, with the factors separated.

    (a) ideal   the planned path sampled exactly (no stage, no z loop, no noise): heights read
                bilinearly at the planned positions, binned per nearest pixel like the scan bins
                its samples, each recon method fixed;
    (b) tracked the path scanned on the simulated stage (image_specimen) on the instrument, the
                same fixed methods;
    (c) auto    what auto chose on the tracked data, and its PSNR.

The path pitch and the specimen's dominant period are printed with the aliasing flag of
afmscan.imaging.aliasing (what ``afmscan compare`` prints); the code before the flag existed runs
too (no pitch column). A Markdown table 10 % against 20 % ends the output.

    python research/recon27/continuous_paths.py [--shape 256] [--patterns spiral,rosette]
        [--methods bp,wbp,tps,biharmonic] [--instrument npxy100a-2019] [--factors a,b,c]
        [--specimen samples/cs20ng_grating_5um.png] [--fractions 0.1,0.2] [--no-z-drift] [--seed 0]
        [--z-off tip_radius_m,z_noise_m_rms,...] [--z-loop ideal] [--truth specimen|dilated]

``--z-off`` zeroes the named height-error sources of the instrument (fields of
afmscan.sim.z_errors.ZErrors; ``--no-z-drift`` is ``--z-off z_drift_m_per_s,z_drift_random_walk_m_per_sqrt_s``),
one ablation per run; ``--z-loop ideal`` an exact z loop; ``--truth dilated`` also scores the tracked images against the specimen as the
tip sees it (dilated by the instrument's tip radius), printed as ``vs dilated``.
"""
import argparse
import time
from dataclasses import replace

import numpy as np
from scipy import ndimage

from afmscan.imaging.run import LEVELLING, image_specimen
from afmscan.io import read_specimen
from afmscan.plan.paths import CONTINUOUS_PATTERNS, plan_path
from afmscan.recon.api import reconstruct
from afmscan.recon.metrics import image_metrics
from afmscan.sim.instrument import load_instrument
from afmscan.sim.specimens import tip_dilate

ap = argparse.ArgumentParser()
ap.add_argument("--specimen", default="samples/cs20ng_grating_5um.png")
ap.add_argument("--shape", type=int, default=256)
ap.add_argument("--patterns", default=",".join(CONTINUOUS_PATTERNS))
ap.add_argument("--fractions", default="0.1,0.2")
ap.add_argument("--methods", default="bp,wbp,tps,biharmonic")
ap.add_argument("--instrument", default=None)
ap.add_argument("--factors", default="a,b,c")
ap.add_argument("--line-rate", type=float, default=1.0)
ap.add_argument("--seed", type=int, default=0, help="seed of the tracked scans (disturbances, noise, z drift)")
ap.add_argument("--no-z-drift", action="store_true", help="the instrument without its z drift (ablation)")
ap.add_argument("--z-off", default="", help="comma-separated ZErrors fields set to 0 (ablation)")
ap.add_argument("--z-loop", choices=("instrument", "ideal"), default="instrument",
                help="ideal: the z loop follows the surface exactly (no bandwidth, no descent bound)")
ap.add_argument("--truth", choices=("specimen", "dilated"), default="specimen")
ap.add_argument("--path-drift", choices=("default", "on", "off"), default="default",
                help="the trace's z-drift correction (afmscan.recon.path_drift; gated): the library's default, on or off")
args = ap.parse_args()

instrument = args.instrument
z_off = [k for k in args.z_off.split(",") if k]
if args.no_z_drift:
    z_off += ["z_drift_m_per_s", "z_drift_random_walk_m_per_sqrt_s"]
if z_off or args.z_loop == "ideal":
    instrument = load_instrument(args.instrument)
    instrument = replace(instrument, z=replace(instrument.z, **{k: 0.0 for k in z_off}))
    if args.z_loop == "ideal":
        instrument = replace(instrument, timing=replace(instrument.timing, z_bandwidth_Hz=float("inf"),
                                                        z_descent_max_m_per_s=None))
    print(f"instrument {instrument.name} without {', '.join(z_off + (['z loop lag'] if args.z_loop == 'ideal' else []))}")
spec = read_specimen(args.specimen)
shape = (args.shape, args.shape)
spec = spec.resampled(shape) if spec.shape != shape else spec
z = LEVELLING["plane"](np.asarray(spec.z_m, float))
size = (spec.x_size_m, spec.y_size_m)
speed = 2 * size[0] * args.line_rate
fractions = [float(f) for f in args.fractions.split(",")]
methods = args.methods.split(",")
factors = set(args.factors.split(","))

try:
    from afmscan.imaging.aliasing import dominant_period, path_aliasing, path_pitch
    period = dominant_period(z, size)
except ImportError:                      # before the aliasing flag existed
    dominant_period = path_aliasing = path_pitch = None
    period = None
if period is not None:
    print(f"specimen dominant period {period['period_m'] * 1e9:.1f} nm at {period['angle_deg']:.0f} deg")


def ideal_samples(plan):
    dy, dx = plan.pixel_size_m
    r, c = plan.positions_m[:, 1] / dy, plan.positions_m[:, 0] / dx
    h = ndimage.map_coordinates(z, [r, c], order=1, mode="nearest")
    key = np.rint(r).astype(np.int64) * shape[1] + np.rint(c).astype(np.int64)
    n = np.bincount(key, minlength=z.size)
    hit = np.flatnonzero(n)
    mean = lambda v: np.bincount(key, weights=v, minlength=z.size)[hit] / n[hit]
    return mean(h), mean(r), mean(c)


drift_opt = {} if args.path_drift == "default" else {"path_drift": args.path_drift == "on"}
table = {}                 # (pattern, factor, method) -> {fraction: (psnr, aliasing)}
print("pattern fraction factor method psnr_db ssim extra")
for p in args.patterns.split(","):
    for f in fractions:
        plan = plan_path(shape, size, p, f, speed_m_per_s=speed)
        extra = f"param {plan.parameters}"
        flag = ""
        if path_pitch is not None:
            al = path_aliasing(path_pitch(plan.positions_m, plan.shape, plan.size_m), period)
            flag = f"{al['pitch_m'] * 1e9:.0f} nm" + (f" aliased ({al['reason']})" if al["aliased"] else "")
            extra += f" pitch {flag}"
        if "a" in factors:
            h, r, c = ideal_samples(plan)
            for m in methods:
                t0 = time.perf_counter()
                q = image_metrics(z, reconstruct(h, r, c, shape, method=m))
                table.setdefault((p, "ideal", m), {})[f] = (q["psnr_db"], flag)
                print(f"{p} {f:g} ideal {m} {q['psnr_db']:.2f} {q['ssim']:.3f} {time.perf_counter() - t0:.1f}s {extra}",
                      flush=True)
        runs = (methods if "b" in factors else []) + (["auto"] if "c" in factors else [])
        for m in runs:
            run = image_specimen(spec, pattern=p, fraction=f, controller="mpc", recon=m, line_rate_Hz=args.line_rate,
                                 seed=args.seed, shape=None, equal_time_raster=False, as_instrument=False,
                                 instrument=instrument, **drift_opt)
            rep = run.report
            vs_dil = ""
            if args.truth == "dilated":
                zi = instrument if instrument is not None else load_instrument(None)
                zi = load_instrument(zi) if isinstance(zi, str) else zi
                zd = tip_dilate(z, (size[1] / shape[0], size[0] / shape[1]), zi.z.tip_radius_m) \
                    if zi.z.tip_radius_m > 0 else z
                vs_dil = f" vs dilated {image_metrics(zd, run.reconstruction_m)['psnr_db']:.2f}"
            ch = rep["reconstruction"].get("choice", {}).get("method", "") if m == "auto" else ""
            pd = rep["reconstruction"].get("path_drift")
            if pd is not None:
                ch += ", drift " + ("removed" if pd["applied"] else "not removed")
            table.setdefault((p, "tracked", m), {})[f] = (rep["reconstruction"]["psnr_db"], flag + (f" [{ch}]" if ch else ""))
            print(f"{p} {f:g} tracked {m}{'->' + ch if ch else ''} {rep['reconstruction']['psnr_db']:.2f} "
                  f"{rep['reconstruction']['ssim']:.3f}{vs_dil} track {rep['tracking']['rms_m'] * 1e9:.1f} nm "
                  f"T {rep['times_s']['total']:.1f} s {extra}", flush=True)

lo, hi = fractions[0], fractions[-1]
print(f"\n| pattern | factor | method | PSNR {lo:g} [dB] | PSNR {hi:g} [dB] | change [dB] | pitch {lo:g} / {hi:g} (auto's choice) |")
print("|---|---|---|---|---|---|---|")
for (p, fac, m), d in table.items():
    if lo in d and hi in d:
        print(f"| {p} | {fac} | {m} | {d[lo][0]:.2f} | {d[hi][0]:.2f} | {d[hi][0] - d[lo][0]:+.2f} | {d[lo][1]} / {d[hi][1]} |")
