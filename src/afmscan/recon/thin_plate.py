"""Thin-plate (biharmonic) reconstruction by preconditioned conjugate gradients.

The smooth prior: minimise over the image ``x``

    1/2 || A x - b ||²  +  λ/2 ( ||D_rr x||² + 2 ||D_rc x||² + ||D_cc x||² )

with ``A`` the sampling operator (bilinear for off-grid samples, :mod:`.offgrid`) and
``D_rr``, ``D_cc``, ``D_rc`` the second differences down the columns, along the rows and
mixed, each taken only where it is defined: the discrete thin-plate (bending) energy,
whose null space is exactly the planes (a tilted, unlevelled map is reproduced exactly).
Its normal operator ``T`` is the biharmonic operator ``Δ²`` away from the borders. As
``λ -> 0`` this is biharmonic inpainting (the minimum-curvature surface through the samples,
what ``skimage.restoration.inpaint_biharmonic`` computes with its own boundary rule);
``λ > 0`` also smooths noisy samples (a smoothing thin-plate spline on the grid).

The normal equations ``(A^T A + λ T) x = A^T b`` are solved by (flexible) conjugate
gradients preconditioned by one multigrid V-cycle: column-Jacobi smoothing, the residual
restricted to a grid of half the size (the transpose of bilinear prolongation), the same
problem re-discretised there (the samples at their positions on the coarse grid, ``λ/4``:
the Galerkin scaling of ``T``), recursively down to a grid of at most ``COARSEST_PIXELS``
pixels solved by a dense Cholesky factor. A plain DCT preconditioner (``(d̄ + λ Δ²)^{-1}``
with the Neumann ``Δ``, diagonal in the DCT-II basis; tried first) was fast on random samples
but needed hundreds of iterations on μ-paths, whose long gaps are the slow modes; the V-cycle
takes 12-26 iterations on both (checked on the calibration maps at 256² and 512²).
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from .._shared.kernels import kernel_module
from . import _tps_numpy
from .offgrid import sample_operator
from scipy import linalg, sparse

#: Bending energies of :func:`thin_plate`.
ENERGIES = ("thin-plate", "laplacian")

__all__ = ["thin_plate", "ENERGIES", "SMOOTHING", "TOL", "COARSEST_PIXELS", "LINE_OMEGA", "SWEEPS"]

#: Default λ relative to the mean sample weight per pixel, ``λ = SMOOTHING · d̄``: the
#: spline's cut-off period ``2π (λ/d̄)^{1/4}`` is then 2 px, an interpolating spline at
#: 10-15 % sampling (closest to scikit-image's biharmonic inpainting on the calibration maps;
#: 0.1 is within 0.1-0.2 dB and converges in half the iterations).
SMOOTHING = 0.01

#: Default relative tolerance of the conjugate-gradient solve: ``||r|| <= TOL ||A^T b||``.
TOL = 1e-7



def _kernels(backend):
    return kernel_module(__package__, "tps", backend)


def _check(smoothing, n_iter, tol):
    if not (smoothing > 0) or not np.isfinite(smoothing):
        raise InputError(f"smoothing must be a positive number, got {smoothing!r}")
    if int(n_iter) != n_iter or n_iter < 1:
        raise InputError(f"n_iter must be a positive integer, got {n_iter!r}")
    if not (tol >= 0):
        raise InputError(f"tol must be >= 0, got {tol!r}")


def thin_plate(values, rows, cols, shape, *, smoothing=SMOOTHING, operator="bilinear", n_iter=80,
               tol=TOL, dtype=np.float32, backend="numba", energy="laplacian", clip=None):
    """Reconstruct an image as a thin-plate (biharmonic) surface through the samples.

    Solves ``min_x 1/2 ||A x - b||² + λ/2 E(x)``, ``E`` the discrete thin-plate energy
    (sum of squared second differences, see the module docstring), by
    DCT-preconditioned conjugate gradients, coarse to fine. A fast replacement for
    ``skimage.restoration.inpaint_biharmonic`` that also takes off-grid samples.

    Parameters
    ----------
    values : array_like, shape (n,)
        Measured heights in metres.
    rows, cols : array_like, shape (n,)
        Where they were measured, in pixel units (fractional allowed; see
        :func:`afmscan.recon.offgrid.sample_operator`).
    shape : tuple of int
        ``(rows, cols)`` of the output image.
    smoothing : float
        ``λ`` relative to the mean sample weight per pixel ``d̄ = n / (H W)``:
        ``λ = smoothing · d̄`` (dimensionless; the spline's cut-off period is
        ``2π smoothing^{1/4}`` px). Default ``SMOOTHING`` = 0.01 (2 px).
    operator : {"bilinear", "nearest"}
        Forward operator: bilinear interpolation at the measured positions (default) or
        rounding to the nearest pixel.
    n_iter : int
        Outer conjugate-gradient iterations at most (default 80; each one V-cycle; the
        tolerance stops most runs after 20-50).
    tol : float
        Stop when ``||r|| <= tol ||A^T b||`` (default 1e-7: at 1e-5 the 512² μ-path fits of
        the calibration maps were up to 0.25 dB short of converged).
    dtype : numpy dtype
        Working precision (default float32, heights scaled to unit range first).
    backend : {"numba", "numpy"}
        Kernels (:mod:`._tps_kernel`) or their pure-numpy twin.
    energy : {"laplacian", "thin-plate"}
        ``"laplacian"`` (default): ``||Δx||²`` with the Neumann Laplacian ``Δ = ∇^T ∇``, the
        match of scikit-image's biharmonic inpainting (within 0.1 dB in 29 of 32
        calibration cases, random and μ-path). ``"thin-plate"``: second differences where
        defined, so planes cost nothing and a tilted map is reproduced exactly (better by
        2.5-3.6 dB on one calibration map, worse by 0.2-0.6 dB on μ-paths of the others).
    clip : bool, optional
        Clip the answer to the range of the measured heights, as
        ``skimage.restoration.inpaint_biharmonic`` does: with the Laplacian energy this is
        then scikit-image's answer (the unclipped spline overshoots in wide gaps, 0.05-0.4 dB
        below it on μ-paths). Default: True for the Laplacian energy, False for the
        thin-plate one (whose point is to reproduce planes, which leave the samples' range).

    Returns
    -------
    ndarray of float64, shape ``shape``
        Heights in metres. A complete raster at pixel centres is returned as measured.

    References
    ----------
    .. [1] S. B. Damelin and N. S. Hoang, "On surface completion and image inpainting by
       biharmonic functions: numerical aspects", Int. J. Math. Math. Sci., 2018.
    .. [2] G. Wahba, "Spline models for observational data", SIAM, 1990 (smoothing splines).
    """
    _check(smoothing, n_iter, tol)
    if energy not in ENERGIES:
        raise InputError(f"energy must be one of {', '.join(ENERGIES)}, got {energy!r}")
    op = sample_operator(values, rows, cols, shape, operator)
    if clip is None:
        clip = energy == "laplacian"
    return _fit(op, smoothing=smoothing, n_iter=n_iter, tol=tol, dtype=dtype, backend=backend,
                energy=energy, clip=bool(clip))


def _fit(op, *, smoothing=SMOOTHING, n_iter=80, tol=TOL, dtype=np.float32, backend="numba",
         x0=None, cache=None, energy="laplacian", clip=False):
    """:func:`thin_plate` on a built operator (metres in and out); ``x0`` in metres."""
    if op.is_complete:
        return op.image()
    x = _fit_raw(op, smoothing=smoothing, n_iter=n_iter, tol=tol, dtype=dtype, backend=backend,
                 x0=x0, cache=cache, energy=energy)
    return np.clip(x, op.values.min(), op.values.max()) if clip else x


def _fit_raw(op, *, smoothing, n_iter, tol, dtype, backend, x0, cache, energy):
    offset = float(np.mean(op.values))
    rng = float(np.ptp(op.values))
    scale = rng if rng > 0 else 1.0
    b = (op.values - offset) / scale
    x0n = None if x0 is None else (np.asarray(x0, np.float64) - offset) / scale
    x, _ = _solve_mg(op, b, float(smoothing), int(n_iter), float(tol), np.dtype(dtype).type,
                     backend, x0=x0n, cache=cache, energy=energy)
    return x.astype(np.float64) * scale + offset


# ------------------------------------------------------------------ multigrid preconditioner

#: The coarsest multigrid grid (at most this many pixels) is solved by a dense Cholesky factor.
COARSEST_PIXELS = 400

#: Damping of the column (line) Jacobi smoother. The interior Fourier symbol of
#: ``M^{-1} K`` (``M`` the pentadiagonal column blocks) peaks at 8/3 without samples, so the
#: iteration diverges above 0.75 (seen at 0.8); 0.6 leaves room for the borders and data.
LINE_OMEGA = 0.6

#: Smoothing sweeps before and after each coarse-grid correction.
SWEEPS = 2


def _diff_matrices(n):
    """First (n-1 x n) and second (n-2 x n) difference matrices, sparse."""
    d1 = sparse.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n))
    d2 = sparse.diags([np.ones(n - 2), -2 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2],
                      shape=(max(n - 2, 0), n))
    return d1, d2


def _thin_plate_matrix(h, w):
    """T = D_rr^T D_rr + 2 D_rc^T D_rc + D_cc^T D_cc (sparse, h w x h w, row-major pixels)."""
    d1h, d2h = _diff_matrices(h)
    d1w, d2w = _diff_matrices(w)
    drr = sparse.kron(d2h, sparse.eye(w))
    dcc = sparse.kron(sparse.eye(h), d2w)
    drc = sparse.kron(d1h, d1w)
    return (drr.T @ drr + 2 * (drc.T @ drc) + dcc.T @ dcc).tocsr()


def _laplacian2_matrix(h, w, kappa2=0.0):
    """(κ² + Δ)² with the Neumann Laplacian Δ = ∇^T ∇ (sparse, h w x h w; Δ² for κ = 0)."""
    def lap1(n):
        main = np.full(n, 2.0)
        main[0] = main[-1] = 1.0
        return sparse.diags([main, -np.ones(n - 1), -np.ones(n - 1)], [0, -1, 1])
    lap = sparse.kron(lap1(h), sparse.eye(w)) + sparse.kron(sparse.eye(h), lap1(w))
    if kappa2:
        lap = lap + kappa2 * sparse.eye(h * w)
    return (lap @ lap).tocsr()


_DENSE_ENERGY = {}


def _dense_energy(h, w, energy):
    """The energy's operator on a small grid as a dense array (cached per shape)."""
    key = (h, w, energy)
    if key not in _DENSE_ENERGY:
        mat = (_thin_plate_matrix(h, w) if energy == "thin-plate"
               else _laplacian2_matrix(h, w, _matern_kappa2(energy)))
        _DENSE_ENERGY[key] = mat.toarray()
    return _DENSE_ENERGY[key]


def matern_energy(kappa):
    """The energy spec of the SPDE (Matérn, α = 2) precision ``(κ² + Δ_N)²`` for the solver.

    ``Δ_N = ∇^T ∇`` is the Neumann Laplacian of the ``"laplacian"`` energy, which is the
    ``κ = 0`` case; ``kappa`` is in 1/px. On the coarse multigrid grids (spacing 2) the same
    continuous operator is ``(λ/4) (κ_c² + Δ_N)²`` with ``κ_c = 2 κ``: see :func:`_coarsen`.
    Used by :mod:`.gmrf`; :func:`thin_plate` itself takes only the names of :data:`ENERGIES`.
    """
    kappa = float(kappa)
    if not (kappa >= 0) or not np.isfinite(kappa):
        raise InputError(f"kappa must be a finite number >= 0, got {kappa!r}")
    return ("matern", kappa)


def _matern_kappa2(energy):
    """κ² of a :func:`matern_energy` spec, 0.0 for the named energies."""
    return energy[1] ** 2 if isinstance(energy, tuple) else 0.0


def _coarsen(energy):
    """The energy spec on the next coarser grid (κ in coarse pixels: doubled)."""
    return ("matern", 2.0 * energy[1]) if isinstance(energy, tuple) else energy


def _energy_bands(n, energy):
    """Bands of the 1-D factors of the bending energy ``E = A ⊗ I + 2 B ⊗ B + I ⊗ A``.

    Laplacian energy: ``Δ_N² = (L ⊗ I + I ⊗ L)²`` with ``L = D1^T D1`` the 1-D Neumann
    Laplacian, so ``A = L²``, ``B = L``. Thin-plate energy: ``A = D2^T D2``, ``B = D1^T D1``
    (second and first differences where defined). Returns ``(A0, A1, A2, B0, B1)``: the
    diagonal (length n), first (n - 1) and second (n - 2) super-diagonals of ``A`` and the
    diagonal and first super-diagonal of ``B``.
    """
    b0 = np.zeros(n)
    b0[:-1] += 1.0
    b0[1:] += 1.0
    b1 = -np.ones(max(n - 1, 0))
    if energy == "thin-plate":
        c = (1.0, -2.0, 1.0)
        a0 = np.zeros(n)
        a1 = np.zeros(max(n - 1, 0))
        a2 = np.zeros(max(n - 2, 0))
        m = max(n - 2, 0)
        for t in range(3):
            a0[t:t + m] += c[t] * c[t]
        for t in range(2):
            a1[t:t + m] += c[t] * c[t + 1]
        a2[:m] += c[0] * c[2]
        return a0, a1, a2, b0, b1
    a0 = b0 * b0
    a0[1:] += 1.0
    a0[:-1] += 1.0
    a1 = -(b0[:-1] + b0[1:])
    a2 = np.ones(max(n - 2, 0))
    k2 = _matern_kappa2(energy)
    if k2:          # (κ² + L⊗I + I⊗L)²: A = L² + 2κ² L + κ⁴/2 I, B = L
        a0 = a0 + 2.0 * k2 * b0 + 0.5 * k2 * k2
        a1 = a1 + 2.0 * k2 * b1
    return a0, a1, a2, b0, b1


def _prolong_taps(n_f, n_c):
    """1-D bilinear prolongation taps: fine centre i at coarse position (i - 1/2) / 2.

    Returns ``(i0, i1, f)``: fine pixel ``i`` is ``(1 - f) x[i0] + f x[i1]`` (constant beyond
    the outer coarse centres).
    """
    p = (np.arange(n_f) - 0.5) / 2.0
    p0 = np.floor(p).astype(np.int64)
    f = p - p0
    return np.clip(p0, 0, n_c - 1), np.clip(p0 + 1, 0, n_c - 1), f.astype(np.float64)


def _data_stencil(op):
    """``A^T A`` of ``op`` as its diagonal ``d`` (H x W) and a 3 x 3 stencil ``S`` (float64).

    On the grid ``A^T A`` is diagonal and ``S`` is an empty ``(3, 3, 0, 0)`` array; a
    bilinear sample couples the 2 x 2 pixels around it, so off the grid every coupling is
    between neighbours (see :mod:`._tps_kernel`).
    """
    h, w = op.shape
    if op.on_grid:
        return op.column_sums().astype(np.float64), np.zeros((3, 3, 0, 0))
    g = (op._t @ op.matrix).tocoo()
    pr, pc = np.divmod(g.row, w)
    qr, qc = np.divmod(g.col, w)
    a, b = qr - pr + 1, qc - pc + 1
    if a.min() < 0 or a.max() > 2 or b.min() < 0 or b.max() > 2:     # pragma: no cover
        raise AssertionError("bilinear samples couple only neighbouring pixels")
    flat = (a * 3 + b) * (h * w) + pr * w + pc
    S = np.bincount(flat, weights=g.data, minlength=9 * h * w).reshape(3, 3, h, w)
    d = S[1, 1].copy()
    S[1, 1] = 0.0
    return d, S


def _stencil_matrix(d, S):
    """The sparse matrix of ``d ∘ x + S ⋆ x`` (row-major pixels)."""
    h, w = d.shape
    n = h * w
    mat = sparse.diags(d.reshape(-1).astype(np.float64)).tocsr()
    if S.shape[2] != h:
        return mat
    ii, jj = np.mgrid[0:h, 0:w]
    rows, cols, vals = [], [], []
    for a in range(3):
        for b in range(3):
            if a == 1 and b == 1:
                continue
            qi, qj = ii + a - 1, jj + b - 1
            ok = (qi >= 0) & (qi < h) & (qj >= 0) & (qj < w) & (S[a, b] != 0)
            rows.append((ii * w + jj)[ok])
            cols.append((qi * w + qj)[ok])
            vals.append(S[a, b][ok].astype(np.float64))
    off = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                            shape=(n, n))
    return (mat + off).tocsr()


