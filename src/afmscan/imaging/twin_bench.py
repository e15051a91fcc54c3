"""``afmscan bench twin``: the simulated instrument against the seed authors' published runs.

The 2019-04-26 runs of the NPXY100A on an Agilent 5400 (CS-20NG, 5 µm, 512², 500 nm μ-paths;
``shared/data/instrument/npxy100a_cs20ng_2019.json``) are re-simulated on the realistic CS-20NG
specimen (:func:`afmscan.sim.specimens.cs20ng_specimen`) with an instrument profile (default the
calibrated ``npxy100a-2019``), and scored as the authors scored them: against a 1 Hz reference
raster of the same instrument by their protocol (:mod:`afmscan.imaging.as_instrument`), with
their reconstruction, basis pursuit in the 2-D DCT (``bp``). Every figure is the mean ± sd over
seeds, beside the published value, with PASS/MISS against issue 26's tolerances:

* raster against raster at 1 Hz, aligned: 23.5 ± 1 dB and SSIM 0.71 ± 0.03;
* every CS and raster row: PSNR within 1.5 dB, SSIM within 0.05;
* the state times: the total within 5 %, each state within 15 %;
* the CS-over-raster gain at equal time (10 %, 1 Hz against the 15 Hz raster) within 1.5 dB.

These runs are the profile's calibration set; the other runs of the instrument are kept back.
"""

from __future__ import annotations

import json

import numpy as np

from .._shared.errors import InputError
from .._shared.shared_data import shared_data_path
from ..recon.instrument_score import score_as_instrument
from ..recon.reference_level import level_reference_raster
from ..sim.instrument import load_instrument
from ..sim.specimens import cs20ng_specimen
from .as_instrument import InstrumentScoring, reference_raster
from .run import image_specimen

__all__ = ["bench_twin", "default_data_path", "TOLERANCES"]

TOLERANCES = {"psnr_db": 1.5, "ssim": 0.05, "total_rel": 0.05, "state_rel": 0.15, "gain_db": 1.5,
              "rr_psnr_db": (23.5, 1.0), "rr_ssim": (0.71, 0.03)}
_STATES = ("move", "engage", "prescan", "scan", "tipup")
#: Reference-raster pairs for the repeatability row (one pair's PSNR scatters by ~2.5 dB).
RR_PAIRS = 8


def default_data_path():
    """``shared/data/instrument/npxy100a_cs20ng_2019.json`` beside the project, if it is there."""
    p = shared_data_path("instrument", "npxy100a_cs20ng_2019.json", kind="file")
    return None if p is None else str(p)


def _load(path):
    if path is None:
        raise InputError("bench twin needs the published runs: give --data shared/data/instrument/"
                         "npxy100a_cs20ng_2019.json")
    try:
        with open(path, encoding="utf-8") as fh:
            d = json.load(fh)
        rows = d["runs_2019_04_26"]["rows"]
        times = d["state_times_2019_04_26_s"]["rows"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"--data {path}: not the published runs' file ({exc})") from None
    return rows, times


def _ms(v):
    v = np.asarray(v, float)
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0, "values": v.tolist()}


