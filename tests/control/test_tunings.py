"""Named tunings: what MPCConfig.named gives, and that each preset meets the claims of its note
(the paper-contrast J is the certificate's, so it cannot drift from its kappa silently)."""

import numpy as np
import pytest

from afmscan.control import MPCConfig, design_controller
from afmscan.control.mpc import DEFAULT_GAMMA, TUNING_NOTES, TUNINGS
from afmscan.studies.fgm_bounds import certified_contraction, certified_iterations_for_error, certified_kappa


def test_named_tunings_and_overrides():
    assert MPCConfig.named() == MPCConfig() == TUNINGS["default"]
    assert MPCConfig.named(None) == MPCConfig()
    assert set(TUNINGS) == set(TUNING_NOTES)
    c = MPCConfig.named("paper-contrast", J_max=40, horizon=None)
    assert (c.horizon, c.gamma, c.J_max) == (12, 30.0, 40)
    o = MPCConfig.named("default", weighting="output")
    assert o.weighting == "output" and o.gamma == DEFAULT_GAMMA["output"] and o.horizon == 4
    assert MPCConfig.named("default", weighting="output", gamma=0.2).gamma == 0.2
    assert MPCConfig.named("default", weighting="inverse-optimal").gamma == DEFAULT_GAMMA["inverse-optimal"]
    assert MPCConfig.for_weighting("inverse-optimal") == MPCConfig()
    with pytest.raises(ValueError, match="unknown tuning 'nope'; use one of default"):
        MPCConfig.named("nope")
    with pytest.raises(ValueError, match="weighting"):
        MPCConfig.named("default", weighting="cubic")


def test_paper_contrast_J_is_the_certificate(stage_model):
    """J_max of "paper-contrast" is the number of iterations that certifies a relative solution
    error <= 1e-2 from any start in the box at its kappa (the issue's accuracy target), kappa
    rounded up to KAPPA_DIGITS significant digits so that the count is the same on every CPU."""
    cfg = MPCConfig.named("paper-contrast")
    c = design_controller(stage_model, cfg)
    assert cfg.J_max == certified_iterations_for_error(c.kappa, 2 * cfg.horizon, 1e-2)
    # what the certificate means: the worst start in the box, ||U0 - U*|| = 2 du sqrt(n), at the
    # rounded kappa (an upper bound of the true one, so the bound holds for it too)
    k = certified_kappa(c.kappa)
    assert c.kappa <= k
    bound = lambda J: certified_contraction(k, J) * 2 * np.sqrt(2 * cfg.horizon)  # noqa: E731
    # the formula's margin: J is not next to a last-bit flip (both sides 1e-6 away from the target)
    assert bound(cfg.J_max) <= 1e-2 * (1 - 1e-6) and bound(cfg.J_max - 1) > 1e-2 * (1 + 1e-6)
    # kappa is not next to a rounding boundary either: a relative change of 1e-9 (far above a
    # last-bit difference) keeps the rounded value
    assert certified_kappa(c.kappa * (1 + 1e-9)) == certified_kappa(c.kappa * (1 - 1e-9)) == k
    # J = 20 certifies nothing at this kappa (a bound above 1)
    assert certified_contraction(c.kappa, 20) > 1


@pytest.mark.parametrize("name", ["default", "paper-table1"])
def test_converged_tunings_solve_the_8um_step_qps(stage_model, name):
    """Section V's rule: J_max iterations solve the QPs the closed loop poses, on the issue's
    target set (every QP of an 8 um step on both axes, 30 ms from the step on)."""
    from afmscan.stage.truth import truth_plant
    from afmscan.sim.qp_accuracy import step_qp_accuracy

    c = design_controller(stage_model, MPCConfig.named(name))
    s = step_qp_accuracy(c, truth_plant(stage_model), 8e-6, 0.03, seed=0)
    assert s["n_qp"] == 750
    assert s["error"]["p99"] <= 1e-2 and s["cost_gap"]["p99"] <= 1e-3
    if name == "default":                 # its docstring's claims: p99 1.2e-3, max 4.3e-3
        assert s["error"]["p99"] <= 2e-3 and s["error"]["max"] <= 1e-2
        assert certified_contraction(c.kappa, c.config.J_max) < 0.3
