"""Faults in the simulated hardware: the loop stays stable or says what it lost."""

from dataclasses import replace

import numpy as np
import pytest

from afmscan.control import MPCConfig, design_controller
from afmscan.control.estimator import EstimatorConfig
from afmscan.studies.faults import FAULT_CASES, mismatch_margins, run_fault_case
from afmscan.sim.step import step_report, step_response
from afmscan.stage.truth import TruthConfig, truth_plant


@pytest.fixture(scope="module")
def ctrl(stage_model):
    return design_controller(stage_model)


@pytest.mark.parametrize("name", ["resonances +10 %", "resonances -10 %", "gain +20 %", "gain -20 %",
                                  "delay +2 samples", "drift x20", "sensor spikes (200 nm, 20/s)",
                                  "sensor dropouts (0.4 ms, 5/s)"])
def test_default_mpc_tolerates(ctrl, name):
    r = run_fault_case(ctrl, FAULT_CASES[name])
    assert r["step_stable"], name
    assert all(t is not None for t in r["step_settle_time_abs_s"].values())
    assert r["scan_lost_targets"] == []


def test_large_mismatch_is_reported_not_hidden(ctrl):
    """Resonances 20 % low: the moves never settle, and the scan lists every lost target."""
    r = run_fault_case(ctrl, FAULT_CASES["resonances -20 %"])
    assert not r["step_stable"]
    assert len(r["scan_lost_targets"]) > 0


def test_dropouts_need_the_innovation_gate(stage_model):
    """Without the gate a dropout (reading 0 V) throws the stage off; with it, it coasts."""
    truth = truth_plant(stage_model, TruthConfig(dropout_rate_per_s=5.0))
    axes = stage_model.axis_names
    no_gate = design_controller(stage_model, MPCConfig(estimator=EstimatorConfig(innovation_gate_V=np.inf)))
    gated = design_controller(stage_model)
    bad = step_report(step_response(no_gate, truth, 5e-6, axes, 0.04), no_gate, 5e-6, axes)
    good = step_report(step_response(gated, truth, 5e-6, axes, 0.04), gated, 5e-6, axes)
    assert not bad["stable"] and good["stable"]


def test_sensor_faults_are_seeded(stage_model):
    truth = truth_plant(stage_model, TruthConfig(spike_rate_per_s=50.0, dropout_rate_per_s=20.0))
    c = design_controller(stage_model)
    a = step_response(c, truth, 2e-6, ("x", "y"), 0.02, seed=1)
    b = step_response(c, truth, 2e-6, ("x", "y"), 0.02, seed=1)
    np.testing.assert_array_equal(a.y_V, b.y_V)
    assert np.any(a.y_V == 0.0) or np.any(np.abs(np.diff(a.y_V, axis=0)) > 0.03)


def test_margins_of_the_default(ctrl):
    m = mismatch_margins(ctrl)
    assert m["gain_error"]["up"] >= 0.2 and m["gain_error"]["down"] <= -0.2
    assert m["resonance_shift"]["up"] >= 0.1 and m["resonance_shift"]["down"] <= -0.1
    assert m["extra_delay_samples"] >= 2


def test_output_weighting_is_fragile(stage_model):
    """Why the default is inverse-optimal: C'C weighting cancels the modes it was given."""
    c = design_controller(stage_model, MPCConfig(weighting="output", gamma=0.06))
    r = run_fault_case(c, replace(TruthConfig(), resonance_shift=0.10))
    assert not r["step_stable"]
