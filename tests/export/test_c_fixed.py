"""The fixed-point export: bit for bit against afmscan's fixed-point kernel."""

import numpy as np
import pytest

from afmscan.export.job import render_export
from afmscan.export.verify import run_replay
from afmscan.control.fixed_point import fgm_fixed


@pytest.mark.parametrize("qformat", ["Q3.28", "Q4.19", "Q2.13"])
def test_fgm_bit_for_bit_against_the_kernel(tmp_path, cc, build, controller, loop_with_dropout, qformat):
    log = loop_with_dropout
    files, t = render_export(controller, qformat)
    fp = t.fixed.fp
    m_, n_ = (int(x) for x in qformat[1:].split("."))
    assert fp.word == m_ + n_ + 1 and fp.fmt_v.describe() == qformat       # the documented mapping
    exe = build(files, tmp_path / "b", cc)
    Z, W0 = fp.quantize_state(log["xi"]), fp.quantize_iterate(log["U0"])
    ref = fgm_fixed(fp, Z, W0, t.J_max)[:, -1]                              # numba kernel
    U_int, _ = run_replay(exe, "int", np.hstack([Z, W0]), integer=True)
    np.testing.assert_array_equal(U_int, ref)
    # the double API: quantise, integer FGM, back to volts, exactly as afmscan's FixedPointFGM does
    U_V, _ = run_replay(exe, "fgm", np.hstack([log["xi"], log["U0"]]))
    np.testing.assert_array_equal(U_V, fp.to_volts(ref))
    # rounding and saturation are exercised, not only easy values
    assert np.any(np.abs(ref) == fp.ub_int[0]) and np.any((ref != 0) & (np.abs(ref) < fp.ub_int[0]))


def test_fixed_step(tmp_path, cc, build, controller, loop_with_dropout):
    """afmscan_step in fixed point: every sample's FGM bit for bit on the step's own xi and U0,
    the warm start the shifted last solution, u = u_prev + du, and close to the float loop."""
    log = loop_with_dropout
    files, t = render_export(controller, "Q3.28")
    fp = t.fixed.fp
    exe = build(files, tmp_path / "b", cc)
    out, _ = run_replay(exe, "step", np.hstack([log["y"], log["r"]]))
    m, nx, nu = t.m, t.nx, t.nu
    u, xi, U0, U = out[:, :m], out[:, m:m + nx], out[:, m + nx:m + nx + nu], out[:, m + nx + nu:]
    ref = fp.to_volts(fgm_fixed(fp, fp.quantize_state(xi), fp.quantize_iterate(U0), t.J_max)[:, -1])
    np.testing.assert_array_equal(U, ref)
    shifted = np.hstack([U[:-1, m:], U[:-1, -m:]])
    np.testing.assert_array_equal(U0[1:], np.clip(shifted, -t.du_max_V, t.du_max_V))
    u_prev = np.vstack([np.zeros(m), u[:-1]])
    np.testing.assert_array_equal(u, u_prev + U[:, :m])
    # a 32-bit FGM tracks the float controller closely (measured ~4e-5 du_max over this run)
    assert np.max(np.abs(u - log["u"])) <= 1e-3 * t.du_max_V


def test_fixed_tables_in_json(controller):
    import json

    files, t = render_export(controller, "Q3.28")
    doc = json.loads(files["tables.json"])["fixed_point"]
    assert doc["word_bits"] == 32 and doc["formats"]["iterates"] == "Q3.28"
    for k, ax in enumerate(doc["axes"]):
        np.testing.assert_array_equal(np.array(ax["M_int"]), t.fixed.M_int[k])
        np.testing.assert_array_equal(np.array(ax["Phi_int"]), t.fixed.Phi_int[k])
    assert max(abs(v) for row in doc["M_int_mimo"] for v in row) < 2 ** 31
