"""The truth plant: what the simulated stage really does, as opposed to its model.

A controller is designed on a :class:`~afmscan.stage.model.StageModel`; simulations
run it against a :class:`TruthPlant`, which differs the way a real stage differs from
its identified model:

* unmodelled dynamics: extra lightly damped pole/zero pairs above the modelled band
  (default one pair, poles 2.6 kHz zeta 0.02, zeros 2.5 kHz zeta 0.02, on each axis),
  and a gain error (default +1 %);
* piezo creep: a slow first-order parallel path, ``creep_fraction`` of the DC gain with
  time constant ``creep_time_constant_s`` (default 1.5 % over 0.1 s);
* drift: an input disturbance whose output-referred size is a constant rate plus a
  random walk (defaults 2 nm/s and 1 nm/sqrt(s));
* the amplifier: saturation at +-``u_max_V`` and a slew-rate (current) limit of
  ``du_max_V`` per sample, applied to whatever the controller commands;
* position-sensor noise, white, ``sensor_noise_m_rms`` (default 1 nm RMS, about the
  quantisation noise of a 16-bit ADC over +-10 V at 5 um/V plus sensor noise);
* optional sensor faults (off by default): dropouts (the reading falls to 0 V for
  ``dropout_duration_s``) at ``dropout_rate_per_s``, and spikes of ``spike_m`` at
  ``spike_rate_per_s``.

Every random element takes an explicit seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._shared.errors import InputError
from .axis import AxisModel, dc_gain
from .disturbance_stream import DisturbanceStream
from .model import StageModel, assemble_stage
from .realization import balanced_realization

__all__ = ["TruthConfig", "TruthPlant", "truth_plant", "apply_amplifier", "simulate_open_loop"]


@dataclass(frozen=True)
class TruthConfig:
    """How the truth plant departs from the control model (all SI units).

    Attributes
    ----------
    gain_error : float
        Relative DC gain error of the truth against the model (0.01 = +1 %).
    hf_modes : tuple of (f_pole_Hz, zeta_pole, f_zero_Hz, zeta_zero)
        Unmodelled pole/zero pairs multiplied onto each axis (unit DC gain each).
    resonance_shift : float
        Relative shift of the modelled dynamics in frequency (0.1 moves every pole and, with
        them, every zero about 10 % up; the DC gain stays); 0 by default.
    creep_fraction, creep_time_constant_s : float
        Slow creep path: extra DC gain fraction and its time constant.
    drift_rate_m_per_s, drift_random_walk_m_per_sqrt_s : float
        Output-referred drift: constant rate and random-walk intensity.
    sensor_noise_m_rms : float
        White position-sensor noise, metres RMS.
    u_max_V, du_max_V : float
        Amplifier saturation and slew-rate limit (control volts, volts per sample).
    extra_delay_samples : int
        Delay beyond the model's (0 by default).
    dropout_rate_per_s, dropout_duration_s : float
        Sensor dropouts (reading 0 V): events per second and length of each.
    spike_rate_per_s, spike_m : float
        Sensor spikes: events per second and size (random sign), metres.
    """

    gain_error: float = 0.01
    hf_modes: tuple = ((2600.0, 0.02, 2500.0, 0.02),)
    resonance_shift: float = 0.0
    creep_fraction: float = 0.015
    creep_time_constant_s: float = 0.1
    drift_rate_m_per_s: float = 2e-9
    drift_random_walk_m_per_sqrt_s: float = 1e-9
    sensor_noise_m_rms: float = 1e-9
    u_max_V: float = 10.0
    du_max_V: float = 0.198
    extra_delay_samples: int = 0
    dropout_rate_per_s: float = 0.0
    dropout_duration_s: float = 0.4e-3
    spike_rate_per_s: float = 0.0
    spike_m: float = 200e-9

    def __post_init__(self):
        for name in ("creep_time_constant_s", "u_max_V", "du_max_V"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name} must be positive")
        for name in ("sensor_noise_m_rms", "drift_random_walk_m_per_sqrt_s", "creep_fraction",
                     "dropout_rate_per_s", "dropout_duration_s", "spike_rate_per_s", "spike_m"):
            if getattr(self, name) < 0:
                raise InputError(f"{name} must not be negative")
        if self.gain_error <= -1:
            raise InputError("gain_error must be greater than -1")
        if int(self.extra_delay_samples) < 0:
            raise InputError("extra_delay_samples must not be negative")


@dataclass(frozen=True)
class TruthPlant:
    """Linear truth dynamics (as a StageModel) plus the disturbances and limits around it.

    Attributes
    ----------
    linear : StageModel
        Truth dynamics in the form of eq. (1): control V in, sensor V out.
    config : TruthConfig
        The departures from the model, including noise and amplifier limits.
    drift_input_V_per_s : ndarray
        Per axis, the input-referred drift rate that gives ``drift_rate_m_per_s``.
    drift_input_rw_V : ndarray
        Per axis, the input-referred random-walk step standard deviation per sample.
    noise_V_rms : float
        Sensor noise in sensor volts RMS.
    """

    linear: StageModel
    config: TruthConfig
    drift_input_V_per_s: np.ndarray = field(repr=False)
    drift_input_rw_V: np.ndarray = field(repr=False)
    noise_V_rms: float

    @property
    def Ts_s(self):
        return self.linear.Ts_s

    def disturbances(self, n_samples, rng):
        """Input drift (V) and sensor noise (sensor V, spikes included), each (n_samples, n_axes).

        The first ``n_samples`` of a :class:`~afmscan.stage.disturbance_stream.DisturbanceStream`
        (the one generator of drift, noise and sensor faults; it also gives dropouts).

        Parameters
        ----------
        n_samples : int
        rng : int or numpy.random.Generator
            Seed, or source of randomness seeded by the caller.
        """
        drift, noise = DisturbanceStream(self, rng, chunk=max(1, int(n_samples))).peek(n_samples)
        return np.array(drift), np.array(noise)


def _axis_truth(axis: AxisModel, cfg: TruthConfig):
    """Truth realisation of one axis: shifted, gain-scaled model times HF modes, plus creep."""
    Ts = axis.Ts_s
    A, B, C = axis.A, axis.B, axis.C
    if cfg.resonance_shift:
        # scale every s-plane pole of the modal decomposition by 1 + shift, keeping the modal
        # residues (B and C in the eigenvector basis). The zeros do not stay: they move with the
        # poles, by the same factor in continuous time (sum r_i / (s - (1 + c) p_i) is the
        # original response at s / (1 + c), scaled), so the whole response is stretched in
        # frequency; the DC gain is restored below
        w, V = np.linalg.eig(A)
        s = np.log(w.astype(complex)) / Ts
        w2 = np.exp(s * (1.0 + cfg.resonance_shift) * Ts)
        A2 = (V @ np.diag(w2) @ np.linalg.inv(V)).real
        # keep the DC gain: rescale C
        g0 = dc_gain(A, B, C)[0, 0]
        g1 = dc_gain(A2, B, C)[0, 0]
        A, C = A2, C * (g0 / g1)
    C = C * (1.0 + cfg.gain_error)
    # cascade with the unmodelled modes, each (s^2 + 2 zz wz s + wz^2)/(s^2 + 2 zp wp s + wp^2) * wp^2/wz^2
    for fp, zp, fz, zz in cfg.hf_modes:
        Ah, Bh, Ch, Dh = _hf_section(fp, zp, fz, zz, Ts)
        n, nh = A.shape[0], Ah.shape[0]
        # series: model output feeds the section: x' = [A 0; Bh C Ah], y = [Dh C, Ch]
        A = np.block([[A, np.zeros((n, nh))], [Bh @ C, Ah]])
        B = np.vstack([B, np.zeros((nh, 1))])
        C = np.hstack([Dh * C, Ch])
    # creep: parallel first-order path of the same delay
    g = dc_gain(A, B, C)[0, 0]
    if cfg.creep_fraction > 0:
        a = np.exp(-Ts / cfg.creep_time_constant_s)
        n = A.shape[0]
        A = np.block([[A, np.zeros((n, 1))], [np.zeros((1, n)), np.array([[a]])]])
        B = np.vstack([B, [[np.sqrt(1 - a)]]])
        C = np.hstack([C, [[cfg.creep_fraction * g * np.sqrt(1 - a)]]])
    Ab, Bb, Cb, _ = balanced_realization(A, B, C)
    return AxisModel(axis.name, Ab, Bb, Cb, axis.delay_samples + int(cfg.extra_delay_samples), Ts,
                     "truth plant")


def _hf_section(fp, zp, fz, zz, Ts):
    """Discrete (matched pole-zero) unit-DC-gain section with a pole pair and a zero pair."""
    def pair(f, z):
        wn = 2 * np.pi * f
        s = -z * wn + 1j * wn * np.sqrt(1 - z * z)
        return np.exp(s * Ts)
    p, q = pair(fp, zp), pair(fz, zz)
    den = np.real(np.poly([p, np.conj(p)]))
    num = np.real(np.poly([q, np.conj(q)]))
    num = num * den.sum() / num.sum()
    # biproper section in controllable form (only 2 states; well scaled)
    d = num[0]
    r = num - d * den            # strictly proper remainder, r[0] = 0
    Ah = np.array([[-den[1], -den[2]], [1.0, 0.0]])
    Bh = np.array([[1.0], [0.0]])
    Ch = np.array([[r[1], r[2]]])
    return Ah, Bh, Ch, np.array([[d]])


def truth_plant(model: StageModel, config: TruthConfig | None = None) -> TruthPlant:
    """Build the truth plant that simulations run in place of ``model``.

    Parameters
    ----------
    model : StageModel
        The control model.
    config : TruthConfig, optional
        Departures from the model; defaults documented in :class:`TruthConfig`.

    Returns
    -------
    TruthPlant
    """
    cfg = config or TruthConfig()
    axes = [_axis_truth(a, cfg) for a in model.axes]
    linear = assemble_stage(axes, cfg.du_max_V, cfg.u_max_V, model.sensor_m_per_V)
    dcg = np.array([linear.dc_gains()[a.name] for a in axes])
    m_per_V = model.sensor_m_per_V
    drift_rate_V = cfg.drift_rate_m_per_s / m_per_V / dcg
    rw_V = cfg.drift_random_walk_m_per_sqrt_s * np.sqrt(model.Ts_s) / m_per_V / dcg
    return TruthPlant(linear, cfg, drift_rate_V, rw_V, cfg.sensor_noise_m_rms / m_per_V)


def apply_amplifier(u_cmd, u_prev, du_max_V, u_max_V):
    """What the amplifier really applies: slew-limited, then saturated.

    Parameters
    ----------
    u_cmd, u_prev : ndarray
        Commanded input and the previously applied input (control V).
    du_max_V, u_max_V : float
        Slew-rate limit per sample and saturation.
    """
    du = np.clip(u_cmd - u_prev, -du_max_V, du_max_V)
    return np.clip(u_prev + du, -u_max_V, u_max_V)


def simulate_open_loop(truth: TruthPlant, u_cmd_V, seed=0, disturb=True):
    """Open-loop simulation of the truth plant (plain numpy; for tests and figures).

    Parameters
    ----------
    truth : TruthPlant
    u_cmd_V : ndarray, shape (n_samples, n_axes)
        Commanded control voltages.
    seed : int
        Seed of the drift and noise.
    disturb : bool
        If False, no drift and no noise (the amplifier limits still apply).

    Returns
    -------
    y_V : ndarray, shape (n_samples, n_axes)
        Measured sensor voltage (with noise) at each sample.
    u_V : ndarray, shape (n_samples, n_axes)
        Input actually applied by the amplifier.
    """
    u_cmd = np.atleast_2d(np.asarray(u_cmd_V, float))
    n, m = u_cmd.shape
    lin = truth.linear
    if m != lin.n_inputs:
        raise InputError(f"u_cmd_V must have {lin.n_inputs} columns, got {m}")
    rng = np.random.default_rng(seed)
    if disturb:
        drift, noise = truth.disturbances(n, rng)
    else:
        drift = noise = np.zeros((n, m))
    x = np.zeros(lin.n_states)
    u_prev = np.zeros(m)
    y = np.empty((n, m))
    u_out = np.empty((n, m))
    cfg = truth.config
    for k in range(n):
        y[k] = lin.C @ x + noise[k]
        u = apply_amplifier(u_cmd[k], u_prev, cfg.du_max_V, cfg.u_max_V)
        x = lin.A @ x + lin.B @ (u + drift[k])
        u_prev = u
        u_out[k] = u
    return y, u_out
