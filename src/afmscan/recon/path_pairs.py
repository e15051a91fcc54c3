"""The pairwise estimator of per-path offsets and slopes (Meyer-style, :mod:`afmscan.recon.path_offsets`).

Every two paths along rows at most ``max_gap_px`` rows apart whose columns overlap give one equation per
unknown: the mean (and the slope) of their height difference over the overlap is ``a_p - a_q``
(``± b_p ∓ b_q``) plus what the surface changes over the gap, measured on the data themselves by the same
statistics of differences *along* each path (:func:`_surface_stats`). Generalised least squares,
Huber-reweighted, with Gaussian priors whose variances a median match fits (:func:`_pairwise`). It is
``estimator="pairs"`` of :func:`afmscan.recon.path_offsets.correct_path_offsets` and gives the joint
estimator its priors' variances.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve

__all__ = ["MAX_GAP_PX", "VAR_FLOOR_M2", "MIN_OVERLAP_PX", "HUBER"]

#: Largest row gap (pixels) between two paths whose overlap is compared by the pairwise estimator:
#: on PTO at 256² (10 %, 26 px μ-paths) gaps up to 6, 12 and 20 px gave offset errors of 1.23,
#: 1.09 and 1.36 nm for 2 nm injected.
MAX_GAP_PX = 12

#: Floor of the surface's variance terms (1 pm squared: no height is measured finer; keeps the
#: weights finite on noise-free flat terraces).
VAR_FLOOR_M2 = 1e-24

#: Fewest overlapping pixels of a compared pair.
MIN_OVERLAP_PX = 3


def _row_profiles(v, rows, cols, g, s, ok):
    """Per path along one row (its positions within 1 px of one row: measured positions jitter): row,
    first integer column, length, direction and the heights and arc lengths at its integer columns
    (None for another path)."""
    P = ok.size
    row = np.full(P, np.nan)
    lo = np.zeros(P, np.int64)
    n = np.zeros(P, np.int64)
    sgn = np.ones(P)
    prof = [None] * P
    order = np.argsort(g, kind="stable")
    for p, idx in enumerate(np.split(order, np.cumsum(np.bincount(g, minlength=P))[:-1])):
        if not ok[p] or idx.size < 2 or np.ptp(rows[idx]) >= 1.0:
            continue
        o = np.argsort(cols[idx], kind="stable")
        cc, vv, ss = cols[idx][o], v[idx][o], s[idx][o]
        c0, c1 = int(np.ceil(cc[0] - 1e-9)), int(np.floor(cc[-1] + 1e-9))
        if c1 - c0 < 1:
            continue
        grid = np.arange(c0, c1 + 1)
        prof[p] = (np.interp(grid, cc, vv), np.interp(grid, cc, ss))
        row[p], lo[p], n[p] = rows[idx].mean(), c0, grid.size
        sgn[p] = 1.0 if ss[-1] >= ss[0] else -1.0
    return row, lo, n, sgn, prof


def _line(u):
    """Mean and least-squares slope along the last axis."""
    L = u.shape[-1]
    j = np.arange(L) - (L - 1) / 2.0
    return u.mean(-1), (u * j).sum(-1) / max(float(j @ j), 1e-300)


def _padded_profiles(prof, n):
    """The paths' height profiles as rows of one array, NaN after each path's end."""
    V = np.full((len(prof), int(n.max())), np.nan)
    for p, pr in enumerate(prof):
        if pr is not None:
            V[p, :pr[0].size] = pr[0]
    return V


def _surface_stats(prof, n, D):
    """``{(gap, L): (var of the mean, var of the slope)}`` of lag-``gap`` differences along the paths over
    windows of ``L`` px: what the surface (and the noise) add to a pair's difference, assuming the surface
    varies alike along and across rows. Offsets cancel within a path; its slope adds a constant.

    The windows' means and slopes from cumulative sums (:func:`_surface_stats_loop` is the direct form)."""
    V = _padded_profiles(prof, n)
    S = {}
    for d in range(1, min(D, V.shape[1] - 2) + 1):
        U = V[:, d:] - V[:, :-d]
        fin = np.isfinite(U)
        m_p = fin.sum(1)                           # each profile's differences: a finite prefix
        U0 = np.where(fin, U, 0.0)
        M = U.shape[1]
        i = np.arange(M, dtype=np.float64)
        C = np.concatenate([np.zeros((U.shape[0], 1)), np.cumsum(U0, 1)], 1)
        Ci = np.concatenate([np.zeros((U.shape[0], 1)), np.cumsum(U0 * i, 1)], 1)
        for L in range(2, M + 1):
            j = np.arange(M - L + 1)
            valid = (j[None, :] + L) <= m_p[:, None]
            cnt = int(valid.sum())
            if cnt < 20:
                continue
            sums = C[:, j + L] - C[:, j]
            first = Ci[:, j + L] - Ci[:, j] - j[None, :] * sums          # sum of (i - j) u_i
            jj = L * (L * L - 1) / 12.0
            m = sums / L
            b = (first - 0.5 * (L - 1) * sums) / jj
            S[(d, L)] = (max(float(np.sum(np.where(valid, m * m, 0.0)) / cnt), VAR_FLOOR_M2),
                         max(float(np.sum(np.where(valid, b * b, 0.0)) / cnt), VAR_FLOOR_M2))
    return S