def bench_twin(data_path=None, instrument=None, seeds=(0, 1, 2), recon="bp", shape=(512, 512), cases=None,
               progress=None):
    """Re-simulate the published runs and compare (module docstring).

    Parameters
    ----------
    data_path : str, optional
        The published runs (default :func:`default_data_path`).
    instrument : str or Instrument, optional
        Default ``npxy100a-2019``.
    seeds : sequence of int
    recon : str
        The reconstruction (the authors': ``bp``).
    shape : (int, int)
        The grid (the runs': 512²; smaller only for a quick look: the scores then do not compare).
    cases : sequence of str, optional
        A subset of the case names (``cs10@1Hz``, ``raster@15Hz``, ``rr``, ...).
    progress : callable, optional

    Returns
    -------
    dict
        ``rows`` (one per case: reference, simulated mean/sd/values, PASS/MISS per figure),
        ``instrument``, ``seeds``, ``recon``, ``n_pass``, ``n_miss``.
    """
    rows, times = _load(data_path or default_data_path())
    inst = load_instrument(instrument)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise InputError("--seeds is empty")
    spec = cs20ng_specimen(tuple(shape))
    size = (spec.x_size_m, spec.y_size_m)
    say = progress or (lambda msg: None)
    t_by = {(round(r[0], 4), float(r[1])): r for r in times}
    sc = InstrumentScoring()
    out = []
    want = None if cases is None else set(cases)

    def keep(name):
        return want is None or name in want

    # raster against raster at 1 Hz
    if keep("rr"):
        sims = []
        # one pair's repeatability varies by ~2.5 dB: at least RR_PAIRS pairs (seeds 0.. when fewer given)
        for s in (seeds if len(seeds) >= RR_PAIRS else range(RR_PAIRS)):
            say(f"rr seed {s}")
            a = reference_raster(spec.z_m - spec.z_m.mean(), size, 4e-5, inst, 1000 + s, sc)
            b = reference_raster(spec.z_m - spec.z_m.mean(), size, 4e-5, inst, 2000 + s, sc)
            crop, shift = sc.for_shape(a.shape)
            sims.append(score_as_instrument(a, level_reference_raster(b)[0], crop_px=crop, max_shift_px=shift))
        ps, ss = _ms([r["psnr_db"] for r in sims]), _ms([r["ssim"] for r in sims])
        (p0, dp), (s0, ds) = TOLERANCES["rr_psnr_db"], TOLERANCES["rr_ssim"]
        out.append({"case": "rr", "what": "raster against raster, 1 Hz, aligned", "reference": {"psnr_db": p0, "ssim": s0},
                    "simulated": {"psnr_db": ps, "ssim": ss},
                    "pass": {"psnr_db": abs(ps["mean"] - p0) <= dp, "ssim": abs(ss["mean"] - s0) <= ds}})
    for kind, frac, rate, psnr, ssim, t_total in rows:
        if psnr is None:
            continue
        name = f"cs{round(frac * 100)}@{rate:g}Hz" if kind == "cs" else f"raster@{rate:g}Hz"
        if not keep(name):
            continue
        sims, gains, st = [], [], []
        for s in seeds:
            say(f"{name} seed {s}")
            if kind == "cs":
                eq = (frac, rate) == (0.1002, 1.0)          # the row with the published equal-time raster
                run = image_specimen(spec, pattern="mupath", fraction=frac, recon=recon, line_rate_Hz=rate, seed=s, instrument=inst,
                                     equal_time_raster=eq, scoring=sc)
                a = run.report["as_instrument"]
                sims.append(a["reconstruction"])
                st.append(run.report["times_s"])
                if eq:
                    gains.append(a["gain_db"])
            else:
                run = image_specimen(spec, pattern="raster", fraction=1.0, line_rate_Hz=rate, seed=s, instrument=inst,
                                     equal_time_raster=False, scoring=sc)
                sims.append(run.report["as_instrument"]["equal_time_raster"])
        ps, ss = _ms([r["psnr_db"] for r in sims]), _ms([r["ssim"] for r in sims])
        row = {"case": name, "what": f"{kind} {frac:.1%} at {rate:g} Hz", "reference": {"psnr_db": psnr, "ssim": ssim},
               "simulated": {"psnr_db": ps, "ssim": ss},
               "pass": {"psnr_db": abs(ps["mean"] - psnr) <= TOLERANCES["psnr_db"],
                        "ssim": abs(ss["mean"] - ssim) <= TOLERANCES["ssim"]}}
        ref_t = t_by.get((round(frac, 4), float(rate))) if kind == "cs" else None
        if ref_t is not None and st:
            sim_t = {k: _ms([t[k] for t in st]) for k in (*_STATES, "total")}
            ref = dict(zip((*_STATES, "total"), ref_t[2:]))
            row["times_s"] = {"reference": ref, "simulated": sim_t}
            row["pass"]["total_time"] = abs(sim_t["total"]["mean"] / ref["total"] - 1) <= TOLERANCES["total_rel"]
            row["pass"]["state_times"] = all(abs(sim_t[k]["mean"] / ref[k] - 1) <= TOLERANCES["state_rel"]
                                             for k in _STATES)
        if gains:
            real = psnr - next(r[3] for r in rows if r[0] == "raster" and abs(r[5] - t_total) < 1.0)
            g = _ms(gains)
            row["gain_db"] = {"reference": real, "simulated": g}
            row["pass"]["gain_db"] = abs(g["mean"] - real) <= TOLERANCES["gain_db"]
        out.append(row)
    n_pass = sum(v for r in out for v in r["pass"].values())
    n_all = sum(len(r["pass"]) for r in out)
    return {"rows": out, "instrument": inst.name, "seeds": seeds, "recon": recon, "shape": list(shape),
            "n_pass": int(n_pass), "n_miss": int(n_all - n_pass), "tolerances": TOLERANCES,
            "note": "calibration set: the 2019-04-26 runs; other runs of the instrument are kept back"}