def _dense_stencil(d, S):
    """The dense matrix of ``d ∘ x + S ⋆ x`` on a small grid (row-major pixels)."""
    h, w = d.shape
    n = h * w
    mat = np.diag(d.reshape(-1).astype(np.float64))
    if S.shape[2] != h:
        return mat
    ii, jj = np.mgrid[0:h, 0:w]
    for a in range(3):
        for b in range(3):
            if a == 1 and b == 1:
                continue
            qi, qj = ii + a - 1, jj + b - 1
            ok = (qi >= 0) & (qi < h) & (qj >= 0) & (qj < w)
            mat[(ii * w + jj)[ok], (qi * w + qj)[ok]] += S[a, b][ok]
    return mat.reshape(n, n)


def _accumulate_stencil(r0, c0, fr, fc, shape, dtype, k=None):
    """``(d, S)`` of ``A^T A`` for bilinear samples with corner ``(r0, c0)`` and fractions ``fr, fc``.

    Sample ``k`` has weights ``(1 - fr) (1 - fc)``, ``(1 - fr) fc``, ``fr (1 - fc)``,
    ``fr fc`` on pixels ``(r0, c0)``, ``(r0, c0 + 1)``, ``(r0 + 1, c0)``, ``(r0 + 1, c0 + 1)``;
    ``d`` gets the squares, ``S`` the couplings, summed in float64 by ``k.accumulate_stencil``
    (``k``: :mod:`._tps_kernel` or its numpy twin, the default: one ``np.bincount``; the same
    bits).
    """
    k = _tps_numpy if k is None else k
    h, w = shape
    S = np.zeros((3, 3, h, w))
    k.accumulate_stencil(np.ascontiguousarray(r0, np.int64), np.ascontiguousarray(c0, np.int64),
                         np.ascontiguousarray(fr, np.float64), np.ascontiguousarray(fc, np.float64),
                         S)
    d = S[1, 1].copy()
    S[1, 1] = 0.0
    return d.astype(dtype), S.astype(dtype)