def _surface_stats_loop(prof, n, D):
    """:func:`_surface_stats` window by window (its reference, for the tests)."""
    V = _padded_profiles(prof, n)
    S = {}
    for d in range(1, min(D, V.shape[1] - 2) + 1):
        U = V[:, d:] - V[:, :-d]
        for L in range(2, U.shape[1] + 1):
            W = np.lib.stride_tricks.sliding_window_view(U, L, axis=1).reshape(-1, L)
            W = W[np.all(np.isfinite(W), axis=1)]
            if W.shape[0] >= 20:
                m, b = _line(W)
                S[(d, L)] = (max(float(np.mean(m * m)), VAR_FLOOR_M2), max(float(np.mean(b * b)), VAR_FLOOR_M2))
    return S


def _pairs(row, lo, n, prof, D):
    """Paths 1..D rows apart overlapping by at least :data:`MIN_OVERLAP_PX`: (p, q, gap, diff, s_p, s_q)."""
    idx = np.flatnonzero(np.isfinite(row))
    if idx.size < 2:
        return []
    dr = np.abs(row[idx, None] - row[None, idx])
    a0 = np.maximum(lo[idx, None], lo[None, idx])
    a1 = np.minimum((lo + n)[idx, None], (lo + n)[None, idx])
    cand = (dr >= 0.5) & (dr <= D + 0.5) & (a1 - a0 >= MIN_OVERLAP_PX)
    out = []
    for i, j in zip(*np.nonzero(np.triu(cand, 1))):
        p, q = int(idx[i]), int(idx[j])
        x0, x1 = int(a0[i, j]), int(a1[i, j])
        vp, sp = (t[x0 - lo[p]:x1 - lo[p]] for t in prof[p])
        vq, sq = (t[x0 - lo[q]:x1 - lo[q]] for t in prof[q])
        out.append((p, q, int(round(dr[i, j])), vp - vq, sp, sq))
    return out


def _prior_var(d2, S):
    """σ² with ``d² / (2 σ² + S)`` a χ²₁ variable (pair differences of two independent path errors over
    the surface's share ``S``): its median matched (0.455), so that a minority of pairs across a step
    of the surface does not inflate it."""
    d2, S = np.asarray(d2, float), np.asarray(S, float)
    med = 0.4549364231195724                      # median of χ²₁
    if np.median(d2 / S) <= med:
        return 0.0
    lo, hi = 0.0, float(np.max(d2))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.median(d2 / (2 * mid + S)) > med else (lo, mid)
    return 0.5 * (lo + hi)


#: Huber threshold (standard deviations) of the pairwise fits' reweighting.
HUBER = 2.5


def _gls(P, eq, var, prior_var, n_irls=4):
    """``argmin Σ ρ((c_p x_p - c_q x_q - d) / √var) + Σ x² / prior_var``, ρ Huber's (:data:`HUBER`), by
    reweighted least squares (0 when the prior variance is 0)."""
    if not prior_var > 0 or not eq:
        return np.zeros(P)
    e = np.asarray(eq, float)
    p, cp, q, cq, d = e[:, 0].astype(np.int64), e[:, 1], e[:, 2].astype(np.int64), e[:, 3], e[:, 4]
    w0 = 1.0 / np.asarray(var, float)
    w = w0.copy()
    x = np.zeros(P)
    for _ in range(n_irls):
        diag = np.full(P, 1.0 / prior_var) + np.bincount(p, w * cp * cp, P) + np.bincount(q, w * cq * cq, P)
        off = sparse.coo_matrix((np.concatenate([-w * cp * cq] * 2),
                                 (np.concatenate([p, q]), np.concatenate([q, p]))), shape=(P, P))
        rhs = np.bincount(p, w * cp * d, P) - np.bincount(q, w * cq * d, P)
        x = np.asarray(spsolve((off + sparse.diags(diag)).tocsc(), rhs)).reshape(-1)
        z = np.abs(cp * x[p] - cq * x[q] - d) * np.sqrt(w0)
        w = w0 * np.minimum(1.0, HUBER / np.maximum(z, 1e-300))
    return x


