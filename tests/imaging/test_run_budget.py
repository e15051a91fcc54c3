"""A run's time estimated before it runs (afmscan.imaging.run_budget)."""

from dataclasses import replace

import pytest

from afmscan.imaging import ImageConfig
from afmscan.imaging.run_budget import run_seconds
from afmscan.plan.planner import plan_pattern
from afmscan.recon.budget import recon_seconds
from afmscan.sim.instrument import load_instrument
from afmscan.sim.sim_budget import scan_sample_counts, seconds_per_sample
from afmscan.control import MPCConfig
from afmscan.sim.specimens import cs20ng_grating
from afmscan.stage.npxy100a import npxy100a


@pytest.mark.parametrize("pattern", ["mupath", "random", "lines"])
def test_scan_part_is_what_the_scan_checks_after_planning(pattern):
    # without the rasters, the estimate is the scan's own budget count on the ordered plan
    # (the same targets in another order) plus the reconstruction's
    spec = cs20ng_grating((64, 64))
    cfg = ImageConfig(pattern=pattern, fraction=0.2, equal_time_raster=False, as_instrument=False, recon="linear")
    Ts = npxy100a().Ts_s
    inst = load_instrument(cfg.instrument)
    timing = replace(inst.timing, line_rate_Hz=cfg.line_rate_Hz)
    plan = plan_pattern((64, 64), (spec.x_size_m, spec.y_size_m), pattern, 0.2, cfg.seed)
    n_all, _ = scan_sample_counts(plan, timing, Ts)
    want = n_all * seconds_per_sample(MPCConfig()) + recon_seconds((64, 64), "linear")
    assert run_seconds(spec, cfg) == pytest.approx(want, rel=1e-12)


def test_each_part_adds_its_time():
    spec = cs20ng_grating((64, 64))
    bare = ImageConfig(fraction=0.2, equal_time_raster=False, as_instrument=False, recon="linear")
    s0 = run_seconds(spec, bare)
    s_raster = run_seconds(spec, replace(bare, equal_time_raster=True))
    s_ref = run_seconds(spec, replace(bare, as_instrument=True))
    s_sigma = run_seconds(spec, replace(bare, uncertainty=True))
    assert s_raster > s0 and s_ref > s0 and s_sigma > s0
    scan = s0 - recon_seconds((64, 64), "linear")
    assert s_raster - s0 == pytest.approx(scan, rel=1e-12)          # the equal-time raster: as long as the scan
    assert s_sigma - s0 == pytest.approx(2 * recon_seconds((64, 64), "linear"), rel=1e-12)
    assert run_seconds(spec, replace(bare, fraction=0.4)) > s0


def test_continuous_path_counts_its_planned_samples():
    spec = cs20ng_grating((64, 64))
    cfg = ImageConfig(pattern="spiral", fraction=0.2, equal_time_raster=False, as_instrument=False, recon="linear")
    s = run_seconds(spec, cfg)
    assert s > recon_seconds((64, 64), "linear")
    assert run_seconds(spec, replace(cfg, fraction=0.4)) > s