def _prolongation(n_f, n_c, dtype):
    """The 1-D bilinear prolongation as a sparse ``(n_f, n_c)`` matrix (see :func:`_prolong_taps`)."""
    i0, i1, f = _prolong_taps(n_f, n_c)
    rows = np.concatenate([np.arange(n_f), np.arange(n_f)])
    return sparse.csr_matrix((np.concatenate([1.0 - f, f]).astype(dtype),
                              (rows, np.concatenate([i0, i1]))), shape=(n_f, n_c))


def _energy_rows(n, energy, dtype, along_row=False):
    """The bands of :func:`_energy_bands` as the ``(n, 8)`` array ``Ev`` of :mod:`._tps_kernel`
    (``along_row``: the transposed ``(8, n)`` layout of ``Eh``)."""
    a0, a1, a2, b0, b1 = _energy_bands(n, energy)
    e = np.zeros((n, 8))
    e[:, 2] = a0
    e[:-1, 3] = a1
    e[1:, 1] = a1
    e[:-2, 4] = a2
    e[2:, 0] = a2
    e[:, 6] = b0
    e[:-1, 7] = b1
    e[1:, 5] = b1
    return np.ascontiguousarray(e.T if along_row else e, dtype)


def _band_setup(d, s_down, lam, ev, eh, dtype, k=None):
    """Factor (``L D L^T``) the pentadiagonal column blocks of ``K``, all columns at once.

    Column ``j``'s block holds the vertical couplings of ``d ∘ x + S ⋆ x + λ E x``: diagonal
    ``d[i, j] + λ (A_v[i, i] + 2 B_v[i, i] B_h[j, j] + A_h[j, j])``, first off-diagonal
    ``s_down[i, j] + λ (A_v[i, i + 1] + 2 B_v[i, i + 1] B_h[j, j])`` and second
    ``λ A_v[i, i + 2]`` (``s_down = S[2, 1]``, or None on the grid). Returns
    ``(1 / D, l1, l2)`` in ``dtype``, ``l1[i] = L[i, i - 1]``, ``l2[i] = L[i, i - 2]`` (zero
    where undefined; two extra zero rows at the end, shape ``(H + 2, W)``), for
    :func:`._tps_kernel.band_update`. The recurrence runs down the rows in float64 (``k``: the
    kernel module whose ``band_factor`` runs it, :mod:`._tps_kernel` or its numpy twin, the
    default; both give the same bits). Issue 27: the numpy loop over the rows cost 13 ms per
    fit at 512², the kernel 2 ms.
    """
    k = _tps_numpy if k is None else k
    h, w = d.shape
    # the diagonals in the bands' precision (float32 bands: float32 sums, as before the kernel)
    diag = d + lam * (ev[:, 2, None] + 2.0 * ev[:, 6, None] * eh[None, 6] + eh[None, 2])
    off1 = lam * (ev[:-1, 3, None] + 2.0 * ev[:-1, 7, None] * eh[None, 6])
    if s_down is not None:
        off1 = off1 + s_down[:-1]
    off2 = np.ascontiguousarray(lam * ev[:-2, 4])
    dinv = np.empty((h, w), dtype)
    l1 = np.zeros((h + 2, w), dtype)
    l2 = np.zeros((h + 2, w), dtype)
    k.band_factor(np.ascontiguousarray(diag), np.ascontiguousarray(off1), off2, dinv, l1, l2)
    return dinv, l1, l2


