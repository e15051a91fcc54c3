import numpy as np
import pytest

from afmscan.control import MPCConfig, design_controller
from afmscan.stage.truth import truth_plant
from afmscan.studies.fgm_accuracy import trajectory_qps
from afmscan.studies.fixed_point import design_fixed_point, state_scaling


@pytest.fixture(scope="session")
def setup(stage_model):
    """A small controller (N = 8, output weighting) and the QPs of a 5 um closed-loop step."""
    ctrl = design_controller(stage_model, MPCConfig(horizon=8, weighting="output", gamma=1.0))
    qps = trajectory_qps(ctrl, truth_plant(stage_model), 5e-6, 0.01, 0, n_states=12, window_s=0.006)
    return ctrl, qps


@pytest.fixture(scope="session")
def fixed_design():
    """``fixed_design(qps, ctrl, W, z_max=None, **kw)``: the fixed-point FGM of those QPs at W bits."""
    def make(qps, ctrl, W, z_max=None, **kw):
        T = state_scaling(ctrl)
        zm = np.abs(qps["xi_e"] * T).max() if z_max is None else z_max
        return design_fixed_point(qps["H"], qps["Phi"], qps["du_max"], W, T, zm, qps["L"], qps["mu"], **kw)
    return make
