"""Preview and lead measured on scans: tracking error RMS, lag, settling, image PSNR/SSIM and time,
per pattern, line rate and reference feed (none / preview / lead / preview+lead).

    python research/preview_feed.py [--patterns raster,lines,zigzag,spiral,mupath] [--rates 1,10]
                                    [--feeds none,preview,lead,preview+lead] [--fraction 0.1]
                                    [--specimen samples/cs20ng_grating_5um_256.gwy] [--size 5e-6]
                                    [--controller mpc] [--seeds 0]

One `image_specimen` run per cell (the default reconstruction, no equal-time raster). From the
run's trajectory (the scan state only; the raster's traces and retraces):

* ``rms``: tracking error RMS, setpoint minus measured position, 2-D (nm), over the scan state
  (the report's figure for paths and target scans); for the raster over its traces without the
  first one, which starts with a 2.5 um step from the stage's rest position at the field's centre
  (it dominates the raster's own fast-axis figure once the lead removes the lag: ``lib`` column);
* ``lag``: the error's component along the reference's velocity over the speed squared,
  ``sum(e . v) / sum(|v|^2)``, in samples (40 us): how far behind the path the stage is;
* ``settle``: per scan segment (a trace of the raster, a mu-path or line ramp), the time from
  its start until the 1 ms moving mean of the 2-D error stays within a band of its steady value
  (the median over the segment's second half), over the first 80 % of the segment (its end is
  the next corner, which the lead anticipates); the band is the same for every feed: 10 % of
  the error a ramp at the segment's speed has without feed (speed x the x axis's nominal lag,
  52.4 samples), at least 2 nm. The median over segments, in ms, at the trajectory's resolution
  (40 us for target scans at these speeds; the raster's from a separate 17-line raster of the
  specimen's top rows at full resolution, the first line -- a step from the rest position --
  dropped). A continuous path is one segment with corners
  inside: no settling figure ("-"); the lead starts it moving during the pre-scan dwell;
* PSNR (dB) / SSIM of the reconstruction against the specimen, and the scan's total time (s).

The grid is the specimen's (256 px for the shipped grating). Wall time is absolute and the
machine was shared.
"""
import argparse
import time

import numpy as np

from afmscan.control import MPCConfig, design_controller
from afmscan.control.preview import ramp_lag_samples
from afmscan.imaging.run import image_specimen
from afmscan.io.read import read_specimen
from afmscan.sim.raster import simulate_raster
from afmscan.sim.reference_feed import ReferenceFeed
from afmscan.sim.scan import STATES
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant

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


def scan_state(traj, times):
    """The scan state per trajectory sample (a path's trajectory has none: from its times)."""
    if "state" in traj:
        return traj["state"]
    t0 = times["move"] + times["engage"] + times["prescan"]
    on = (traj["t_s"] >= t0 - 1e-12) & (traj["t_s"] < t0 + times["scan"] - 1e-12)
    return np.where(on, SCAN, 0).astype(np.int8)


def settle_time(t, en, band):
    """Time from the segment's start until the 1 ms moving mean of the error stays within
    ``band`` of its steady value (median of the second half), over the first 80 % of the
    segment (its end is the next corner, which the lead anticipates)."""
    dt = float(np.median(np.diff(t)))
    w = max(1, int(round(1e-3 / dt)))
    sm = np.convolve(en, np.ones(w) / w, mode="full")[:len(en)]     # causal: the mean of the last ms
    n = len(en)
    steady = float(np.median(en[n // 2:]))
    dev = np.abs(sm[:int(0.8 * n)] - steady)
    out = np.flatnonzero(dev > band)
    return 0.0 if len(out) == 0 else float(t[min(out[-1] + 1, n - 1)] - t[0])


def measures(traj, times, Ts, raster, band_lag):
    t, r, y = traj["t_s"], traj["setpoint_m"], traj["position_m"]
    state = np.full(len(t), SCAN, np.int8) if raster else scan_state(traj, times)
    segs = traces(t, r) if raster else segments(t, state)
    if raster:                           # the first trace starts with a step from the rest position
        segs = [(a, b) for a, b in segs if t[a] > t[0] + 1e-9]
    idx = np.concatenate([np.arange(a, b) for a, b in segs])
    e = r - y
    rms = float(np.sqrt(np.mean(np.sum(e[idx] ** 2, axis=1))))
    lag_num = lag_den = 0.0
    for a, b in segments(t, state):
        if b - a < 3:
            continue
        v = np.gradient(r[a:b], t[a:b], axis=0)
        lag_num += float(np.sum(e[a:b] * v))
        lag_den += float(np.sum(v * v))
    settle = []
    if raster or "state" in traj:       # a path is one segment with corners inside: no settling figure
        for a, b in segs:
            if b - a < 10:
                continue
            speed = float(np.hypot(*(r[b - 1] - r[a])) / (t[b - 1] - t[a]))
            settle.append(settle_time(t[a:b], np.hypot(*e[a:b].T), max(2e-9, 0.1 * speed * band_lag * Ts)))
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
    truth = truth_plant(model)
    lag0 = ramp_lag_samples(ctrl.axes[0], False)       # the x axis's lag without feed
    print(f"specimen {a.specimen} {spec.shape}, fraction {a.fraction}, controller {a.controller}, default recon")
    for f in a.feeds.split(","):
        print(f"feed {f}: {FEEDS[f].summary(ctrl)}")
    print("| pattern | rate | seed | feed | track RMS (nm) | lag (samples) | settle (ms) | segments | PSNR (dB) | SSIM "
          "| time (s) | traj. step (us) | lib RMS (nm) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    t0 = time.time()
    for rate in (float(v) for v in a.rates.split(",")):
        for p in a.patterns.split(","):
            for seed in (int(s) for s in a.seeds.split(",")):
                for f in a.feeds.split(","):
                    run = image_specimen(spec, pattern=p, fraction=a.fraction, controller=a.controller, line_rate_Hz=rate, seed=seed, model=model,
                                         stage_controller=ctrl, equal_time_raster=False, feed=FEEDS[f])
                    traj = run.scan.trajectory        # a raster run's own trajectory for the raster
                    rms, lag, settle, nseg = measures(traj, run.scan.times_s, Ts, p == "raster", lag0)
                    if p == "raster":          # settling at full resolution: 17 lines, the first dropped
                        short = simulate_raster(spec.z_m[:17], (spec.x_size_m, spec.y_size_m * 17 / spec.shape[0]),
                                                ctrl, truth, rate, a.controller, seed, decimate=1, feed=FEEDS[f])
                        tr = short.trajectory
                        n_line = int(round(1.0 / rate / Ts))
                        keep = {k: v[n_line:] for k, v in tr.items()}
                        settle = measures(keep, None, Ts, True, lag0)[2]
                    step = float(np.median(np.diff(traj["t_s"]))) * 1e6
                    rc = run.report["reconstruction"]
                    print(f"| {p} | {rate:g} Hz | {seed} | {f} | {rms * 1e9:.3g} | {lag:.1f} | {'-' if np.isnan(settle) else f'{settle * 1e3:.2f}'} | {nseg} "
                          f"| {rc['psnr_db']:.2f} | {rc['ssim']:.3f} | {run.report['times_s']['total']:.2f} "
                          f"| {step:.0f} | {run.report['tracking']['rms_m'] * 1e9:.3g} |", flush=True)
    print(f"wall {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