def _hierarchy(op, cache, dtype, k=None):
    """The λ-independent part of every grid, fine to coarse, as a list of dicts.

    Each coarse grid has ``ceil(n / 2)`` pixels per axis; fine centre ``i`` lies at coarse
    position ``(i - 1/2) / 2`` and the samples are mapped the same way: the coarse data term
    is ``A_c^T A_c`` with ``A_c`` the bilinear interpolation at the mapped positions (for
    samples at fine pixel centres exactly the Galerkin ``P^T A^T A P``). Stops at a grid of at
    most ``COARSEST_PIXELS`` pixels or fewer than 8 on a side (solved directly). Each dict
    holds ``shape``, the data term ``d``, ``S`` (float64 on the finest grid, ``dtype`` on the
    others), ``d_w``, ``S_w`` in the working ``dtype`` and the prolongations ``P_r``, ``P_c``
    to it from the next grid; the coarsest also ``data``, the dense data matrix. Kept in
    ``cache`` for the next fit on the same samples. ``k``: the kernel module of the stencils
    (:func:`_accumulate_stencil`; default the numpy twin).
    """
    key = ("levels", np.dtype(dtype).str)
    if key in cache:
        return cache[key]
    d, S = _data_stencil(op)
    levels = [{"shape": op.shape, "d": d, "S": S, "d_w": d.astype(dtype), "S_w": S.astype(dtype)}]
    rows, cols = op.rows.astype(np.float64), op.cols.astype(np.float64)
    h, w = op.shape
    while h * w > COARSEST_PIXELS and min(h, w) >= 8:
        hf, wf = h, w
        h, w = (h + 1) // 2, (w + 1) // 2
        rows, cols = (rows - 0.5) / 2.0, (cols - 0.5) / 2.0
        r0 = np.clip(np.floor(np.clip(rows, 0, h - 1)).astype(np.int64), 0, h - 2)
        c0 = np.clip(np.floor(np.clip(cols, 0, w - 1)).astype(np.int64), 0, w - 2)
        fr = np.clip(rows, 0, h - 1) - r0
        fc = np.clip(cols, 0, w - 1) - c0
        dc, Sc = _accumulate_stencil(r0, c0, fr, fc, (h, w), dtype, k)
        pr, pc = _prolongation(hf, h, dtype), _prolongation(wf, w, dtype)
        levels[-1].update(P_r=pr, P_rT=pr.T.tocsr(), P_c=pc, P_cT=pc.T.tocsr())
        levels.append({"shape": (h, w), "d": dc, "S": Sc, "d_w": dc, "S_w": Sc})
    last = levels[-1]
    last["data"] = _dense_stencil(last["d"], last["S"])
    cache[key] = levels
    return levels


