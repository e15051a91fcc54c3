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
gradients preconditioned by one multigrid V-cycle: damped-Jacobi smoothing, the residual
restricted to a grid of half the size (the transpose of bilinear prolongation), the same
problem re-discretised there (the samples at their positions on the coarse grid, ``λ/4``:
the Galerkin scaling of ``T``), recursively down to a grid of at most ``COARSEST_PIXELS``
pixels solved by a dense Cholesky factor. A plain DCT preconditioner (``(d̄ + λ Δ²)^{-1}``
with the Neumann ``Δ``, diagonal in the DCT-II basis; tried first) was fast on random samples
but needed hundreds of iterations on μ-paths, whose long gaps are the slow modes; the V-cycle
takes 10-20 iterations on both (checked on the calibration maps at 256² and 512²).
"""

from __future__ import annotations

import numpy as np

from .._shared.errors import InputError
from .offgrid import sample_operator

#: Bending energies of :func:`thin_plate`.
ENERGIES = ("thin-plate", "laplacian")

__all__ = ["thin_plate", "ENERGIES", "SMOOTHING", "COARSEST_PIXELS", "JACOBI_OMEGA", "JACOBI_SWEEPS"]

#: Default λ relative to the mean sample weight per pixel, ``λ = SMOOTHING · d̄``: the
#: spline's cut-off period ``2π (λ/d̄)^{1/4}`` is then 2 px, an interpolating spline at
#: 10-15 % sampling (closest to scikit-image's biharmonic inpainting on the calibration maps;
#: 0.1 is within 0.1-0.2 dB and converges in half the iterations).
SMOOTHING = 0.01



def _kernels(backend):
    if backend == "numba":
        from . import _tps_kernel as k
    elif backend == "numpy":
        from . import _tps_numpy as k
    else:
        raise InputError(f"backend must be 'numba' or 'numpy', got {backend!r}")
    return k


def _check(smoothing, n_iter, tol):
    if not (smoothing > 0) or not np.isfinite(smoothing):
        raise InputError(f"smoothing must be a positive number, got {smoothing!r}")
    if int(n_iter) != n_iter or n_iter < 1:
        raise InputError(f"n_iter must be a positive integer, got {n_iter!r}")
    if not (tol >= 0):
        raise InputError(f"tol must be >= 0, got {tol!r}")


def thin_plate(values, rows, cols, shape, *, smoothing=SMOOTHING, operator="bilinear", n_iter=80,
               tol=1e-7, dtype=np.float32, backend="numba", energy="laplacian"):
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
    return _fit(op, smoothing=smoothing, n_iter=n_iter, tol=tol, dtype=dtype, backend=backend,
                energy=energy)


def _fit(op, *, smoothing=SMOOTHING, n_iter=80, tol=1e-7, dtype=np.float32, backend="numba",
         x0=None, cache=None, energy="thin-plate"):
    """:func:`thin_plate` on a built operator (metres in and out); ``x0`` in metres."""
    if op.is_complete:
        return op.image()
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

#: Damped-Jacobi weight and sweeps of the multigrid smoother.
JACOBI_OMEGA = 0.5
JACOBI_SWEEPS = 2


def _diff_matrices(n):
    """First (n-1 x n) and second (n-2 x n) difference matrices, sparse."""
    from scipy import sparse

    d1 = sparse.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n))
    d2 = sparse.diags([np.ones(n - 2), -2 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2],
                      shape=(max(n - 2, 0), n))
    return d1, d2


def _thin_plate_matrix(h, w):
    """T = D_rr^T D_rr + 2 D_rc^T D_rc + D_cc^T D_cc (sparse, h w x h w, row-major pixels)."""
    from scipy import sparse

    d1h, d2h = _diff_matrices(h)
    d1w, d2w = _diff_matrices(w)
    drr = sparse.kron(d2h, sparse.eye(w))
    dcc = sparse.kron(sparse.eye(h), d2w)
    drc = sparse.kron(d1h, d1w)
    return (drr.T @ drr + 2 * (drc.T @ drc) + dcc.T @ dcc).tocsr()


def _laplacian2_matrix(h, w):
    """Δ² with the Neumann Laplacian Δ = ∇^T ∇ (sparse, h w x h w)."""
    from scipy import sparse

    def lap1(n):
        main = np.full(n, 2.0)
        main[0] = main[-1] = 1.0
        return sparse.diags([main, -np.ones(n - 1), -np.ones(n - 1)], [0, -1, 1])
    lap = sparse.kron(lap1(h), sparse.eye(w)) + sparse.kron(sparse.eye(h), lap1(w))
    return (lap @ lap).tocsr()


def _thin_plate_diagonal(h, w):
    """diag(T) without building T: sums of squared stencil weights per pixel."""
    def second(n):
        s = np.zeros(n)
        for k in range(1, n - 1):          # second difference centred on k: (1, -2, 1)
            s[k - 1] += 1.0
            s[k] += 4.0
            s[k + 1] += 1.0
        return s

    def first(n):
        s = np.zeros(n)
        s[:-1] += 1.0
        s[1:] += 1.0
        return s
    return (second(h)[:, None] * np.ones(w)[None, :] + np.ones(h)[:, None] * second(w)[None, :]
            + 2.0 * first(h)[:, None] * first(w)[None, :])


def _prolong_taps(n_f, n_c):
    """1-D bilinear prolongation taps: fine centre i at coarse position (i - 1/2) / 2.

    Returns ``(i0, i1, f)``: fine pixel ``i`` is ``(1 - f) x[i0] + f x[i1]``.
    """
    p = (np.arange(n_f) - 0.5) / 2.0
    p0 = np.floor(p).astype(np.int64)
    f = p - p0
    i0 = np.clip(p0, 0, n_c - 1)
    i1 = np.clip(p0 + 1, 0, n_c - 1)
    return i0, i1, f.astype(np.float64)


class _Level:
    """One grid of the multigrid hierarchy: its operator K = A^T A + λ Δ² and diagonal."""

    def __init__(self, op, lam, dtype, k, cache=None, energy="thin-plate"):
        self.op, self.lam, self.dtype, self.k = op, lam, dtype, k
        self.energy = energy
        self._apply = k.normal_apply if energy == "thin-plate" else k.laplacian_apply
        self.shape = op.shape
        h, w = self.shape
        self.on_grid = op.on_grid
        dsum = op.column_sums()
        self.d = dsum.astype(dtype) if self.on_grid else np.zeros(self.shape, dtype)
        a2 = np.asarray(op.matrix.multiply(op.matrix).sum(axis=0)).reshape(self.shape)
        if energy == "thin-plate":
            diag = _thin_plate_diagonal(h, w)
        else:
            deg = np.full((h, w), 4.0)
            deg[0, :] -= 1
            deg[-1, :] -= 1
            deg[:, 0] -= 1
            deg[:, -1] -= 1
            diag = deg * deg + deg
        self.inv_diag = (1.0 / (a2 + lam * diag)).astype(dtype)
        self.tmp = np.empty((3, h + 2, w + 2), dtype)
        self.coarse = None
        self.gram = None
        if not self.on_grid and h * w < 2 * op.n:      # few pixels, many samples: A^T A is smaller
            self.gram = (op._t @ op.matrix).tocsr().astype(dtype)
        self.chol = None
        if h * w <= COARSEST_PIXELS or min(h, w) < 8:
            self.chol = self._factor()
        else:
            hc, wc = (h + 1) // 2, (w + 1) // 2
            cache = {} if cache is None else cache
            if "op" not in cache:       # the coarse geometry does not depend on λ: reuse it
                rc = np.clip((op.rows - 0.5) / 2.0, -0.5, hc - 0.5 - 1e-9)
                cc = np.clip((op.cols - 0.5) / 2.0, -0.5, wc - 0.5 - 1e-9)
                cache["op"] = sample_operator(np.zeros(op.n), rc, cc, (hc, wc), "bilinear")
                cache["next"] = {}
            self.coarse = _Level(cache["op"], lam / 4.0, dtype, k, cache["next"], energy)
            self.pr = _prolong_taps(h, hc)
            self.pc = _prolong_taps(w, wc)

    def _factor(self):
        """Dense Cholesky factor of K on the coarsest grid."""
        from scipy import linalg

        h, w = self.shape

        kmat = (self.op._t @ self.op.matrix) + self.lam * (
            _thin_plate_matrix(h, w) if self.energy == "thin-plate" else _laplacian2_matrix(h, w))
        kd = kmat.toarray()
        kd[np.diag_indices_from(kd)] += 1e-10 * max(1.0, float(np.abs(kd).max()))
        return linalg.cho_factor(kd, lower=False, check_finite=False)

    def apply(self, v, out):
        self._apply(v, self.d, self.dtype(self.lam), self.tmp, out)
        if self.gram is not None:
            out += (self.gram @ v.reshape(-1)).reshape(self.shape)
        elif not self.on_grid:
            out += self.op.adjoint(self.op.forward(v)).astype(self.dtype)
        return out

    def vcycle(self, b):
        """One symmetric V-cycle for K e = b from e = 0 (the preconditioner M^{-1} b)."""
        dtype = self.dtype
        if self.coarse is None:         # coarsest grid: exact solve
            from scipy import linalg

            x = linalg.cho_solve(self.chol, b.reshape(-1).astype(np.float64), check_finite=False)
            return x.reshape(self.shape).astype(dtype)
        k = self.k
        kx = np.empty(self.shape, dtype)
        om = dtype(JACOBI_OMEGA)
        x = (om * self.inv_diag * b).astype(dtype)
        for _ in range(JACOBI_SWEEPS - 1):
            k.jacobi_update(x, b, self.apply(x, kx), self.inv_diag, om)
        r = b - self.apply(x, kx)
        rc = np.empty(self.coarse.shape, dtype)
        k.restrict(r, *self.pr, *self.pc, rc)
        ec = self.coarse.vcycle(rc)
        k.prolong_add(ec, *self.pr, *self.pc, x)
        for _ in range(JACOBI_SWEEPS):
            k.jacobi_update(x, b, self.apply(x, kx), self.inv_diag, om)
        return x


def _solve_mg(op, b, smoothing, n_iter, tol, dtype, backend, x0=None, cache=None,
              energy="thin-plate"):
    """Flexible PCG on (A^T A + λ Δ²) x = A^T b with a multigrid V-cycle preconditioner.

    ``cache`` (a dict) keeps the coarse grids' operators between calls on the same ``op``.
    """
    k = _kernels(backend)
    lam = smoothing * op.n / (op.shape[0] * op.shape[1])
    lev = _Level(op, lam, dtype, k, cache, energy)
    atb = op.adjoint(np.asarray(b, np.float64)).astype(dtype)
    bn2 = k.dot(atb, atb)
    if bn2 == 0:
        return np.zeros(op.shape, dtype), 0
    kp = np.empty(op.shape, dtype)
    x = np.zeros(op.shape, dtype) if x0 is None else np.ascontiguousarray(x0, dtype).copy()
    r = atb - lev.apply(x, kp)
    z = lev.vcycle(r)
    p = z.copy()
    rz = k.dot(r, z)
    it = 0
    for it in range(1, int(n_iter) + 1):
        lev.apply(p, kp)
        pkp = k.dot(p, kp)
        if not pkp > 0:
            break
        r_old = r.copy()
        rr = k.cg_update(x, r, p, kp, dtype(rz / pkp))
        if rr <= tol * tol * bn2:
            break
        z = lev.vcycle(r)
        rz_new = k.dot(r, z)
        beta = (rz_new - k.dot(r_old, z)) / rz          # flexible (Polak-Ribiere) CG
        k.cg_direction(p, z, dtype(max(beta, 0.0)))
        rz = rz_new
    return x, it
