"""Numba kernel of the closed loop: truth plant, estimator, MPC (FGM) or linear law.

One compiled function runs a whole block of samples with no Python per sample (the
paper's controller must finish within the 40 us sample; so must a simulation that wants
to be faster than real time). :mod:`afmscan.sim._loop_numpy` is the plain-numpy twin that
the tests compare against, sample for sample; the twin runs the design's coordinates, this
kernel the modal and folded arrays of :mod:`afmscan.sim.packing`.

Per sample ``k``, in three phases (the axes are independent, so the order of the axes'
work inside a sample does not change the result):

1. per axis ``a``: measure ``y = C_t x_t + noise``; estimator (filter form)
   ``xhat = xhat_pred + M (y - C_o xhat_pred)``; shifted reference ``r_e = r - d_hat``;
   the QP's linear term ``q = Phi_z z + Phi_r reg + Phi_u u_prev - (Phi N_xi) r_e`` (eq. 4
   and 6, with the error state folded in), or the linear law's ``-K xi_e`` likewise;
2. the MPC: Algorithm 1 on ``1/2 U'HU + q'U``, ``|U| <= du_max``, warm started from the
   previous solution shifted by one, both axes at once by the unrolled kernel of
   :mod:`afmscan.control._fgm_unrolled` where the horizon has one (generic loop otherwise,
   and with an early-exit tolerance); the linear law clips ``-K xi_e`` instead;
3. per axis: ``u = u_prev + du``; the amplifier slews and saturates it; the truth plant
   advances (1 x 1 / 2 x 2 blocks; its delay register is a ring buffer, the input
   disturbance is added there); the estimator predicts with the known command
   ``u(k - n_d)``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..control._fgm_kernel import FASTMATH_FLAGS as _FAST
from ..control._fgm_kernel import fgm_inplace
from ..control._fgm_unrolled import fgm_pair_4

#: The horizons whose unrolled two-axis FGM :func:`run_block` calls (a test checks that this
#: is :data:`afmscan.control._fgm_unrolled.HORIZONS`). The calls are written out, not made
#: through a dispatching function: every extra call layer that
#: passes arrays costs numba's atomic reference counting on each of them (about 75 ns here).
UNROLLED = (4,)

__all__ = ["run_block"]


@nb.njit(cache=True, fastmath=_FAST, nogil=True)   # nogil: the raster runs in a thread beside the reconstruction
def run_block(
    # constant data: the design's coordinates (read by the numpy twin)
    n_ctrl, nd_ctrl, Ae, Be, Ce, Me, gate, Nxi, Phi, Mfgm, invL, beta, K, du_max,
    n_true, nd_true, At, Bt, Ct, du_amp, u_amp, controller, J_max, tol, warm,
    # constant data: modal and folded (read by this kernel; see afmscan.sim.packing)
    em_pairs, em_A2, em_Ad, em_A, em_B, em_C, em_M, tm_pairs, tm_A2, tm_Ad, tm_A, tm_B, tm_C,
    Phi_z, Phi_r, Phi_u, PhiN, K_z, K_r, K_u, KN, T_est,
    # mutable state (updated in place)
    xhat_pred, reg_cmd, reg_pos, u_prev, U, x_true, reg_true, reg_true_pos, u_app_prev,
    # inputs per sample
    r, drift, noise, sensor_gain,
    # logs per sample (written)
    log_y, log_u, log_du, log_dhat, log_active, log_iters,
    # optional QP log (arrays of length 0 in the first axis when log_qp is False)
    log_qp, log_xi, log_U0, log_U,
    # noise-free (true) stage output per sample, and the early stop of a settling move:
    # with stop_hold > 0 the block ends once |y - r| <= stop_bound on every axis for
    # stop_hold consecutive samples (the hardware's settle test, on the measured y)
    log_ytrue, stop_bound, stop_hold,
):
    n_samples = r.shape[0]
    m = r.shape[1]
    N = U.shape[1]
    ne_max = em_A.shape[1]
    ntr_max = tm_A.shape[1]
    xhat = np.zeros((m, ne_max))
    q = np.zeros((m, N))
    du_axis = np.zeros(m)
    r_e = np.zeros(m)
    active = np.zeros(m, np.bool_)
    v = np.zeros(N)
    t = np.zeros(N)
    t2 = np.zeros(N)
    f = np.zeros(N)
    tmp = np.zeros(max(ne_max, ntr_max))
    # the unrolled two-axis FGM: fixed J (no early exit), two axes, an unrolled horizon
    pair = controller == 0 and tol == 0.0 and m == 2 and N == 4
    run = 0
    for k in range(n_samples):
        inside = True
        # 1. measurement, estimate, linear term
        for a in range(m):
            n = n_ctrl[a]
            nd = nd_ctrl[a]
            ntr = n_true[a]
            y_clean = 0.0
            for i in range(ntr):
                y_clean += tm_C[a, i] * x_true[a, i]
            y = sensor_gain[k, a] * y_clean + noise[k, a]   # gain 0: a sensor dropout
            log_ytrue[k, a] = y_clean
            log_y[k, a] = y
            if abs(y - r[k, a]) > stop_bound[a]:
                inside = False
            innov = y
            for i in range(n + 1):
                innov -= em_C[a, i] * xhat_pred[a, i]
            if abs(innov) > gate[a]:       # an implausible reading (dropout): coast on the model
                innov = 0.0
            for i in range(n + 1):
                xhat[a, i] = xhat_pred[a, i] + em_M[a, i] * innov
            dhat = xhat[a, n]
            log_dhat[k, a] = dhat
            re = r[k, a] - dhat
            r_e[a] = re
            p = reg_pos[a]
            if log_qp:                     # the error state in the design's coordinates
                for i in range(n):
                    s = -Nxi[a, i] * re
                    for c in range(n):
                        s += T_est[a, i, c] * xhat[a, c]
                    log_xi[k, a, i] = s
                for j in range(nd):
                    log_xi[k, a, n + j] = reg_cmd[a, p + j] - Nxi[a, n + j] * re
                log_xi[k, a, n + nd] = u_prev[a] - Nxi[a, n + nd] * re
            if controller == 0:
                for i in range(N):
                    s = Phi_u[a, i] * u_prev[a] - PhiN[a, i] * re
                    for c in range(n):
                        s += Phi_z[a, i, c] * xhat[a, c]
                    for j in range(nd):
                        s += Phi_r[a, i, j] * reg_cmd[a, p + j]
                    q[a, i] = s
                # warm start: previous solution shifted by one (last move repeated), or zero;
                # projected onto the box
                dm = du_max[a]
                if warm:
                    for i in range(N - 1):
                        U[a, i] = U[a, i + 1]
                else:
                    for i in range(N):
                        U[a, i] = 0.0
                for i in range(N):
                    U[a, i] = min(max(U[a, i], -dm), dm)
                if log_qp:
                    for i in range(N):
                        log_U0[k, a, i] = U[a, i]
            else:
                s = K_u[a] * u_prev[a] - KN[a] * re
                for c in range(n):
                    s += K_z[a, c] * xhat[a, c]
                for j in range(nd):
                    s += K_r[a, j] * reg_cmd[a, p + j]
                s = -s
                active[a] = False
                if s > du_max[a]:
                    s = du_max[a]
                    active[a] = True
                elif s < -du_max[a]:
                    s = -du_max[a]
                    active[a] = True
                du_axis[a] = s
                log_iters[k, a] = 0
        # 2. the MPC's QPs
        if controller == 0:
            if pair:
                fgm_pair_4(Mfgm, invL, beta, q, du_max, U, J_max)
                for a in range(m):
                    log_iters[k, a] = J_max
            else:
                for a in range(m):
                    its, _ = fgm_inplace(Mfgm[a], invL[a], beta[a], q[a], du_max[a], U[a], J_max, tol,
                                         N, v, t, t2, f)
                    log_iters[k, a] = its
            for a in range(m):
                act = False
                lim = du_max[a] * (1.0 - 1e-12)
                for i in range(N):
                    if abs(U[a, i]) >= lim:
                        act = True
                active[a] = act
                du_axis[a] = U[a, 0]
                if log_qp:
                    for i in range(N):
                        log_U[k, a, i] = U[a, i]
        # 3. amplifier, truth plant, estimator prediction
        for a in range(m):
            n = n_ctrl[a]
            nd = nd_ctrl[a]
            du = du_axis[a]
            u = u_prev[a] + du
            ua = u - u_app_prev[a]
            if ua > du_amp:
                ua = du_amp
            elif ua < -du_amp:
                ua = -du_amp
            ua += u_app_prev[a]
            if ua > u_amp:
                ua = u_amp
            elif ua < -u_amp:
                ua = -u_amp
            u_app_prev[a] = ua
            pt = reg_true_pos[a]
            # truth plant, in place: 2 x 2 blocks, then 1 x 1 (or dense). Written out here rather
            # than in a helper: a call passing arrays costs numba's atomic reference counting
            drive = reg_true[a, pt]
            ntr = n_true[a]
            npr = tm_pairs[a]
            if npr >= 0:
                for b in range(npr):
                    i = 2 * b
                    x0 = x_true[a, i]
                    x1 = x_true[a, i + 1]
                    x_true[a, i] = tm_A2[a, b, 0] * x0 + tm_A2[a, b, 1] * x1 + tm_B[a, i] * drive
                    x_true[a, i + 1] = tm_A2[a, b, 2] * x0 + tm_A2[a, b, 3] * x1 + tm_B[a, i + 1] * drive
                for i in range(2 * npr, ntr):
                    x_true[a, i] = tm_Ad[a, i] * x_true[a, i] + tm_B[a, i] * drive
            else:
                for i in range(ntr):
                    s = tm_B[a, i] * drive
                    for c in range(ntr):
                        s += tm_A[a, i, c] * x_true[a, c]
                    tmp[i] = s
                for i in range(ntr):
                    x_true[a, i] = tmp[i]
            reg_true[a, pt] = ua + drift[k, a]
            reg_true_pos[a] = (pt + 1) % nd_true[a]
            p = reg_pos[a]
            # estimator prediction with the known delayed command (same structure)
            uold = reg_cmd[a, p]
            npr = em_pairs[a]
            if npr >= 0:
                for b in range(npr):
                    i = 2 * b
                    x0 = xhat[a, i]
                    x1 = xhat[a, i + 1]
                    xhat_pred[a, i] = em_A2[a, b, 0] * x0 + em_A2[a, b, 1] * x1 + em_B[a, i] * uold
                    xhat_pred[a, i + 1] = em_A2[a, b, 2] * x0 + em_A2[a, b, 3] * x1 + em_B[a, i + 1] * uold
                for i in range(2 * npr, n + 1):
                    xhat_pred[a, i] = em_Ad[a, i] * xhat[a, i] + em_B[a, i] * uold
            else:
                for i in range(n + 1):
                    s = em_B[a, i] * uold
                    for c in range(n + 1):
                        s += em_A[a, i, c] * xhat[a, c]
                    xhat_pred[a, i] = s
            reg_cmd[a, p] = u
            reg_cmd[a, p + nd] = u
            reg_pos[a] = (p + 1) % nd
            u_prev[a] = u
            log_u[k, a] = u
            log_du[k, a] = du
            log_active[k, a] = active[a]
        if stop_hold > 0:
            run = run + 1 if inside else 0
            if run >= stop_hold:
                return k + 1
    return n_samples