def _csr_arrays(m):
    """``(indptr, indices, data)`` of a CSR matrix, contiguous (for the kernels)."""
    return (np.ascontiguousarray(m.indptr), np.ascontiguousarray(m.indices),
            np.ascontiguousarray(m.data))


class _Level:
    """One grid of the multigrid hierarchy: ``K = A^T A + λ E``, its smoother and coarse grid."""

    def __init__(self, levels, lam, dtype, k, energy="laplacian", depth=0):
        self.lam, self.dtype, self.k, self.energy = lam, dtype, k, energy
        lev = levels[depth]
        self.lev = lev
        self.shape = lev["shape"]
        h, w = self.shape
        self.d, self.S = lev["d_w"], lev["S_w"]
        self.coarse = None
        self.chol = None
        if depth == len(levels) - 1:
            self.chol = self._factor(lev["data"])
            return
        self.ev, self.eh = _energy_rows(h, energy, dtype), _energy_rows(w, energy, dtype, True)
        s_down = self.S[2, 1] if self.S.shape[2] == h else None
        self.band = _band_setup(self.d, s_down, float(lam), self.ev, self.eh, dtype, k)
        self.zero = np.zeros(self.shape, dtype)
        self.pad = np.zeros((h + 4, w + 4), dtype)
        self.xa = np.empty(self.shape, dtype)
        self.xb = np.empty(self.shape, dtype)
        self.r_pad = np.zeros((h + 2, w), dtype)    # band_update's two zero rows
        self.r = self.r_pad[:h]
        self.coarse = _Level(levels, lam / 4.0, dtype, k, _coarsen(energy), depth + 1)
        hc, wc = self.coarse.shape
        # the 1-D prolongations as CSR arrays for the kernels (restriction: their transposes)
        self.restrict_csr = (*_csr_arrays(lev["P_rT"]), *_csr_arrays(lev["P_cT"]))
        self.prolong_csr = (*_csr_arrays(lev["P_r"]), *_csr_arrays(lev["P_c"]))
        self.rtmp = np.empty((hc, w), dtype)
        self.rc = np.empty((hc, wc), dtype)
        self.row = np.empty(w, dtype)

    def _factor(self, data):
        """Dense Cholesky factor of K on the coarsest grid."""
        h, w = self.shape
        kd = data + self.lam * _dense_energy(h, w, self.energy)
        kd[np.diag_indices_from(kd)] += 1e-10 * max(1.0, float(np.abs(kd).max()))
        return linalg.cho_factor(kd, lower=False, check_finite=False)

    def vcycle(self, b):
        """One symmetric V-cycle for K e = b from e = 0 (the preconditioner M^{-1} b).

        Column-Jacobi smoothing (the pentadiagonal vertical blocks of ``K`` solved exactly,
        damped by ``LINE_OMEGA``), ``SWEEPS`` before and after the coarse-grid correction;
        residuals restricted by ``P^T`` and corrections prolonged by ``P`` (bilinear, as
        sparse 1-D matrices on each side). Returns one of this level's work arrays: use it
        before the next call.
        """
        dtype = self.dtype
        if self.coarse is None:         # coarsest grid: exact solve

            x = linalg.cho_solve(self.chol, b.reshape(-1).astype(np.float64), check_finite=False)
            return x.reshape(self.shape).astype(dtype)
        k = self.k
        lam = dtype(self.lam)
        om = dtype(LINE_OMEGA)
        one = dtype(1.0)
        x, y = self.xa, self.xb

        def residual(x):
            k.residual(x, self.d, self.S, lam, self.ev, self.eh, self.pad, b, one, self.r)

        self.r[...] = b
        k.band_update(self.r_pad, *self.band, self.zero, om, x)
        for _ in range(SWEEPS - 1):
            residual(x)
            k.band_update(self.r_pad, *self.band, x, om, y)
            x, y = y, x
        residual(x)
        k.restrict(*self.restrict_csr, self.r, self.rtmp, self.rc)            # P_r^T r P_c
        ec = self.coarse.vcycle(self.rc)
        k.prolong_add(*self.prolong_csr, ec, self.rtmp, self.row, x)          # x += P_r ec P_c^T
        for _ in range(SWEEPS):
            residual(x)
            k.band_update(self.r_pad, *self.band, x, om, y)
            x, y = y, x
        return x


