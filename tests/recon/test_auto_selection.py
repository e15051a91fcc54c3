"""auto's selection by calibrated evidence (issue 27): the corrected score, the one-standard-error
rule and the held-out structural similarity guard; the default rule and what --json reports."""

import json

import numpy as np
import pytest

from afmscan.plan.paths import plan_path
from afmscan.plan.patterns import mupaths
from afmscan.recon import auto
from afmscan.recon.auto import (EVIDENCE_Z, HOLDOUT_BIAS, SELECTIONS, SSIM_MARGIN, auto_reconstruct,
                                candidate_bias, heldout_ssim)


def _ssim_1d_brute(p, v, g, win=7):
    """The held-out SSIM window by window, written out (independent of the convolution form)."""
    rng = v.max() - v.min()
    c1, c2 = (0.01 * rng) ** 2, (0.03 * rng) ** 2
    out = []
    for i in range(v.size - win + 1):
        if g[i] != g[i + win - 1]:
            continue
        a, b = p[i:i + win], v[i:i + win]
        ma, mb = a.mean(), b.mean()
        va, vb = a.var(), b.var()
        cab = np.mean(a * b) - ma * mb
        out.append((2 * ma * mb + c1) * (2 * cab + c2) / ((ma * ma + mb * mb + c1) * (va + vb + c2)))
    return float(np.mean(out))


def test_heldout_ssim_is_the_windowed_ssim_along_held_out_groups():
    rng = np.random.default_rng(0)
    v = np.cumsum(rng.standard_normal(120))
    g = np.repeat(np.arange(4), 30)
    p = v + 0.3 * rng.standard_normal(120)
    assert heldout_ssim(p, v, g) == pytest.approx(_ssim_1d_brute(p, v, g), rel=1e-9)
    assert heldout_ssim(v, v, g) == pytest.approx(1.0, abs=1e-12)
    # mottle (small noise) lowers it; a constant offset within the heights' range barely does
    assert heldout_ssim(p, v, g) < heldout_ssim(v + 0.01 * np.ptp(v), v, g) < 1.0
    # windows never straddle two groups: single held-out points have none
    assert np.isnan(heldout_ssim(p, v, np.arange(120)))
    assert np.isnan(heldout_ssim(p[:5], v[:5], g[:5]))


def test_blend_bias_grows_with_its_sparse_share():
    for kind in ("paths", "points"):
        b = [candidate_bias(kind, "blend", {"alpha": a, "sparse": "wbp"}) for a in (0.1, 0.25, 0.5, 0.75, 0.9)]
        assert 1.0 < b[0] and np.all(np.diff(b) > 0) and b[-1] < HOLDOUT_BIAS[kind]["wbp"]
        assert candidate_bias(kind, "tps", {"smoothing": 0.01}) == 1.0
        assert candidate_bias(kind, "hybrid", {"tau": 1.0}) == HOLDOUT_BIAS[kind]["hybrid"]


def _grating(n=96):
    rr, cc = np.mgrid[0:n, 0:n]
    return 1e-8 * (np.sin(2 * np.pi * cc / 9.0) > 0) + 2e-9 * np.sin(2 * np.pi * rr / 31.0)


def _smooth(n=96, seed=2):
    rng = np.random.default_rng(seed)
    k = np.fft.fftfreq(n)
    f = np.fft.ifft2(np.fft.fft2(rng.standard_normal((n, n))) / (1e-3 + np.add.outer(k * k, k * k)) ** 1.5).real
    return 1e-8 * f / f.std()


def _check_evidence_rule(res):
    """The default rule, as documented: the chosen candidate is the lowest corrected score among
    those with the evidence, else the best smooth one."""
    assert res.holdout["selection"] == "evidence"
    cands = res.candidates
    chosen = [c for c in cands if c["chosen"]]
    assert len(chosen) == 1 and chosen[0]["name"] == res.method
    for c in cands:
        assert c["corrected_rms_m"] == pytest.approx(c["holdout_rms_m"] * c["bias"], rel=1e-12)
        if c["name"] == "tps":
            assert c["bias"] == 1.0 and c["evidence_z"] is None and c["evidence"] is None
    ref = [c for c in cands if c["reference"]]
    assert len(ref) == 1 and ref[0]["name"] == "tps"
    best_smooth_raw = ref[0]["holdout_rms_m"]
    ok = [c for c in cands if c["evidence"]]
    for c in ok:
        assert c["corrected_rms_m"] < best_smooth_raw * (1 + 1e-12) and c["evidence_z"] > EVIDENCE_Z
    if ok:                                       # ranked by their raw scores
        assert chosen[0] is min(ok, key=lambda c: c["holdout_rms_m"])
    else:
        assert chosen[0]["name"] == "tps"
    return chosen[0]


