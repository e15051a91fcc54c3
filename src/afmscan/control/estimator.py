"""Constant-output-disturbance estimator (the paper's Section III-A).

Per axis, the estimator runs on the axis' own states and a disturbance state ``d``:

    [x(k+1); d(k+1)] = [[A_i, 0], [0, 1]] [x(k); d(k)] + [B_i; 0] u(k - n_d)
    nu(k) = C_i x(k) + d(k)

The delay register of eq. (1) holds past commanded inputs, which the controller knows
exactly, so it is not estimated: this is the paper's estimator G_o with a zero gain on
the register states (what a Kalman filter gives them, since they carry no noise), at a
fraction of the cost.

The gain is the steady-state Kalman gain in *filter* form (the estimate at sample k
uses the measurement of sample k):

    x_hat(k|k) = x_hat(k|k-1) + M (nu(k) - C_o x_hat(k|k-1)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from .._shared.errors import InputError

__all__ = ["EstimatorConfig", "AxisEstimator", "design_estimator"]


@dataclass(frozen=True)
class EstimatorConfig:
    """Noise intensities of the Kalman design (sensor volts and control volts).

    Attributes
    ----------
    input_noise_V : float
        Standard deviation per sample of a fictitious input noise on the axis (covers
        unmodelled dynamics and creep).
    disturbance_step_V : float
        Standard deviation per sample of the disturbance random walk: larger is faster.
    sensor_noise_V : float
        Measurement noise standard deviation (default 1 nm at 5 um/V).
    innovation_gate_V : float
        A measurement whose innovation (measured minus predicted output) exceeds this is
        not used: the estimate coasts on the model for that sample. Default 0.1 V (0.5 um),
        far above what mismatch and noise produce, well below what a sensor dropout does;
        ``inf`` turns the gate off.
    """

    input_noise_V: float = 2e-3
    disturbance_step_V: float = 2e-4
    sensor_noise_V: float = 2e-4
    innovation_gate_V: float = 0.1

    def __post_init__(self):
        for k in ("input_noise_V", "disturbance_step_V", "sensor_noise_V", "innovation_gate_V"):
            if not getattr(self, k) > 0:
                raise InputError(f"estimator {k} must be positive")


@dataclass(frozen=True)
class AxisEstimator:
    """Estimator matrices of one axis (see module docstring).

    Attributes
    ----------
    Ao, Bo, Co : ndarray
        Augmented model, shapes (n+1, n+1), (n+1, 1), (1, n+1).
    M : ndarray, shape (n+1,)
        Filter gain, ``P Co' / (Co P Co' + V)``.
    spectral_radius : float
        Of the estimator error dynamics ``(I - M Co) Ao``.
    P : ndarray, shape (n+1, n+1)
        A priori error covariance: the stabilising solution of the filter Riccati equation
        ``P = Ao P Ao' - Ao P Co' (Co P Co' + V)^{-1} Co P Ao' + W`` (``W`` regularised by
        ``1e-14 I``, see :func:`design_estimator`).
    W, V : ndarray
        Process (input noise on the axis, random walk of the disturbance) and measurement
        noise covariances of the design.
    """

    Ao: np.ndarray
    Bo: np.ndarray
    Co: np.ndarray
    M: np.ndarray
    spectral_radius: float
    P: np.ndarray
    W: np.ndarray
    V: np.ndarray


def design_estimator(axis, config: EstimatorConfig | None = None) -> AxisEstimator:
    """Steady-state Kalman filter for one axis with a constant output disturbance.

    Parameters
    ----------
    axis : AxisModel
    config : EstimatorConfig, optional

    Returns
    -------
    AxisEstimator

    Raises
    ------
    ValueError
        If no stabilising gain exists (the model is not detectable).
    """
    cfg = config or EstimatorConfig()
    n = axis.order
    Ao = linalg.block_diag(axis.A, np.eye(1))
    Bo = np.vstack([axis.B, [[0.0]]])
    Co = np.hstack([axis.C, [[1.0]]])
    W = np.zeros((n + 1, n + 1))
    W[:n, :n] = cfg.input_noise_V ** 2 * (axis.B @ axis.B.T)
    W[n, n] = cfg.disturbance_step_V ** 2
    # W is rank 2 (one input, one disturbance); 1e-14 I (about 4e-9 of the solution) keeps
    # the Riccati solver well posed
    W = W + 1e-14 * np.eye(n + 1)
    V = np.array([[cfg.sensor_noise_V ** 2]])
    try:
        P = linalg.solve_discrete_are(Ao.T, Co.T, W, V)
    except (linalg.LinAlgError, ValueError) as exc:
        raise InputError(f"no stabilising estimator gain for axis {axis.name!r}: {exc}") from None
    M = (P @ Co.T / (Co @ P @ Co.T + V)[0, 0])[:, 0]
    E = (np.eye(n + 1) - np.outer(M, Co[0])) @ Ao
    rho = float(np.max(np.abs(np.linalg.eigvals(E))))
    if not rho < 1:
        raise InputError(f"estimator for axis {axis.name!r} is not stable (spectral radius {rho:.4f})")
    return AxisEstimator(Ao, Bo, Co, M, rho, P, W, V)
