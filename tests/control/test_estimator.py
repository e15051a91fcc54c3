"""The disturbance estimator tested directly: the gain is the steady-state Kalman filter of the
filter Riccati equation, its error dynamics are stable, and a constant output disturbance is
estimated without offset."""

import numpy as np
import pytest

from afmscan.control.estimator import EstimatorConfig, design_estimator


@pytest.fixture(scope="module", params=["x", "y"])
def axis_est(request, stage_model):
    ax = stage_model.axis(request.param)
    return ax, design_estimator(ax, EstimatorConfig())


def _noise_model(ax, cfg):
    """W and V of the design, rebuilt from the documented noise intensities."""
    n = ax.order
    W = np.zeros((n + 1, n + 1))
    W[:n, :n] = cfg.input_noise_V ** 2 * ax.B @ ax.B.T
    W[n, n] = cfg.disturbance_step_V ** 2
    return W + 1e-14 * np.eye(n + 1), np.array([[cfg.sensor_noise_V ** 2]])


def test_augmented_model_is_the_axis_plus_an_output_disturbance(axis_est):
    ax, e = axis_est
    n = ax.order
    np.testing.assert_array_equal(e.Ao[:n, :n], ax.A)
    assert e.Ao[n, n] == 1 and not e.Ao[:n, n].any() and not e.Ao[n, :n].any()
    np.testing.assert_array_equal(e.Bo[:n], ax.B)
    assert e.Bo[n, 0] == 0
    np.testing.assert_array_equal(e.Co[0, :n], ax.C[0])
    assert e.Co[0, n] == 1


def test_gain_is_the_kalman_filter_of_the_riccati_equation(axis_est):
    ax, e = axis_est
    cfg = EstimatorConfig()
    W, V = _noise_model(ax, cfg)
    np.testing.assert_allclose(e.W, W, rtol=1e-12, atol=1e-30)
    np.testing.assert_allclose(e.V, V, rtol=1e-15)
    # the filter DARE solved independently: the Riccati recursion (the covariance of the
    # time-varying Kalman filter) iterated from P = W to its fixed point
    A, C = e.Ao, e.Co
    P = W.copy()
    for _ in range(20000):
        S = C @ P @ C.T + V
        P_next = A @ P @ A.T - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) + W
        P_next = 0.5 * (P_next + P_next.T)
        if np.max(np.abs(P_next - P)) <= 1e-16 * np.max(np.abs(P)):
            break
        P = P_next
    M = (P @ C.T / (C @ P @ C.T + V)[0, 0])[:, 0]
    # normwise: the DARE is sensitive (reordering the products of W alone moves M by 1e-10)
    assert np.max(np.abs(e.M - M)) <= 1e-8 * np.max(np.abs(M))
    assert np.max(np.abs(e.P - P)) <= 1e-8 * np.max(np.abs(P))
    # the reported P solves the filter Riccati equation ...
    P = e.P
    S = C @ P @ C.T + V
    res = A @ P @ A.T - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) + W - P
    assert np.max(np.abs(res)) <= 1e-8 * np.max(np.abs(P))          # scipy solves it to ~2e-10
    assert np.allclose(P, P.T, rtol=0, atol=1e-12 * np.abs(P).max()) and np.linalg.eigvalsh(P)[0] > 0
    # ... and the gain is the filter-form (measurement update) gain of that P
    np.testing.assert_allclose(e.M, (P @ C.T / S[0, 0])[:, 0], rtol=1e-12)


def test_error_dynamics_are_stable(axis_est):
    ax, e = axis_est
    E = (np.eye(len(e.M)) - np.outer(e.M, e.Co[0])) @ e.Ao
    rho = np.max(np.abs(np.linalg.eigvals(E)))
    assert rho == pytest.approx(e.spectral_radius, rel=1e-12)
    assert rho < 1
    # a Kalman filter is a stable observer with the prediction form's A (I - M C) too
    assert np.max(np.abs(np.linalg.eigvals(e.Ao @ (np.eye(len(e.M)) - np.outer(e.M, e.Co[0]))))) < 1


def test_constant_output_disturbance_is_estimated_without_offset(axis_est):
    """The plant is the model, driven by a known input; its output carries a constant offset.
    The estimate converges to the true state and the offset, at the rate of the error dynamics."""
    ax, e = axis_est
    n = ax.order
    rng = np.random.default_rng(0)
    d0 = 0.05                                            # sensor volts (250 nm)
    x = np.zeros(n)
    xh = np.zeros(n + 1)                                 # a priori estimate [x; d]
    K = 20000
    u = rng.uniform(-1, 1, K)
    for k in range(K):
        y = ax.C[0] @ x + d0
        xpost = xh + e.M * (y - e.Co[0] @ xh)            # filter form: uses y(k)
        x = ax.A @ x + ax.B[:, 0] * u[k]
        xh = e.Ao @ xpost + e.Bo[:, 0] * u[k]
    assert abs(xpost[n] - d0) <= 1e-9 * d0
    assert np.max(np.abs(xh[:n] - x)) <= 1e-9 * max(1.0, np.max(np.abs(x)))
    # the initial error (the whole offset) has decayed at least as fast as the spectral radius allows
    assert e.spectral_radius ** K < 1e-9
