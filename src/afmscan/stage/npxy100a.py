"""The default stage: an nPoint NPXY100A-like two-axis piezo stage at 25 kHz.

x axis
    The zero-pole-gain model that the stage's original authors fitted to the measured
    x-axis FRF (control voltage to position sensor, Ts = 40 us): 12 poles, 9 zeros,
    gain 9.3035e-4 and 9 samples of input delay. Since it has relative degree 3,
    ``z^-9 G(z) = z^-10 (z G(z))`` with ``z G(z)`` still strictly proper, so the paper's
    structure (n_d = 10 samples of delay, 12 states, D = 0) holds this model exactly.
    Modes: real poles at 24 Hz and 342 Hz; resonances at 365 Hz (zeta 0.023), 661 Hz
    (0.047), 860 Hz (0.021), 1032 Hz (0.54) and 1049 Hz (0.013). DC gain 0.706.

y axis (designed: no measured y data exists)
    Of the same family but heavier in the travel direction (the y stage carries the x
    stage in a serial-kinematic design), so its modes sit lower and are less damped.
    Built from the x axis in the s-plane (s = ln z / Ts):

    * every pole and zero except the low-frequency real pole/zero pair (24 Hz / 29 Hz,
      the creep-like pair the paper cancels) is moved to 0.80x its frequency;
    * the damping of every complex pole and zero is multiplied by 0.70;
    * two more lightly damped pole/zero pairs above the band (1.45 kHz / 1.40 kHz,
      zeta 0.010; 2.05 kHz / 2.15 kHz, zeta 0.015), bringing the order to 16;
    * the gain is set for a DC gain of 0.68 sensor V per control V.

    First resonance 292 Hz (zeta 0.016). The same 10 samples of delay.

Sensor scale
    5 um per sensor volt: the NPXY100A's 100 um travel over the +-10 V sensor span.
    A 16-bit ADC on +-10 V then resolves 1.5 nm.

Slew-rate limit
    du_max = 0.198 V per sample, the limit the published controller for this stage used
    (it stands for the amplifier's 100 mA current limit).
"""

from __future__ import annotations

import numpy as np

from .axis import axis_from_zpk
from .model import StageModel, assemble_stage, load_model

__all__ = ["npxy100a", "load_stage", "npxy100a_x_zpk", "npxy100a_y_zpk", "TS_S", "DELAY_SAMPLES",
           "DU_MAX_V", "U_MAX_V", "SENSOR_M_PER_V"]

TS_S = 40e-6
DELAY_SAMPLES = 10
DU_MAX_V = 0.198
U_MAX_V = 10.0
SENSOR_M_PER_V = 5e-6
Y_DC_GAIN = 0.68

# Published fit of G_uz2stage (delay-free part, input delay 9 samples).
_X_ZEROS = [
    0.9927701878023639, 0.9648207318886973 + 0.2508133084449769j, 0.8228775910242642,
    0.5054830990130732, 0.9751163554587943 + 0.20986682323077796j,
    0.9929563475465365 + 0.09382414740742792j,
]
_X_POLES = [
    0.9175389400394874, 0.993999266745933, 0.9785789886183385 + 0.16380767573686322j,
    0.9722093444401106 + 0.21344764383676915j, 0.8481548829564709 + 0.18790039718787307j,
    0.962029978574698 + 0.25972957237014405j, 0.9937118987998126 + 0.09149838478461211j,
]
_X_GAIN = 0.0009303526788317452
_X_PUBLISHED_DELAY = 9


def _with_conjugates(vals):
    out = []
    for v in vals:
        v = complex(v)
        out.append(v)
        if v.imag != 0:
            out.append(v.conjugate())
    return np.array(out)


def npxy100a_x_zpk():
    """Discrete zeros, poles and gain of ``z G_x(z)`` (delay 10 samples excluded)."""
    zeros = np.concatenate([_with_conjugates(_X_ZEROS), [0.0]])  # the extra z: delay 9 -> 10
    poles = _with_conjugates(_X_POLES)
    return zeros, poles, _X_GAIN


def _to_s(z):
    return np.log(np.asarray(z, complex)) / TS_S


def _to_z(s):
    return np.exp(np.asarray(s, complex) * TS_S)


def _pair_s(f_Hz, zeta):
    wn = 2 * np.pi * f_Hz
    s = -zeta * wn + 1j * wn * np.sqrt(1 - zeta ** 2)
    return np.array([s, np.conj(s)])


def _dc(zeros, poles, gain):
    return (gain * np.prod(1 - zeros) / np.prod(1 - poles)).real


def _scale_s(s, f_scale, zeta_scale):
    wn = np.abs(s)
    zeta = -s.real / wn
    if abs(s.imag) < 1e-9 * wn:      # real root: only the frequency moves
        return -wn * f_scale + 0j
    zeta = zeta * zeta_scale
    w = wn * f_scale
    return -zeta * w + 1j * np.sign(s.imag) * w * np.sqrt(1 - zeta ** 2)


def npxy100a_y_zpk():
    """Discrete zeros, poles and gain of the designed 16th-order y axis (see module doc)."""
    xz, xp, _ = npxy100a_x_zpk()
    keep_pole = 0.993999266745933    # 24 Hz real pole (creep-like pair, kept in place)
    keep_zero = 0.9927701878023639   # 29 Hz real zero
    poles, zeros = [], []
    for p in xp:
        poles.append(p if abs(p - keep_pole) < 1e-12 else _to_z(_scale_s(_to_s(p), 0.80, 0.70)))
    for z in xz:
        if z == 0 or abs(z - keep_zero) < 1e-12:
            zeros.append(z)
        else:
            zeros.append(_to_z(_scale_s(_to_s(z), 0.80, 0.70)))
    for fp, fz, zeta in ((1450.0, 1400.0, 0.010), (2050.0, 2150.0, 0.015)):
        poles.extend(_to_z(_pair_s(fp, zeta)))
        zeros.extend(_to_z(_pair_s(fz, zeta)))
    poles = np.array(poles)
    zeros = np.array(zeros)
    gain = Y_DC_GAIN / _dc(zeros, poles, 1.0)
    return zeros, poles, float(gain)


def npxy100a(du_max_V=DU_MAX_V) -> StageModel:
    """The default two-axis stage model (x: 12 states, y: 16, 10 samples delay each).

    Parameters
    ----------
    du_max_V : float, optional
        Slew-rate limit in control volts per sample (default 0.198).

    Returns
    -------
    StageModel
        48 states, 2 inputs (control V), 2 outputs (sensor V), Ts = 40 us.

    References
    ----------
    Braker & Pao, eq. (1)-(2) and Section II.
    """
    x = axis_from_zpk("x", *npxy100a_x_zpk(), DELAY_SAMPLES, TS_S,
                      "published fit of the real NPXY100A x axis")
    y = axis_from_zpk("y", *npxy100a_y_zpk(), DELAY_SAMPLES, TS_S,
                      "designed y axis of the same family (see afmscan.stage.npxy100a)")
    return assemble_stage((x, y), du_max_V, U_MAX_V, SENSOR_M_PER_V)


def load_stage(path=None) -> StageModel:
    """The stage model in the file ``path`` (:func:`~afmscan.stage.model.load_model`), or the built-in NPXY100A.

    Examples
    --------
    >>> load_stage().n_inputs
    2
    """
    if path:
        return load_model(path)
    return npxy100a()
