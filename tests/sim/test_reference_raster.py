"""The kinematic reference raster agrees with the closed-loop raster at 1 Hz, and carries the z errors."""

import pytest

from afmscan.recon.metrics import image_metrics
from afmscan.sim.reference_raster import simulate_reference_raster
from afmscan.sim.scan import ScanTiming
from afmscan.sim.specimens import cs20ng_specimen
from afmscan.sim.z_errors import ZErrors


@pytest.fixture(scope="module")
def spec():
    s = cs20ng_specimen((48, 48), 0.5e-6, pitch_m=200e-9, hole_radius_m=60e-9)
    return s.z_m - s.z_m.mean(), (s.x_size_m, s.y_size_m)


def test_it_agrees_with_the_closed_loop_raster_at_1_Hz(spec, stage_model):
    """At 1 Hz the x-y errors of the stage do not reach the image (module docstring): the two images
    score alike against the specimen and agree with each other to the noise."""
    from afmscan.control import design_controller
    from afmscan.sim.raster import simulate_raster
    from afmscan.stage.truth import truth_plant

    z, size = spec
    tm = ScanTiming()
    kin = simulate_reference_raster(z, size, stage_model.Ts_s, 1.0, timing=tm, seed=1)
    cl = simulate_raster(z, size, design_controller(stage_model), truth_plant(stage_model), 1.0, "mpc", 1,
                         tm.height_noise_m_rms, z_bandwidth_Hz=tm.z_bandwidth_Hz).image_m
    a, b = image_metrics(z, kin)["psnr_db"], image_metrics(z, cl)["psnr_db"]
    assert abs(a - b) < 0.5, (a, b)
    assert image_metrics(kin, cl)["psnr_db"] > max(a, b) + 5


def test_it_carries_the_instrument_z_errors(spec):
    z, size = spec
    clean = simulate_reference_raster(z, size, 40e-6, 2.0, seed=0)
    drift = simulate_reference_raster(z, size, 40e-6, 2.0, seed=0, z_errors=ZErrors(z_drift_m_per_s=1e-9))
    # 48 lines at 2 Hz: 24 s, a 1 nm/s drift raises the last row ~23.5 nm above the first
    rise = (drift - clean).mean(axis=1)
    assert rise[-1] - rise[0] == pytest.approx(1e-9 * 47 * 0.5, rel=0.05)
    tip = simulate_reference_raster(z, size, 40e-6, 2.0, seed=0, z_errors=ZErrors(tip_radius_m=30e-9))
    assert tip.mean() > clean.mean()                  # a blunt tip does not reach the holes' floors
    assert simulate_reference_raster(z, size, 40e-6, 2.0, seed=0, cancel=_Set()) is None


class _Set:
    def is_set(self):
        return True
