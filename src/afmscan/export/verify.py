"""Compile an export and check it against afmscan; time it against the numba kernels.

* :func:`build_export` writes the sources to a build folder and compiles ``replay`` with
  ``cc -std=c99 -pedantic -Wall -Wextra -Werror -O2`` (:data:`CFLAGS`);
* :func:`run_replay` feeds it rows on stdin and parses what it prints (17 significant
  digits, so doubles read back exactly);
* :func:`verify_export` runs afmscan's closed loop (numba kernel, float FGM) on a sequence
  of steps with every QP logged (:func:`afmscan.sim.closed_loop.simulate`, ``log_qp=True``,
  the data of ``afmscan step --save-qp``) and compares

  - ``afmscan_fgm`` on every logged QP (``xi``, ``U0``) with the logged solution ``U``:
    float, largest ``|dU| / du_max``; fixed point, the integers of ``afmscan_fgm_int`` with
    afmscan's fixed-point kernel (:func:`afmscan.control.fixed_point.fgm_fixed`) on the same
    quantised data, and ``afmscan_fgm`` with the kernel's result in volts, both bit for bit;
  - ``afmscan_step`` fed the loop's measured outputs ``y`` and references ``r``, sample by
    sample, with the loop's ``u``, ``xi``, ``U0`` and ``U`` (float: to ~1e-9 of ``du_max``;
    fixed point: each sample's FGM bit for bit on the C step's own ``xi`` and ``U0``, and how
    far its ``u`` is from the float loop's);

  and times, in one run, the C functions (CPU time, ``clock()``) against their numba peers:
  ``afmscan_fgm`` per QP against the closed loop's own FGM
  (:func:`afmscan.control.fgm.fgm_solve_axes_batch`; per axis
  :func:`afmscan.control._fgm_kernel.fgm_batch` with an early exit) on the same
  QPs (``q = Phi xi`` computed beforehand for numba, by the C inside), and ``afmscan_step``
  per sample against the numba closed loop's per-sample cost (which also simulates the
  truth plant and amplifier).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time

import numpy as np

from .._shared.errors import InputError
from ..control.fgm import fgm_solve_axes_batch
from ..control.fixed_point import fgm_fixed
from ..sim.closed_loop import run_arrays, simulate
from ..sim.packing import initial_state, pack_loop
from ..sim.qp_log import qp_log_arrays
from ..stage.disturbance_stream import DisturbanceStream
from ..stage.truth import truth_plant

__all__ = ["CFLAGS", "find_cc", "build_export", "run_replay", "verification_setpoints", "closed_loop_log",
           "verify_export"]

CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2")


def find_cc(required=False):
    """The C compiler ``cc`` (``$CC`` if set), or None; ``required`` raises InputError instead."""
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None and required:
        raise InputError("--verify needs a C compiler: 'cc' is not on PATH (set CC to use another)")
    return cc


def build_export(files, build_dir, cc=None, flags=CFLAGS):
    """Write ``files`` (name -> text) into ``build_dir`` and compile ``replay``; returns its path.

    Raises
    ------
    RuntimeError
        If the compiler fails (its messages in the exception: a bug in the generator).
    """
    cc = cc or find_cc(required=True)
    for name, text in files.items():
        with open(os.path.join(build_dir, name), "w", encoding="utf-8") as fh:
            fh.write(text)
    exe = os.path.join(build_dir, "replay")
    cmd = [cc, *flags, "afmscan_mpc.c", "replay.c", "-o", "replay", "-lm"]
    p = subprocess.run(cmd, cwd=build_dir, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{p.stderr}")
    return exe


def _rows_text(rows, integer=False):
    rows = np.atleast_2d(rows)
    if integer:
        return "\n".join(" ".join(str(int(v)) for v in r) for r in rows) + "\n"
    return "\n".join(" ".join(repr(float(v)) for v in r) for r in rows) + "\n"


def run_replay(exe, mode, rows, repeat=0, integer=False):
    """Run ``replay MODE`` on ``rows``; returns (printed rows as an array, seconds per call or None)."""
    args = [exe, mode] + (["--repeat", str(int(repeat))] if repeat else [])
    p = subprocess.run(args, input=_rows_text(rows, integer), capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"replay {mode} failed ({p.returncode}): {p.stderr.strip()}")
    dtype = np.int64 if mode == "int" else float
    out = np.array([[dtype(v) for v in line.split()] for line in p.stdout.splitlines() if line.strip()])
    sec = None
    for line in p.stderr.splitlines():
        if line.startswith("seconds_per_call"):
            sec = float(line.split()[1])
    return out, sec


def verification_setpoints(model, dwell_s=0.01):
    """Steps of both axes that make the slew constraint active and inactive in turn (metres):
    to (20, -15) um, (-25, 20) um, (0.5, 0.3) um, (5, -5) um, each held ``dwell_s`` (scaled
    down for a stage whose travel is under 30 um)."""
    targets = np.array([[20e-6, -15e-6], [-25e-6, 20e-6], [0.5e-6, 0.3e-6], [5e-6, -5e-6]])
    travel = model.u_max_V * min(model.dc_gains().values()) * model.sensor_m_per_V
    targets = targets * min(1.0, travel / 30e-6)
    m = model.n_inputs
    targets = np.resize(targets.T, (m, len(targets))).T     # any number of axes
    n = int(round(dwell_s / model.Ts_s))
    return np.repeat(targets, n, axis=0)


def closed_loop_log(controller, setpoints_m, seed=0):
    """afmscan's closed loop (numba kernel) with every QP logged, in the MIMO ordering.

    Returns
    -------
    dict
        ``y``, ``r`` (sensor V), ``u``, ``du`` (control V), and ``xi_e``, ``U0``, ``U`` as
        :func:`afmscan.sim.qp_log.qp_log_arrays` gives them (what ``--save-qp`` writes).
    """
    res = simulate(controller, truth_plant(controller.model), setpoints_m, seed=seed, log_qp=True)
    qp = qp_log_arrays(controller, res)
    return {"y": res.y_V, "r": res.r_V, "u": res.u_V, "du": res.du_V, "xi_e": qp["xi_e"], "U0": qp["U0"],
            "U": qp["U"]}


def _split_step(out, t):
    m, nx, nu = t.m, t.nx, t.nu
    return out[:, :m], out[:, m:m + nx], out[:, m + nx:m + nx + nu], out[:, m + nx + nu:]


def _cpu_time(fn, repeat):
    t0 = time.process_time()
    for _ in range(repeat):
        fn()
    return (time.process_time() - t0) / repeat


def _numba_fixed_timing(fixed, log, J, repeat):
    fp = fixed.fp
    Z, W0 = fp.quantize_state(log["xi_e"]), fp.quantize_iterate(log["U0"])
    fgm_fixed(fp, Z[:2], W0[:2], J)                           # compile
    return _cpu_time(lambda: fgm_fixed(fp, Z, W0, J), repeat) / len(Z)


def _numba_timings(controller, log, repeat):
    from ..control._fgm_kernel import fgm_batch  # numba: only to time the kernels

    m = len(controller.axes)
    n = len(log["xi_e"])
    cfg = controller.config
    H, Phi, index = controller.mimo_qp()
    per_axis = []
    for k, a in enumerate(controller.axes):
        Q = np.ascontiguousarray(log["xi_e"][:, index[k]] @ a.Phi.T)
        U0 = np.ascontiguousarray(log["U0"][:, k::m])
        per_axis.append((np.ascontiguousarray(a.fgm.M), a.fgm.inv_L, a.fgm.beta, Q, a.du_max_V, U0))
    if cfg.fgm_tol_V == 0 and m == 2:
        # what the closed loop runs: both axes at once (unrolled where the horizon has a kernel)
        Q = np.ascontiguousarray(np.stack([p[3] for p in per_axis], axis=1))
        U0 = np.ascontiguousarray(np.stack([p[5] for p in per_axis], axis=1))
        datas = [a.fgm for a in controller.axes]
        du = [a.du_max_V for a in controller.axes]
        fgm_solve_axes_batch(datas, Q[:2], du, U0[:2], cfg.J_max)                 # compile
        fgm_s = _cpu_time(lambda: fgm_solve_axes_batch(datas, Q, du, U0, cfg.J_max), repeat) / n
    else:
        for args in per_axis:                               # compile
            fgm_batch(*args, cfg.J_max, cfg.fgm_tol_V)
        fgm_s = _cpu_time(lambda: [fgm_batch(*args, cfg.J_max, cfg.fgm_tol_V) for args in per_axis], repeat) / n
    truth = truth_plant(controller.model)
    arrays = pack_loop(controller, truth, "mpc")
    stream = DisturbanceStream(truth, 0, True)
    drift, noise = stream.peek(n)
    r = log["r"]
    run_arrays(arrays, initial_state(arrays), r, drift, noise)             # compile
    loop_s = _cpu_time(lambda: run_arrays(arrays, initial_state(arrays), r, drift, noise), repeat) / n
    return fgm_s, loop_s


def verify_export(controller, files, t, setpoints_m=None, repeat=20, timing=True, progress=None):
    """Compile the export ``files`` and check it against afmscan (module docstring).

    Parameters
    ----------
    controller : StageController
        The design that was exported.
    files : dict
        File name -> text (:func:`afmscan.export.job.render_export`).
    t : ControllerTables
    setpoints_m : ndarray (n, m), optional
        References of the closed loop (default :func:`verification_setpoints`).
    repeat : int
        Passes over the logged samples for the timings.
    timing : bool

    Returns
    -------
    dict
        JSON-ready figures.
    """
    say = progress or (lambda msg: None)
    r_m = verification_setpoints(controller.model) if setpoints_m is None else np.asarray(setpoints_m, float)
    say(f"afmscan closed loop, {len(r_m)} samples with their QPs")
    log = closed_loop_log(controller, r_m)
    du = t.du_max_V
    qp_in = np.hstack([log["xi_e"], log["U0"]])
    step_in = np.hstack([log["y"], log["r"]])
    out = {"samples": int(len(r_m)), "cflags": " ".join(CFLAGS),
           "constraint_active_fraction": float(np.mean(np.any(np.abs(log["U"]) >= du * (1 - 1e-12), axis=1)))}
    with tempfile.TemporaryDirectory(prefix="afmscan-export-") as build:
        say("compiling with cc")
        exe = build_export({k: v for k, v in files.items() if k.endswith((".c", ".h"))}, build)
        say("replaying the logged QPs and samples")
        U_c, fgm_s = run_replay(exe, "fgm", qp_in, repeat if timing else 0)
        step_out, step_s = run_replay(exe, "step", step_in, repeat if timing else 0)
        u_c, xi_c, U0_c, Us_c = _split_step(step_out, t)
        if t.fixed is None:
            out["fgm_max_abs_error_over_du_max"] = float(np.max(np.abs(U_c - log["U"])) / du)
            out["step"] = {
                "u_max_abs_error_over_du_max": float(np.max(np.abs(u_c - log["u"])) / du),
                "du_max_abs_error_over_du_max": float(np.max(np.abs(np.diff(np.vstack([np.zeros(t.m), u_c]), axis=0)
                                                                  - log["du"])) / du),
                "U_max_abs_error_over_du_max": float(np.max(np.abs(Us_c - log["U"])) / du),
                "xi_max_rel_error": float(np.max(np.abs(xi_c - log["xi_e"])) / max(1e-300, np.max(np.abs(log["xi_e"])))),
            }
        else:
            fp = t.fixed.fp
            Z = fp.quantize_state(log["xi_e"])
            W0 = fp.quantize_iterate(log["U0"])
            ref = fgm_fixed(fp, Z, W0, t.J_max)[:, -1]
            Ui_c, _ = run_replay(exe, "int", np.hstack([Z, W0]), integer=True)
            out["fgm_int_mismatches"] = int(np.sum(Ui_c != ref))
            out["fgm_volts_mismatches"] = int(np.sum(U_c != fp.to_volts(ref)))
            out["fixed_vs_float_fgm_max_abs_error_over_du_max"] = float(np.max(np.abs(U_c - log["U"])) / du)
            ref_s = fp.to_volts(fgm_fixed(fp, fp.quantize_state(xi_c), fp.quantize_iterate(U0_c), t.J_max)[:, -1])
            out["step"] = {
                "fgm_mismatches": int(np.sum(Us_c != ref_s)),
                "u_vs_float_loop_max_abs_error_over_du_max": float(np.max(np.abs(u_c - log["u"])) / du),
            }
        out["n_qps"] = int(len(qp_in))
    if timing:
        say("timing the numba peers")
        nb_fgm, nb_loop = _numba_timings(controller, log, max(1, repeat // 4))
        out["timing"] = {
            "c_fgm_us": fgm_s * 1e6, "numba_fgm_batch_us": nb_fgm * 1e6, "fgm_ratio_c_over_numba": fgm_s / nb_fgm,
            "c_step_us": step_s * 1e6, "numba_closed_loop_sample_us": nb_loop * 1e6,
            "step_ratio_c_over_numba_loop": step_s / nb_loop,
            "note": "CPU time (clock() in C, process_time in Python) on a machine shared with other jobs; "
                    "numba's FGM gets q = Phi xi precomputed, its closed loop also simulates the truth plant",
        }
        if t.fixed is not None:
            nb_fx = _numba_fixed_timing(t.fixed, log, t.J_max, max(1, repeat // 4))
            out["timing"].update(numba_fixed_kernel_us=nb_fx * 1e6, fgm_ratio_c_over_numba_fixed=fgm_s / nb_fx,
                                 fixed_kernel_note="afmscan's integer kernel runs the dense MIMO QP "
                                                   "(zero blocks included) and keeps every iterate")
    return out
