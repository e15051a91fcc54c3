"""Preview and lead measured on scans: tracking error RMS, lag, settling, image PSNR/SSIM and time,
per pattern, line rate and reference feed (none / preview / lead / preview+lead).

    python research/preview_feed.py [--patterns raster,lines,zigzag,spiral,mupath] [--rates 1,10]
                                    [--feeds none,preview,lead,preview+lead] [--fraction 0.1]
                                    [--specimen samples/cs20ng_grating_5um_256.gwy] [--size 5e-6]
                                    [--controller mpc] [--seeds 0]

One `image_specimen` run per cell (the default reconstruction, no equal-time raster). From the
run's trajectory (the scan state only; the raster's traces and retraces):

* ``rms``: tracking error RMS, setpoint minus measured position, 2-D (nm) -- the report's figure;
* ``lag``: the error's component along the reference's velocity over the speed squared,
  ``sum(e . v) / sum(|v|^2)``, in samples (40 us): how far behind the path the stage is;
* ``settle``: per scan segment (a trace of the raster, a mu-path/line ramp, the path), the time
  from its start until the 2-D error stays within 10 % of its largest deviation (at least 2 nm)
  from the segment's steady error (the median over its second half), the median over segments,
  in ms (the trajectory's resolution: the run's
  decimation times 40 us, printed);
* PSNR (dB) / SSIM of the reconstruction against the specimen, and the scan's total time (s).

The grid is the specimen's (256 px for the shipped grating). Wall time is absolute and the
machine was shared.
"""
import argparse
import time

import numpy as np

from afmscan.control import MPCConfig, design_controller
from afmscan.imaging.run import image_specimen
from afmscan.io.specimen import read_specimen
from afmscan.sim.reference_feed import ReferenceFeed
from afmscan.sim.scan import STATES
from afmscan.stage import npxy100a

FEEDS = {"none": ReferenceFeed(False, False), "preview": ReferenceFeed(True, False),
         "lead": ReferenceFeed(False, True), "preview+lead": ReferenceFeed(True, True)}
SCAN = STATES.index("scan")


def segments(t, state):
    """Start/stop indices of the runs of the scan state (a gap in t also cuts a segment)."""
    on = state == SCAN
    dt = np.median(np.diff(t))
    cut = np.r_[True, np.diff(t) > 1.5 * dt] | np.r_[True, ~on[:-1]]
    starts = np.flatnonzero(on & cut)
    out = []
    for s in starts:
        e = s + 1
        while e < len(on) and on[e] and not cut[e]:
            e += 1
        out.append((s, e))
    return out


def traces(t, r):
    """The raster's traces: runs where the x setpoint increases."""
    up = np.r_[np.diff(r[:, 0]) > 0, False]
    out, s = [], None
    for i, u in enumerate(up):
        if u and s is None:
            s = i
        elif not u and s is not None:
            out.append((s, i + 1))
            s = None
    return out


def measures(traj, Ts, raster):
    t, r, y = traj["t_s"], traj["setpoint_m"], traj["position_m"]
    segs = traces(t, r) if raster else segments(t, traj["state"])
    idx = np.concatenate([np.arange(a, b) for a, b in segs]) if raster else np.flatnonzero(traj["state"] == SCAN)
    e = r - y
    rms = float(np.sqrt(np.mean(np.sum(e[idx] ** 2, axis=1))))
    lag_num = lag_den = 0.0
    settle = []
    for a, b in (segments(t, np.full(len(t), SCAN)) if raster else segs):
        if b - a < 3:
            continue
        v = np.gradient(r[a:b], t[a:b], axis=0)
        lag_num += float(np.sum(e[a:b] * v))
        lag_den += float(np.sum(v * v))
    for a, b in segs:
        if b - a < 8:
            continue
        en = np.hypot(*e[a:b].T)
        steady = np.median(en[(b - a) // 2:])
        dev = np.abs(en - steady)
        out = np.flatnonzero(dev > max(2e-9, 0.1 * dev.max()))
        settle.append(0.0 if len(out) == 0 else t[a + min(out[-1] + 1, b - a - 1)] - t[a])
    lag = lag_num / lag_den / Ts if lag_den > 0 else float("nan")
    return rms, lag, float(np.median(settle)) if settle else float("nan"), len(segs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--patterns", default="raster,lines,zigzag,spiral,mupath")
    ap.add_argument("--rates", default="1,10")
    ap.add_argument("--feeds", default="none,preview,lead,preview+lead")
    ap.add_argument("--fraction", type=float, default=0.1)
    ap.add_argument("--specimen", default="samples/cs20ng_grating_5um_256.gwy")
    ap.add_argument("--size", type=float, default=None)
    ap.add_argument("--controller", default="mpc")
    ap.add_argument("--seeds", default="0")
    a = ap.parse_args()
    spec = read_specimen(a.specimen, size_m=a.size)
    model = npxy100a()
    ctrl = design_controller(model, MPCConfig())
    Ts = model.Ts_s
    print(f"specimen {a.specimen} {spec.shape}, fraction {a.fraction}, controller {a.controller}, default recon")
    for f in a.feeds.split(","):
        print(f"feed {f}: {FEEDS[f].summary(ctrl)}")
    print("| pattern | rate | seed | feed | track RMS (nm) | lag (samples) | settle (ms) | segments | PSNR (dB) | SSIM "
          "| time (s) | traj. step (us) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    t0 = time.time()
    for rate in (float(v) for v in a.rates.split(",")):
        for p in a.patterns.split(","):
            for seed in (int(s) for s in a.seeds.split(",")):
                for f in a.feeds.split(","):
                    run = image_specimen(spec, p, a.fraction, a.controller, line_rate_Hz=rate, seed=seed, model=model,
                                         stage_controller=ctrl, equal_time_raster=False, feed=FEEDS[f])
                    traj = run.scan.trajectory        # a raster run's own trajectory for the raster
                    rms, lag, settle, nseg = measures(traj, Ts, p == "raster")
                    step = float(np.median(np.diff(traj["t_s"]))) * 1e6
                    rc = run.report["reconstruction"]
                    print(f"| {p} | {rate:g} Hz | {seed} | {f} | {rms * 1e9:.3g} | {lag:.1f} | {settle * 1e3:.2f} | {nseg} "
                          f"| {rc['psnr_db']:.2f} | {rc['ssim']:.3f} | {run.report['times_s']['total']:.2f} "
                          f"| {step:.0f} |", flush=True)
    print(f"wall {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