def _solve_mg(op, b, smoothing, n_iter, tol, dtype, backend, x0=None, cache=None,
              energy="laplacian", callback=None):
    """Flexible PCG on (A^T A + λ E) x = A^T b with a multigrid V-cycle preconditioner.

    Mixed precision: the V-cycle and the operator run in ``dtype`` (float32 by default: the
    V-cycle only has to be an approximate inverse), the iterates and sums of the outer
    iteration in float64 (with float32 iterates a 512² μ-path fit stalled 5e-4 of the range
    apart from the converged answer).
    ``cache`` (a dict) keeps the λ-independent parts of the hierarchy between calls on the
    same ``op``. ``callback(it, x)``, if given, sees every iterate (tests, studies).
    """
    solver = _MGSolver(op, smoothing, dtype, backend, cache=cache, energy=energy)
    return solver.solve(op.adjoint(np.asarray(b, np.float64)), n_iter, tol, x0=x0,
                        callback=callback)


class _MGSolver:
    """``K = A^T A + λ E`` of one fit with its V-cycle, for several right-hand sides.

    :func:`_solve_mg` solves one system; :mod:`.gmrf` solves the posterior mean and its
    perturbed samples with the same ``K`` (the hierarchy and the band factors built once).
    ``smoothing`` is ``λ / d̄`` as in :func:`thin_plate`; ``energy`` a name of
    :data:`ENERGIES` or a :func:`matern_energy` spec.
    """

    def __init__(self, op, smoothing, dtype, backend, *, cache=None, energy="laplacian"):
        k = _kernels(backend)
        self.shape = op.shape
        self.lam = lam = smoothing * op.n / (op.shape[0] * op.shape[1])
        levels = _hierarchy(op, {} if cache is None else cache, dtype, k)
        self.lev = _Level(levels, lam, dtype, k, energy)
        self.k = k
        self.dtype = dtype
        h, w = op.shape
        # the operator itself is applied in ``dtype`` too, on the float64 iterates (x, r, p
        # and the sums stay float64): one compiled kernel signature instead of two
        # (first-run compile time); the recursive residual keeps falling, the attainable
        # accuracy is ~1e-6 of the height range (checked: same PSNR to 0.01 dB on the
        # calibration maps)
        f = levels[0]
        kd, ks = f["d_w"], f["S_w"]
        ev, eh = _energy_rows(h, energy, dtype), _energy_rows(w, energy, dtype, True)
        padw = np.zeros((h + 4, w + 4), dtype)
        vw, kw = np.empty((h, w), dtype), np.empty((h, w), dtype)
        lam_w = dtype(lam)

        def kmul(v, out):                   # out = K v (the kernel computes -K v)
            vw[...] = v
            k.residual(vw, kd, ks, lam_w, ev, eh, padw, vw, dtype(0.0), kw)
            np.negative(kw, out=out)
            return out
        self.kmul = kmul

    def solve(self, atb, n_iter, tol, x0=None, callback=None):
        """``x`` with ``K x = atb`` (float64, shape ``shape``) and the iterations taken.

        Stops when ``||atb - K x|| <= tol ||atb||`` or after ``n_iter`` iterations.
        """
        dtype, lev, kmul = self.dtype, self.lev, self.kmul

        def dot(a, c):
            # einsum, not np.dot: BLAS's threaded dot waited a scheduler slice (~10 ms per
            # call at 512²) whenever the shared machine was busy (0.2 ms with einsum)
            return float(np.einsum("i,i->", a.reshape(-1), c.reshape(-1)))

        atb = np.asarray(atb, np.float64).reshape(self.shape)
        bn2 = dot(atb, atb)
        if bn2 == 0:
            return np.zeros(self.shape), 0
        kp = np.empty(self.shape)
        x = np.zeros(self.shape) if x0 is None else np.array(x0, np.float64)
        r = atb - kmul(x, kp)
        if dot(r, r) <= tol * tol * bn2:
            return x, 0
        k = self.k
        r32 = r.astype(dtype)
        z = np.empty(self.shape)
        z[...] = lev.vcycle(r32)
        p = z.copy()
        rz = dot(r, z)
        r_old = np.empty_like(r)
        it = 0
        for it in range(1, int(n_iter) + 1):
            kmul(p, kp)
            pkp = dot(p, kp)
            if not pkp > 0:
                break
            alpha = rz / pkp
            # r_old = r; x += α p; r -= α kp; r32 = r in dtype: one pass (numpy's operations)
            k.cg_update(x, r, r_old, p, kp, alpha, r32)
            if callback is not None:
                callback(it, x)
            if dot(r, r) <= tol * tol * bn2:
                break
            z[...] = lev.vcycle(r32)
            rz_new = dot(r, z)
            beta = (rz_new - dot(r_old, z)) / rz          # flexible (Polak-Ribiere) CG
            k.cg_direction(p, z, max(beta, 0.0))           # p = β p + z
            rz = rz_new
        return x, it
