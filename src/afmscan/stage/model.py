"""The MIMO stage model of the paper's eq. (1)-(2) and its ``.npz`` file format.

State ordering, per axis in turn (x then y): the axis' own ``n_i`` states, then its
``n_d`` delay-register states. The register is the left-shift matrix ``S``: the input
enters the last register element, moves one place toward the first every sample, and
the first element drives the axis through ``Psi_i = [B_i 0 ... 0]``. The output of
axis ``i`` is ``C_i`` applied to its own states.

File format (``save_model`` / ``load_model``), plain arrays readable by any tool:

========================  ==========================================================
key                       meaning
========================  ==========================================================
``A``, ``B``, ``C``, ``D`` MIMO model of eq. (1), delay included (``D`` is zero)
``Ts``                    sample period, seconds
``orders``                per-axis order of the delay-free part, e.g. ``[12, 16]``
``delay_samples``         input delay per axis, samples
``axis_names``            e.g. ``["x", "y"]``
``du_max_V``              slew-rate (increment) limit, control volts per sample
``u_max_V``               input saturation, control volts (symmetric)
``sensor_m_per_V``        metres of stage travel per sensor volt
``format``                ``"afmscan-stage-model"``; ``format_version`` = 1
========================  ==========================================================

Inputs are control volts, outputs sensor volts; multiply outputs by
``sensor_m_per_V`` for metres.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .._shared.cache import cache_key, quantize
from .._shared.errors import InputError
from .._shared.fileio import atomic_open
from .axis import AxisModel, dc_gain, delay_block, first_resonance_Hz
from .._shared.npz import check_npz_budget

__all__ = ["StageModel", "assemble_stage", "save_model", "load_model", "delay_block", "check_usable"]

FORMAT = "afmscan-stage-model"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class StageModel:
    """A decoupled multi-axis stage model in the form of the paper's eq. (1).

    Attributes
    ----------
    axes : tuple of AxisModel
        The SISO axes (delay-free realisation plus delay), in state order.
    du_max_V : float
        Slew-rate limit: largest ``|u(k) - u(k-1)|`` in control volts per sample.
    u_max_V : float
        Input saturation in control volts (symmetric).
    sensor_m_per_V : float
        Metres of stage travel per sensor volt.
    """

    axes: tuple
    du_max_V: float
    u_max_V: float = 10.0
    sensor_m_per_V: float = 5e-6

    def __post_init__(self):
        axes = tuple(self.axes)
        if not axes or not all(isinstance(a, AxisModel) for a in axes):
            raise InputError("a stage model needs at least one AxisModel")
        if len({a.Ts_s for a in axes}) != 1:
            raise InputError("all axes must share one sample period")
        if len({a.name for a in axes}) != len(axes):
            raise InputError("axis names must be unique")
        for name, v in (("du_max_V", self.du_max_V), ("u_max_V", self.u_max_V),
                        ("sensor_m_per_V", self.sensor_m_per_V)):
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"{name} must be a positive number, got {v!r}")
        object.__setattr__(self, "axes", axes)
        A, B, C = self._assemble()
        for name, m in (("A", A), ("B", B), ("C", C)):
            m.setflags(write=False)
            object.__setattr__(self, "_" + name, m)

    def _assemble(self):
        blocks = [delay_block(a.A, a.B, a.delay_samples) for a in self.axes]
        n = sum(b[0].shape[0] for b in blocks)
        m = len(blocks)
        A = np.zeros((n, n))
        B = np.zeros((n, m))
        C = np.zeros((m, n))
        i = 0
        for k, ((Ab, Bb), ax) in enumerate(zip(blocks, self.axes)):
            nb = Ab.shape[0]
            A[i:i + nb, i:i + nb] = Ab
            B[i:i + nb, k] = Bb[:, 0]
            C[k, i:i + ax.order] = ax.C[0]
            i += nb
        return A, B, C

    def fingerprint(self):
        """A portable key of the stage: its axes' :meth:`AxisModel.fingerprint` and the limits as given.

        The one key of a stage model for every cache (sweeps, ``compare``, the inverse-optimal
        weights): equal on every machine for the same model, whatever the last bits of its
        computed arrays.
        """
        return cache_key("stage", tuple(a.fingerprint() for a in self.axes), repr(float(self.du_max_V)),
                         repr(float(self.u_max_V)), repr(float(self.sensor_m_per_V)))[:24]

    def fingerprint_with(self, truth=None, extra=None):
        """A portable key of everything a result on this stage depends on: model, truth plant, weights.

        The model enters by :meth:`fingerprint`, the truth plant by its configuration as given, and
        ``extra`` values (e.g. computed weights) by ``repr``, float arrays through
        :func:`afmscan._shared.cache.quantize`: never the last bits of computed floats. Built by the
        one key builder, :func:`afmscan._shared.cache.cache_key`.

        Parameters
        ----------
        truth : TruthPlant, optional
        extra : sequence, optional

        Returns
        -------
        str
            16 hex digits.

        Examples
        --------
        >>> from afmscan.stage.npxy100a import npxy100a
        >>> m = npxy100a()
        >>> m.fingerprint_with(extra=["output"]) == m.fingerprint_with(extra=["output"])
        True
        >>> m.fingerprint_with(extra=["output"]) != m.fingerprint_with(extra=["inverse-optimal"])
        True
        """
        parts = [self.fingerprint()]
        if truth is not None:
            parts.append(repr(truth.config))
        if extra is not None:
            parts.extend(quantize(v) if isinstance(v, np.ndarray) else repr(v) for v in extra)
        return cache_key("model", *parts)[:16]

    # the MIMO matrices of eq. (1)
    @property
    def A(self):
        return self._A

    @property
    def B(self):
        return self._B

    @property
    def C(self):
        return self._C

    @property
    def D(self):
        return np.zeros((self.n_outputs, self.n_inputs))

    @property
    def Ts_s(self) -> float:
        return self.axes[0].Ts_s

    @property
    def n_states(self) -> int:
        return self._A.shape[0]

    @property
    def n_inputs(self) -> int:
        return len(self.axes)

    n_outputs = n_inputs

    @property
    def axis_names(self):
        return tuple(a.name for a in self.axes)

    @property
    def orders(self):
        return {a.name: a.order for a in self.axes}

    def axis_slice(self, name_or_index):
        """Slice of the MIMO state vector belonging to one axis (its states and register)."""
        k = self._index(name_or_index)
        start = sum(a.order + a.delay_samples for a in self.axes[:k])
        a = self.axes[k]
        return slice(start, start + a.order + a.delay_samples)

    def axis(self, name_or_index) -> AxisModel:
        return self.axes[self._index(name_or_index)]

    def _index(self, name_or_index):
        if isinstance(name_or_index, str):
            names = self.axis_names
            if name_or_index not in names:
                raise InputError(f"unknown axis {name_or_index!r}; axes are {', '.join(names)}")
            return names.index(name_or_index)
        return int(name_or_index)

    def dc_gains(self):
        """DC gain per axis in sensor volts per control volt."""
        return {a.name: float(dc_gain(a.A, a.B, a.C)[0, 0]) for a in self.axes}

    def facts(self):
        """A JSON-ready summary of the model (what ``afmscan model --json`` prints)."""
        delays = {a.name: a.delay_samples for a in self.axes}
        dcg = self.dc_gains()
        poles = np.linalg.eigvals(self.A)
        return {
            "n_states": self.n_states,
            "n_inputs": self.n_inputs,
            "n_outputs": self.n_outputs,
            "axes": list(self.axis_names),
            "order": self.orders,
            "delay_samples": delays[self.axis_names[0]] if len(set(delays.values())) == 1 else delays,
            "Ts_s": self.Ts_s,
            "sample_rate_Hz": 1.0 / self.Ts_s,
            "dc_gain": dcg,
            "dc_gain_m_per_V": {k: v * self.sensor_m_per_V for k, v in dcg.items()},
            "first_resonance_Hz": {a.name: first_resonance_Hz(a.A, a.Ts_s) for a in self.axes},
            "du_max_V": self.du_max_V,
            "u_max_V": self.u_max_V,
            "sensor_m_per_V": self.sensor_m_per_V,
            "max_pole_magnitude": float(np.max(np.abs(poles))),
            "stable": bool(np.max(np.abs(poles)) < 1.0),
            "units": {"input": "control V", "output": "sensor V", "time": "s",
                      "position": "m = sensor V * sensor_m_per_V"},
        }


def assemble_stage(axes, du_max_V, u_max_V=10.0, sensor_m_per_V=5e-6):
    """Combine SISO axes into the block-diagonal model of eq. (1)."""
    return StageModel(tuple(axes), float(du_max_V), float(u_max_V), float(sensor_m_per_V))


def save_model(model: StageModel, path, overwrite=False):
    """Write ``model`` to ``path`` (``.npz``) atomically; see the module docstring for keys.

    An existing file is replaced only with ``overwrite``.
    """
    path = os.fspath(path)
    if not path.endswith(".npz"):
        raise InputError(f"model files are .npz, got {path!r}")
    with atomic_open(path, "wb", overwrite=overwrite) as fh:
        np.savez(
            fh,
        format=np.array(FORMAT), format_version=np.array(FORMAT_VERSION),
        A=model.A, B=model.B, C=model.C, D=model.D, Ts=np.array(model.Ts_s),
        orders=np.array([a.order for a in model.axes]),
        delay_samples=np.array([a.delay_samples for a in model.axes]),
        axis_names=np.array(model.axis_names),
        du_max_V=np.array(model.du_max_V), u_max_V=np.array(model.u_max_V),
        sensor_m_per_V=np.array(model.sensor_m_per_V),
        )


def _split_axis(A, B, C, start, n, nd, k, name):
    """Recover one axis' (A_i, B_i, C_i) from the MIMO matrices, checking eq. (1)."""
    blk = slice(start, start + n + nd)
    A_blk = A[blk, blk]
    A_i = A_blk[:n, :n]
    B_i = A_blk[:n, n:n + 1]
    A_ref, B_ref = delay_block(A_i, B_i, nd)
    if not np.allclose(A_blk, A_ref, rtol=0, atol=1e-12) or not np.allclose(B[blk, k:k + 1], B_ref, atol=1e-12):
        raise InputError(f"axis {name!r}: A/B do not have the delay-register structure of eq. (1)")
    mask = np.ones(A.shape[0], bool)
    mask[blk] = False
    if np.any(A[blk][:, mask]) or np.any(A[mask][:, blk]):
        raise InputError(f"axis {name!r} is coupled to another axis; afmscan models decoupled axes")
    C_i = C[k:k + 1, start:start + n]
    if np.any(C[k, start + n:start + n + nd]):
        raise InputError(f"axis {name!r}: C must not read the delay register")
    return A_i, B_i, C_i


