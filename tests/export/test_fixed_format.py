"""--fixed Qm.n: the mapping to afmscan's fixed-point design and the limits it refuses."""

import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.export.fixed import default_z_max, fixed_tables, parse_qformat


def test_parse():
    assert parse_qformat("Q3.28") == (3, 28) and parse_qformat("q2.13") == (2, 13)
    for bad in ("3.28", "Q3", "Q3.x", "Q-1.5", ""):
        with pytest.raises(InputError, match="Qm.n"):
            parse_qformat(bad)


def test_mapping_and_blocks(controller):
    fx = fixed_tables(controller, "Q3.20", z_max=30.0)
    fp = fx.fp
    assert fp.word == 24 and fp.fmt_v.describe() == "Q3.20" and fp.fmt_M.describe() == "Q1.22"
    assert fp.fmt_z.int_bits == 5                                # holds 30
    H, Phi, index = controller.mimo_qp()
    m = len(controller.axes)
    for k in range(m):                                           # the per-axis blocks are the MIMO tables'
        rows = np.arange(controller.config.horizon) * m + k
        np.testing.assert_array_equal(fx.M_int[k], fp.M_int[np.ix_(rows, rows)])
        np.testing.assert_array_equal(fx.Phi_int[k], fp.Phi_int[np.ix_(rows, index[k])])


def test_default_z_max_covers_the_largest_swing(controller):
    z = default_z_max(controller, headroom=1.0)
    assert 1.0 < z < 100.0
    assert default_z_max(controller) == pytest.approx(1.25 * z)


@pytest.mark.parametrize("q,limit", [("Q3.29", "at most 32"), ("Q1.30", "at least 2 integer bits"),
                                     ("Q2.2", "too small for the tables"), ("Q3.0", "fraction bit")])
def test_refusals_name_the_limit(controller, q, limit):
    with pytest.raises(InputError, match=limit) as e:
        fixed_tables(controller, q, z_max=23.0)
    assert "\n" not in str(e.value)


def test_too_small_gives_the_smallest_word_that_works(controller):
    """(At the default, kappa 16.6, the tables fit down to 6 bits; at kappa 5 900 12 bits were too
    few, test_bad_input keeps that case at --tuning paper-contrast.)"""
    with pytest.raises(InputError) as e:
        fixed_tables(controller, "Q2.2", z_max=23.0)
    w = int(str(e.value).split("smallest word for these tables is ")[1].split()[0])
    fixed_tables(controller, f"Q2.{w - 3}", z_max=23.0)            # works
    with pytest.raises(InputError, match="too small"):
        fixed_tables(controller, f"Q2.{w - 4}", z_max=23.0)


def test_early_exit_has_no_fixed_point_kernel(stage_model):
    from afmscan.control import MPCConfig, design_controller

    ctrl = design_controller(stage_model, MPCConfig(horizon=6, weighting="output", gamma=0.06, fgm_tol_V=1e-4))
    with pytest.raises(InputError, match="J_max"):
        fixed_tables(ctrl, "Q3.28", z_max=20.0)
