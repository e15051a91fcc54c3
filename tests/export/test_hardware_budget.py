"""The FPGA budget of a controller (afmscan.export.hardware_budget)."""

import pytest

from afmscan.control import MPCConfig, design_controller
from afmscan.export.hardware_budget import HardwareConfig, budget_for_controller, dsp_per_multiplier


def test_hardware_budget():
    assert [dsp_per_multiplier(w) for w in (16, 18, 19, 25, 32, 35, 36)] == [1, 1, 4, 4, 4, 4, 9]
    from afmscan.stage import npxy100a

    ctrl = design_controller(npxy100a(), MPCConfig(horizon=12))
    b = budget_for_controller(ctrl, 32, 20)
    assert b["macs"] == 24 and b["dsp_slices"] == 96 and b["dsp_fit"]      # the paper's 96 slices
    assert b["cycles_per_iteration"] == (24 + 1 + 4) + 1 + (2 + 4)
    assert b["fits_period"] and b["max_J_in_period"] >= 20
    assert budget_for_controller(ctrl, 18, 20)["dsp_slices"] == 24
    slow = budget_for_controller(ctrl, 32, 20, HardwareConfig(clock_Hz=10e6))
    assert not slow["fits_period"] and slow["max_J_in_period"] < 20
    with pytest.raises(ValueError):
        HardwareConfig(clock_Hz=0)
