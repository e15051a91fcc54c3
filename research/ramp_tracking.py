"""Ramp tracking (a mu-path scan line at the 1 Hz raster speed, 10 um/s) per tuning: the lag of the
true position behind the setpoint once the transient is over.  PYTHONPATH=src python research/ramp_tracking.py"""
import numpy as np
from afmscan.control import MPCConfig, design_controller
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant
from afmscan.sim.closed_loop import simulate

model = npxy100a(); truth = truth_plant(model)
n = 2500
t = np.arange(n) * model.Ts_s
r = np.zeros((n, 2)); r[:, 0] = 10e-6 * t            # 10 um/s on x
for name, cfg in (("old default N12 g30 J20", MPCConfig(horizon=12, gamma=30, J_max=20)),
                  ("paper-contrast (J 1715)", MPCConfig.named("paper-contrast")),
                  ("default N4 g1500 J20", MPCConfig()), ("N4 g1000", MPCConfig(gamma=1000)), ("N4 g300", MPCConfig(gamma=300)),
                  ("N4 g100", MPCConfig(gamma=100)), ("paper-table1", MPCConfig.named("paper-table1"))):
    c = design_controller(model, cfg)
    res = simulate(c, truth, r, seed=0)
    e = res.y_true_m[:, 0] - r[:, 0]
    print(f"{name:26s}: lag after 20 ms {np.mean(e[500:]) * 1e9:7.2f} nm (rms {np.sqrt(np.mean(e[500:] ** 2)) * 1e9:6.2f}), "
          f"in 5-20 ms {np.mean(e[125:500]) * 1e9:7.2f} nm", flush=True)
