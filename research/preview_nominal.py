"""Nominal (noise-free, state-feedback, unconstrained) check of the preview design on one axis."""
import numpy as np
from scipy import linalg
from afmscan.stage.npxy100a import npxy100a
from afmscan.control import design_controller, MPCConfig

def preview_matrix(a, N):
    A, B = a.At, a.Bt
    n = A.shape[0]
    Nxi = a.N_xi.reshape(-1, 1)
    powers = [np.eye(n)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    Gam = np.zeros((N * n, N)); Lam = np.zeros((N * n, N))
    for i in range(N):
        for j in range(i + 1):
            Gam[i*n:(i+1)*n, j] = (powers[i-j] @ B)[:, 0]
            Lam[i*n:(i+1)*n, j] = (powers[i-j] @ Nxi)[:, 0]
    Qbar = linalg.block_diag(*([a.Q] * (N - 1) + [a.Qp]))
    return 2 * Gam.T @ Qbar @ Lam

def run(a, N, r, preview, lead):
    A, B, C = a.At, a.Bt, a.Ct
    Psi = preview_matrix(a, N)
    K = np.linalg.solve(a.H, a.Phi)[0]; Kd = np.linalg.solve(a.H, Psi)[0]
    xi = np.zeros(A.shape[0]); y = []
    for k in range(len(r) - N - lead - 1):
        rr = r[k + lead:k + lead + N + 1]
        du = -K @ (xi - a.N_xi * rr[0]) + (Kd @ np.diff(rr) if preview else 0.0)
        y.append(C[0] @ xi); xi = A @ xi + B[:, 0] * du
    y = np.array(y)
    return r[:len(y)] - y

m = npxy100a()
Ts = m.Ts_s
for N in (12, 24):
    a = design_controller(m, MPCConfig(horizon=N)).axes[0]
    v = 10e-6 / 5e-6 * Ts                      # 10 um/s ramp, sensor V per sample
    ramp = np.r_[np.zeros(200), np.arange(6000) * v]
    t = np.arange(20000) * Ts
    sine = 0.2 * np.sin(2 * np.pi * 20 * t)    # 1 um amplitude at 20 Hz (126 um/s peak)
    for preview, lead in ((False, 0), (True, 0), (False, 10), (True, 10), (False, 47), (True, 35)):
        er = run(a, N, ramp, preview, lead)[-1] * 5e-6
        es = run(a, N, sine, preview, lead)[5000:] * 5e-6
        print(f"N={N:2d} preview={preview!s:5} lead={lead:2d}: ramp lag error {er*1e9:6.2f} nm; 20 Hz sine RMS {np.sqrt(np.mean(es**2))*1e9:6.1f} nm")
