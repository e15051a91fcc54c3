"""The raster runs lines in groups: the same raster as line by line, and it can be cancelled."""

import threading

import numpy as np
import pytest
from scipy import ndimage

from afmscan.control import design_controller
from afmscan.sim.closed_loop import run_arrays
from afmscan.sim.packing import initial_state, pack_loop
from afmscan.sim.raster import simulate_raster
from afmscan.sim.z_feedback import z_follow
from afmscan.stage.disturbance_stream import DisturbanceStream
from afmscan.stage.truth import truth_plant


@pytest.fixture(scope="module")
def loop(stage_model):
    return design_controller(stage_model), truth_plant(stage_model)


def _line_by_line(z, size_m, ctrl, truth, rate, seed, noise_m=0.1e-9, zbw=1000.0):
    """The raster as it was first written: one kernel call and one sampling per line."""
    h, w = z.shape
    Ts, m_per_V = ctrl.model.Ts_s, ctrl.model.sensor_m_per_V
    dx, dy = size_m[0] / w, size_m[1] / h
    n_line = int(round(1.0 / rate / Ts))
    n_tr = n_line // 2
    arrays = pack_loop(ctrl, truth, "mpc")
    state = initial_state(arrays)
    stream = DisturbanceStream(truth, seed, True)
    rng_h = np.random.default_rng([seed, 2])
    acc, cnt = np.zeros((h, w)), np.zeros((h, w))
    centre = np.array([(w - 1) * dx / 2.0, (h - 1) * dy / 2.0])
    for row in range(h):
        y0, y1 = row * dy, min(row + 1, h - 1) * dy
        trace = np.column_stack([np.linspace(0.0, (w - 1) * dx, n_tr), np.full(n_tr, y0)])
        retrace = np.column_stack([np.linspace((w - 1) * dx, 0.0, n_line - n_tr), np.linspace(y0, y1, n_line - n_tr)])
        r = np.vstack([trace, retrace])
        drift, noise = stream.peek(n_line)
        logs = run_arrays(arrays, state, (r - centre) / m_per_V, drift, noise, sensor_gain=stream.peek_gain(n_line))
        stream.advance(n_line)
        yt = logs["y_true"][:n_tr] * m_per_V + centre
        ym = logs["y"][:n_tr] * m_per_V + centre
        hgt = ndimage.map_coordinates(z, [yt[:, 1] / dy, yt[:, 0] / dx], order=1, mode="nearest")
        hgt = z_follow(hgt, Ts, zbw) + rng_h.standard_normal(n_tr) * noise_m
        ri = np.clip(np.rint(ym[:, 1] / dy).astype(int), 0, h - 1)
        ci = np.clip(np.rint(ym[:, 0] / dx).astype(int), 0, w - 1)
        np.add.at(acc, (ri, ci), hgt)
        np.add.at(cnt, (ri, ci), 1.0)
    return acc, cnt


@pytest.mark.parametrize("rate", [60.0, 0.35])     # many lines per group; one line longer than a group
def test_groups_of_lines_give_the_line_by_line_raster(loop, rate):
    ctrl, truth = loop
    rows = 24 if rate > 1 else 2
    yy, xx = np.mgrid[0:rows, 0:32]
    z = 20e-9 * (np.sin(xx / 3.0) > 0) + 1e-9 * yy
    size = (1e-6, 1e-6 * rows / 32)
    acc, cnt = _line_by_line(z, size, ctrl, truth, rate, seed=5)
    res = simulate_raster(z, size, ctrl, truth, line_rate_Hz=rate, seed=5)
    filled = cnt > 0
    assert filled.mean() > 0.5
    assert np.array_equal(res.image_m[filled], acc[filled] / cnt[filled])


def test_a_cancelled_raster_stops(loop):
    ctrl, truth = loop
    stop = threading.Event()
    stop.set()
    assert simulate_raster(np.zeros((8, 8)), (1e-6, 1e-6), ctrl, truth, line_rate_Hz=50.0, cancel=stop) is None