def _gls_joint(N, idx, coef, d, var, prior_var, n_irls=4):
    """``argmin Σ_i ρ((Σ_j coef_ij x_idx_ij - d_i) / √var_i) + Σ x² / prior_var`` (ρ Huber's,
    :data:`HUBER`; unknowns with a zero prior variance stay 0), by reweighted least squares."""
    prior_var = np.asarray(prior_var, float)
    free = prior_var > 0
    x = np.zeros(N)
    if not free.any() or len(d) == 0:
        return x
    m, k = idx.shape
    G = sparse.csr_matrix((coef.ravel(), (np.repeat(np.arange(m), k), idx.ravel())), shape=(m, N))
    G = G[:, np.flatnonzero(free)]
    w0 = 1.0 / np.asarray(var, float)
    w = w0.copy()
    prec = sparse.diags(1.0 / prior_var[free])
    for _ in range(n_irls):
        H = (G.T @ sparse.diags(w) @ G + prec).tocsc()
        xf = np.asarray(spsolve(H, G.T @ (w * d))).reshape(-1)
        z = np.abs(G @ xf - d) * np.sqrt(w0)
        w = w0 * np.minimum(1.0, HUBER / np.maximum(z, 1e-300))
    x[free] = xf
    return x


def _pairwise(v, rows, cols, g, s, ok, slopes, D):
    """Offsets and slopes from where paths pass close: generalised least squares on the differences of
    overlapping paths, weighted by the surface's own variability (:func:`_surface_stats`), with a Gaussian
    prior whose variance is fitted by moments (zero when the differences are all surface)."""
    P = ok.size
    row, lo, n, sgn, prof = _row_profiles(v, rows, cols, g, s, ok)
    info = {"n_pairs": 0, "n_paired_paths": 0, "offset_prior_sd_m": 0.0, "slope_prior_sd_m_per_px": 0.0,
            "max_gap_px": D}
    a, b = np.zeros(P), np.zeros(P)
    if np.isfinite(row).sum() < 2:
        return a, b, info
    S = _surface_stats(prof, n, D)
    cap = {}
    for (d, L) in S:
        cap[d] = max(cap.get(d, 0), L)
    pr = [x for x in _pairs(row, lo, n, prof, D) if cap.get(x[2], 0) >= 2]
    info["n_pairs"] = len(pr)
    info["n_paired_paths"] = int(np.unique([x[k] for x in pr for k in (0, 1)]).size) if pr else 0
    if not pr:
        return a, b, info
    sb2 = 0.0
    if slopes:
        eq, var = [], []
        for p, q, d, u, _, _ in pr:
            Lc = min(u.size, cap[d])
            sl = float(_line(u[None])[1][0])
            eq.append((p, sgn[p], q, sgn[q], sl))
            var.append(S[(d, Lc)][1] * (Lc / u.size) ** 3)
        sb2 = _prior_var([e[4] ** 2 for e in eq], var)
        b = _gls(P, eq, var, sb2)
        info["slope_prior_sd_m_per_px"] = float(np.sqrt(sb2))
    eq, var = [], []
    for p, q, d, u, sp, sq in pr:
        Lc = min(u.size, cap[d])
        eq.append((p, 1.0, q, 1.0, float(np.mean(u - b[p] * sp + b[q] * sq))))
        var.append(S[(d, Lc)][0] * (Lc / u.size))
    sa2 = _prior_var([e[4] ** 2 for e in eq], var)
    info["offset_prior_sd_m"] = float(np.sqrt(sa2))
    if not slopes or not sb2 > 0:
        return _gls(P, eq, var, sa2), b, info
    # offsets and slopes together: the slopes' errors (a common slope within a group of linked paths
    # is not seen by the slope equations) would otherwise leak into the offsets
    idx, coef, dd, vv = [], [], [], []
    for (p, q, d, u, sp, sq), vm, (_, _, _, _, dm) in zip(pr, var, eq):
        Lc = min(u.size, cap[d])
        idx.append((p, q, P + p, P + q))
        coef.append((1.0, -1.0, float(np.mean(sp)), -float(np.mean(sq))))
        dd.append(float(np.mean(u)))
        vv.append(vm)
        idx.append((P + p, P + q, P + p, P + q))
        coef.append((sgn[p], -sgn[q], 0.0, 0.0))
        dd.append(float(_line(u[None])[1][0]))
        vv.append(S[(d, Lc)][1] * (Lc / u.size) ** 3)
    x = _gls_joint(2 * P, np.asarray(idx), np.asarray(coef, float), np.asarray(dd), np.asarray(vv),
                   np.concatenate([np.full(P, sa2), np.full(P, sb2)]))
    return x[:P], x[P:], info
