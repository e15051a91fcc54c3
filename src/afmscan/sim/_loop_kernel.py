"""Numba kernel of the closed loop: truth plant, estimator, MPC (FGM) or linear law.

One compiled function runs a whole block of samples with no Python per sample (the
paper's controller must finish within the 40 us sample; so must a simulation that wants
to be faster than real time). :mod:`afmscan.sim._loop_numpy` is the plain-numpy twin that
the tests compare against, line for line.

Per sample ``k`` and axis ``a`` (see :mod:`afmscan.sim.packing` for the arrays):

1. measure ``y = C_t x_t + noise``;
2. estimator (filter form): ``xhat = xhat_pred + M (y - C_o xhat_pred)``;
3. shifted reference ``r_e = r - d_hat`` and error state
   ``xi_e = [xhat_x; reg; u_prev] - N_xi r_e`` (eq. 4 and Section III-A);
4. MPC: FGM (Algorithm 1) on ``1/2 U'HU + (Phi xi_e)'U``, ``|U| <= du_max``, warm started
   from the previous solution shifted by one; or linear: ``du = sat(-K xi_e)``;
5. ``u = u_prev + du``; the amplifier slews and saturates it; the truth plant advances
   (its delay register is a ring buffer, the input disturbance is added there);
6. estimator prediction with the known commanded input ``u(k - n_d)``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..control._fgm_kernel import FASTMATH_FLAGS as _FAST
from ..control._fgm_kernel import fgm_inplace, warm_start_inplace

__all__ = ["run_block"]


@nb.njit(cache=True, fastmath=_FAST)
def run_block(
    # constant data
    n_ctrl, nd_ctrl, Ae, Be, Ce, Me, gate, Nxi, Phi, Mfgm, invL, beta, K, du_max,
    n_true, nd_true, At, Bt, Ct, du_amp, u_amp, controller, J_max, tol, warm,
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
    ne_max = Ae.shape[1]
    nt_max = Nxi.shape[1]
    ntr_max = At.shape[1]
    xhat = np.zeros(ne_max)
    xi = np.zeros(nt_max)
    q = np.zeros(N)
    v = np.zeros(N)
    t = np.zeros(N)
    t2 = np.zeros(N)
    f = np.zeros(N)
    xt_new = np.zeros(ntr_max)
    xe_new = np.zeros(ne_max)
    run = 0
    for k in range(n_samples):
        inside = True
        for a in range(m):
            n = n_ctrl[a]
            ne = n + 1
            nd = nd_ctrl[a]
            nt = n + nd + 1
            ntr = n_true[a]
            # 1. measurement of the truth plant
            y_clean = 0.0
            for i in range(ntr):
                y_clean += Ct[a, i] * x_true[a, i]
            y = sensor_gain[k, a] * y_clean + noise[k, a]   # gain 0: a sensor dropout
            log_ytrue[k, a] = y_clean
            if abs(y - r[k, a]) > stop_bound[a]:
                inside = False
            # 2. estimator, filter form
            innov = y
            for i in range(ne):
                innov -= Ce[a, i] * xhat_pred[a, i]
            if abs(innov) > gate[a]:       # an implausible reading (dropout): coast on the model
                innov = 0.0
            for i in range(ne):
                xhat[i] = xhat_pred[a, i] + Me[a, i] * innov
            dhat = xhat[n]
            # 3. error state
            r_e = r[k, a] - dhat
            for i in range(n):
                xi[i] = xhat[i] - Nxi[a, i] * r_e
            p = reg_pos[a]
            for j in range(nd):
                xi[n + j] = reg_cmd[a, (p + j) % nd] - Nxi[a, n + j] * r_e
            xi[nt - 1] = u_prev[a] - Nxi[a, nt - 1] * r_e
            if log_qp:
                for i in range(nt):
                    log_xi[k, a, i] = xi[i]
            # 4. control move
            if controller == 0:
                for i in range(N):
                    s = 0.0
                    for c in range(nt):
                        s += Phi[a, i, c] * xi[c]
                    q[i] = s
                warm_start_inplace(U[a], du_max[a], warm, N)
                if log_qp:
                    for i in range(N):
                        log_U0[k, a, i] = U[a, i]
                its, active = fgm_inplace(Mfgm[a], invL[a], beta[a], q, du_max[a], U[a], J_max, tol,
                                          N, v, t, t2, f)
                du = U[a, 0]
                if log_qp:
                    for i in range(N):
                        log_U[k, a, i] = U[a, i]
            else:
                s = 0.0
                for c in range(nt):
                    s -= K[a, c] * xi[c]
                active = False
                if s > du_max[a]:
                    s = du_max[a]
                    active = True
                elif s < -du_max[a]:
                    s = -du_max[a]
                    active = True
                du = s
                its = 0
            u = u_prev[a] + du
            # 5. amplifier and truth plant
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
            ndt = nd_true[a]
            pt = reg_true_pos[a]
            drive = reg_true[a, pt]
            for i in range(ntr):
                s = Bt[a, i] * drive
                for c in range(ntr):
                    s += At[a, i, c] * x_true[a, c]
                xt_new[i] = s
            for i in range(ntr):
                x_true[a, i] = xt_new[i]
            reg_true[a, pt] = ua + drift[k, a]
            reg_true_pos[a] = (pt + 1) % ndt
            # 6. estimator prediction with the known delayed command
            uold = reg_cmd[a, p]
            for i in range(ne):
                s = Be[a, i] * uold
                for c in range(ne):
                    s += Ae[a, i, c] * xhat[c]
                xe_new[i] = s
            for i in range(ne):
                xhat_pred[a, i] = xe_new[i]
            reg_cmd[a, p] = u
            reg_pos[a] = (p + 1) % nd
            u_prev[a] = u
            # logs
            log_y[k, a] = y
            log_u[k, a] = u
            log_du[k, a] = du
            log_dhat[k, a] = dhat
            log_active[k, a] = active
            log_iters[k, a] = its
        if stop_hold > 0:
            run = run + 1 if inside else 0
            if run >= stop_hold:
                return k + 1
    return n_samples
