"""Plain-numpy twin of :func:`afmscan.sim._loop_kernel.run_block` (same arguments, same results).

Slow (Python per sample); used by tests to check the compiled kernel, and readable as
the specification of one closed-loop sample. It runs in the design's own coordinates
(dense truth plant and estimator, the error state ``xi_e`` formed and multiplied by
``Phi``), and ignores the kernel's modal and folded arrays: agreeing with it checks the
kernel and those arrays at once.
"""

from __future__ import annotations

import numpy as np

from ..control.fgm import FGMData, fgm_solve, shift_warm_start

__all__ = ["run_block"]


def run_block(
    n_ctrl, nd_ctrl, Ae, Be, Ce, Me, gate, Nxi, Phi, Mfgm, invL, beta, K, du_max,
    n_true, nd_true, At, Bt, Ct, du_amp, u_amp, controller, J_max, tol, warm,
    em_pairs, em_A2, em_Ad, em_A, em_B, em_C, em_M, tm_pairs, tm_A2, tm_Ad, tm_A, tm_B, tm_C,
    Phi_z, Phi_r, Phi_u, PhiN, K_z, K_r, K_u, KN, T_est,
    xhat_pred, reg_cmd, reg_pos, u_prev, U, x_true, reg_true, reg_true_pos, u_app_prev,
    r, drift, noise, sensor_gain,
    log_y, log_u, log_du, log_dhat, log_active, log_iters,
    log_qp, log_xi, log_U0, log_U,
    log_ytrue, stop_bound, stop_hold,
    qp_solver=None,
):
    """See :func:`afmscan.sim._loop_kernel.run_block`. ``qp_solver(a, q, U0)``, if given,
    replaces the FGM by an exact solve of axis ``a``'s QP (the reference closed loop)."""
    n_samples, m = r.shape
    N = U.shape[1]
    run = 0
    for k in range(n_samples):
        inside = True
        for a in range(m):
            n, nd, ntr = n_ctrl[a], nd_ctrl[a], n_true[a]
            ne, nt = n + 1, n + nd + 1
            y_clean = Ct[a, :ntr] @ x_true[a, :ntr]
            y = sensor_gain[k, a] * y_clean + noise[k, a]
            log_ytrue[k, a] = y_clean
            inside = inside and abs(y - r[k, a]) <= stop_bound[a]
            innov = y - Ce[a, :ne] @ xhat_pred[a, :ne]
            if abs(innov) > gate[a]:
                innov = 0.0
            xhat = xhat_pred[a, :ne] + Me[a, :ne] * innov
            dhat = xhat[n]
            r_e = r[k, a] - dhat
            p = reg_pos[a]
            reg = reg_cmd[a, p:p + nd]                        # the register, oldest first
            xi = np.concatenate([xhat[:n], reg, [u_prev[a]]]) - Nxi[a, :nt] * r_e
            if log_qp:
                log_xi[k, a, :nt] = xi
            if controller == 0:
                q = Phi[a, :, :nt] @ xi
                data = FGMData(Mfgm[a], invL[a], beta[a], 1.0 / invL[a], np.nan)
                U0 = np.clip(shift_warm_start(U[a], 1) if warm else np.zeros(N), -du_max[a], du_max[a])
                if qp_solver is None:
                    Ua, its = fgm_solve(data, q, -du_max[a], du_max[a], U0, J_max, tol)
                else:
                    Ua, its = np.asarray(qp_solver(a, q, U0), float), 0
                if log_qp:
                    log_U0[k, a], log_U[k, a] = U0, Ua
                U[a] = Ua
                du = Ua[0]
                active = bool(np.any(np.abs(Ua) >= du_max[a] * (1 - 1e-12)))
            else:
                raw = -K[a, :nt] @ xi
                du = float(np.clip(raw, -du_max[a], du_max[a]))
                active = abs(raw) > du_max[a]
                its = 0
            u = u_prev[a] + du
            ua = np.clip(u_app_prev[a] + np.clip(u - u_app_prev[a], -du_amp, du_amp), -u_amp, u_amp)
            u_app_prev[a] = ua
            pt = reg_true_pos[a]
            x_true[a, :ntr] = At[a, :ntr, :ntr] @ x_true[a, :ntr] + Bt[a, :ntr] * reg_true[a, pt]
            reg_true[a, pt] = ua + drift[k, a]
            reg_true_pos[a] = (pt + 1) % nd_true[a]
            xhat_pred[a, :ne] = Ae[a, :ne, :ne] @ xhat + Be[a, :ne] * reg_cmd[a, p]
            reg_cmd[a, p] = reg_cmd[a, p + nd] = u
            reg_pos[a] = (p + 1) % nd
            u_prev[a] = u
            log_y[k, a], log_u[k, a], log_du[k, a] = y, u, du
            log_dhat[k, a], log_active[k, a], log_iters[k, a] = dhat, active, its
        if stop_hold > 0:
            run = run + 1 if inside else 0
            if run >= stop_hold:
                return k + 1
    return n_samples