def check_usable(model: StageModel, source="the stage model"):
    """Refuse models the controller and the simulator cannot work with.

    Raises
    ------
    ValueError
        If an axis is unstable in open loop (afmscan models piezo stages, which are; the
        truth plant's balanced realisation needs it), has no input or output (not
        stabilisable or not detectable), or has a zero DC gain (it could not hold a
        setpoint: eq. (4) has no solution).
    """
    for a in model.axes:
        rho = float(np.max(np.abs(np.linalg.eigvals(a.A))))
        if not rho < 1.0:
            raise InputError(f"{source}: axis {a.name!r} is unstable in open loop (largest |pole| "
                             f"{rho:.4f}); afmscan needs a stable stage model (all |poles| < 1)")
        if not np.any(a.B) or not np.any(a.C):
            raise InputError(f"{source}: axis {a.name!r} has {'no input (B = 0)' if not np.any(a.B) else 'no output (C = 0)'}"
                             f", so no controller can move it")
        g = float(dc_gain(a.A, a.B, a.C)[0, 0])
        if abs(g) < 1e-6:
            raise InputError(f"{source}: axis {a.name!r} has a zero DC gain ({g:.2g} V/V), so it cannot "
                             f"hold a setpoint")
    return model


def load_model(path) -> StageModel:
    """Read a model written by :func:`save_model` (or ``afmscan identify --out``).

    Raises
    ------
    ValueError
        If the file is missing keys, has inconsistent dimensions, or is not of the form
        of eq. (1).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"model file not found: {path}")
    check_npz_budget(path)                      # array sizes from the headers, before decompressing
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as exc:  # zipfile/pickle errors: not a model file
        raise InputError(f"cannot read model file {path}: {type(exc).__name__}: {exc}") from None
    with data:
        missing = [k for k in ("A", "B", "C", "Ts", "orders", "delay_samples") if k not in data]
        if missing:
            raise InputError(f"model file {path} lacks keys {', '.join(missing)}")
        key = "A"
        try:
            mats = []
            for key in ("A", "B", "C"):
                mats.append(np.asarray(data[key], float))
            A, B, C = mats
            key = "Ts"
            Ts = float(data["Ts"])
            key = "orders"
            orders = [int(v) for v in np.atleast_1d(data["orders"])]
            key = "delay_samples"
            delays = [int(v) for v in np.atleast_1d(data["delay_samples"])]
            if len(delays) == 1 and len(orders) > 1:
                delays = delays * len(orders)
            key = "axis_names"
            names = [str(v) for v in np.atleast_1d(data["axis_names"])] if "axis_names" in data else \
                ["x", "y", "z"][:len(orders)]
            extra = {}
            for key, default in (("du_max_V", 0.198), ("u_max_V", 10.0), ("sensor_m_per_V", 5e-6)):
                extra[key] = float(data[key]) if key in data else default
            du_max, u_max, m_per_V = extra["du_max_V"], extra["u_max_V"], extra["sensor_m_per_V"]
        except (TypeError, ValueError, IndexError, OverflowError) as exc:
            raise InputError(f"model file {path}: {key!r} is not a number or array of numbers of the right "
                             f"kind ({type(exc).__name__})") from None
    if A.ndim != 2 or B.ndim != 2 or C.ndim != 2:
        raise InputError(f"model file {path}: A, B and C must be matrices, got {A.ndim}-D, {B.ndim}-D and "
                         f"{C.ndim}-D arrays")
    if any(o < 1 for o in orders) or any(d < 0 for d in delays):
        raise InputError(f"model file {path}: orders must be >= 1 and delays >= 0, got {orders} and {delays}")
    n = sum(orders) + sum(delays)
    m = len(orders)
    if len(delays) != m or len(names) != m:
        raise InputError(f"model file {path}: orders, delay_samples and axis_names disagree in length")
    if A.shape != (n, n) or B.shape != (n, m) or C.shape != (m, n):
        raise InputError(
            f"model file {path}: expected A {n}x{n}, B {n}x{m}, C {m}x{n} for orders {orders} "
            f"and delays {delays}, got A {A.shape[0]}x{A.shape[1]}, B {B.shape}, C {C.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(C))):
        raise InputError(f"model file {path} contains NaN or infinite values")
    axes = []
    start = 0
    for k, (n_i, nd, name) in enumerate(zip(orders, delays, names)):
        A_i, B_i, C_i = _split_axis(A, B, C, start, n_i, nd, k, name)
        axes.append(AxisModel(name, A_i, B_i, C_i, nd, Ts))
        start += n_i + nd
    return check_usable(StageModel(tuple(axes), du_max, u_max, m_per_V), f"model file {path}")