def test_the_default_follows_the_evidence_on_a_grating_and_keeps_the_spline_on_a_smooth_map():
    assert SELECTIONS[0] == "evidence"
    z = _grating()
    m, _ = mupaths(z.shape, 0.2, 9, seed=1)
    r, c = np.nonzero(m)
    res = auto_reconstruct(z[m], r, c, z.shape, seed=0)
    ch = _check_evidence_rule(res)
    assert ch["name"] != "tps"                           # a grating: the sparse prior has the evidence
    smooth_s = next(x["holdout_ssim"] for x in res.candidates if x["reference"])
    assert ch["holdout_ssim"] >= smooth_s + SSIM_MARGIN["paths"]
    z = _smooth()
    m, _ = mupaths(z.shape, 0.15, 9, seed=1)
    r, c = np.nonzero(m)
    res = auto_reconstruct(z[m], r, c, z.shape, seed=0)
    assert _check_evidence_rule(res)["name"] == "tps"   # a smooth field: the spline is the prior
    js = json.loads(json.dumps(res.summary()))            # --json: raw and corrected of every candidate
    assert len(js["candidates"]) == len(res.candidates) >= 8
    assert all({"holdout_rms_m", "corrected_rms_m", "bias", "holdout_ssim", "evidence"} <= set(c)
               for c in js["candidates"])


def test_the_structural_guard_can_veto_a_better_corrected_score(monkeypatch):
    z = _grating()
    m, _ = mupaths(z.shape, 0.2, 9, seed=1)
    r, c = np.nonzero(m)
    free = auto_reconstruct(z[m], r, c, z.shape, seed=0)
    assert free.method != "tps"
    monkeypatch.setitem(auto.SSIM_MARGIN, "paths", 2.0)   # no candidate can gain 2 of SSIM
    vetoed = auto_reconstruct(z[m], r, c, z.shape, seed=0)
    assert vetoed.method == "tps" and not any(x["evidence"] for x in vetoed.candidates)
    monkeypatch.setitem(auto.SSIM_MARGIN, "paths", None)  # off: the corrected score and z alone
    off = auto_reconstruct(z[m], r, c, z.shape, seed=0)
    ok = [x for x in off.candidates if x["evidence"]]
    assert ok and min(x["corrected_rms_m"] for x in ok) <= free.candidates[
        [x["chosen"] for x in free.candidates].index(True)]["corrected_rms_m"]


def test_candidates_with_the_evidence_are_ranked_by_their_raw_scores(monkeypatch):
    # plain DCT's bias bound set to 0.5 gives it the lowest corrected score (as the families' bounds
    # did on the adaptive CS-20NG case); the choice among the candidates with the evidence still goes
    # by the raw held-out RMS: the weighted DCT
    z = _grating()
    m, _ = mupaths(z.shape, 0.2, 9, seed=1)
    r, c = np.nonzero(m)
    monkeypatch.setitem(auto.HOLDOUT_BIAS["paths"], "bp", 0.5)
    res = auto_reconstruct(z[m], r, c, z.shape, seed=0)
    _check_evidence_rule(res)
    ok = [x for x in res.candidates if x["evidence"]]
    by_raw = min(ok, key=lambda x: x["holdout_rms_m"])
    by_corr = min(ok, key=lambda x: x["corrected_rms_m"])
    assert by_corr["name"] == "bp" and by_raw["name"] == "wbp"     # the two rankings differ here
    assert by_raw["chosen"] and not by_corr["chosen"]


def test_preference_is_still_available_and_a_trace_keeps_it():
    z = _grating()
    m, _ = mupaths(z.shape, 0.2, 9, seed=1)
    r, c = np.nonzero(m)
    p = auto_reconstruct(z[m], r, c, z.shape, seed=0, selection="preference")
    assert p.holdout["selection"] == "preference"
    smooth = min(x["holdout_rms_m"] for x in p.candidates if x["name"] == "tps")
    assert p.method == "tps" or p.holdout_rms_m <= auto.SMOOTH_PREFERENCE["paths"] * smooth
    plan = plan_path((64, 64), 2e-6, "spiral", 0.2, speed_m_per_s=4e-6)
    dy, dx = plan.pixel_size_m
    rr, cc = plan.positions_m[:, 1] / dy, plan.positions_m[:, 0] / dx
    key = np.rint(rr).astype(np.int64) * 64 + np.rint(cc).astype(np.int64)
    first = np.sort(np.unique(key, return_index=True)[1])
    zz = _smooth(64)
    vals = zz[np.clip(np.rint(rr[first]).astype(int), 0, 63), np.clip(np.rint(cc[first]).astype(int), 0, 63)]
    t = auto_reconstruct(vals, rr[first], cc[first], (64, 64), seed=0)
    assert t.holdout["kind"] == "trace" and t.holdout["selection"] == "preference"


def test_point_data_have_no_structural_guard_and_stay_json():
    z = _grating(48)
    m = np.random.default_rng(0).random(z.shape) < 0.25
    r, c = np.nonzero(m)
    res = auto_reconstruct(z[m], r, c, z.shape, seed=0)
    assert res.holdout["kind"] == "points" and res.holdout["selection"] == "evidence"
    assert all(x["holdout_ssim"] is None for x in res.candidates)       # no windows: None, not NaN
    json.dumps(res.summary(), allow_nan=False)
    _check_evidence_rule(res)
