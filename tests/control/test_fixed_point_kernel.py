"""The fixed-point FGM kernel (numba) against its numpy twin, bit for bit."""

import numpy as np
import pytest

from afmscan.control.fixed_point import fgm_fixed


@pytest.mark.parametrize("W", [8, 12, 16, 20, 24, 28, 32])
def test_kernel_equals_numpy_twin_bit_for_bit(fgm_setup, W, fixed_design):
    ctrl, qps = fgm_setup
    xi = qps["xi_e"][qps["index"]]
    # a deliberately small state range forces saturation of z and f at short words
    for z_max in (None, 0.25):
        fp = fixed_design(qps, ctrl, W, z_max)
        Z = fp.quantize_state(xi)
        U0 = fp.quantize_iterate(qps["U0"])
        a = fgm_fixed(fp, Z, U0, 40, "numba")
        b = fgm_fixed(fp, Z, U0, 40, "numpy")
        assert a.dtype == b.dtype == np.int64
        assert np.array_equal(a, b)
        assert np.all(np.abs(a) <= fp.ub_int)
