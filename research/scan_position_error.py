"""Where the mu-path samples really were, per tuning: (true - planned) and (measured - planned) in pixels,
on the CS-20NG case of docs/results.md.  PYTHONPATH=src python research/scan_position_error.py"""
import numpy as np
from afmscan.control import MPCConfig
from afmscan.io.read import read_specimen
from afmscan.sim.jobs import scan_job
from afmscan.stage import npxy100a

spec = read_specimen("samples/cs20ng_grating_5um.png")
for name, cfg in (("old default N12 g30 J20", MPCConfig(horizon=12, gamma=30, J_max=20)),
                  ("default N4 g1500 J20", MPCConfig()), ("N4 g100", MPCConfig(gamma=100)),
                  ("paper-table1", MPCConfig.named("paper-table1"))):
    plan, res, out = scan_job(npxy100a(), spec, (512, 512), config=cfg)
    s = {k: np.concatenate(v) if isinstance(v, list) else np.asarray(v) for k, v in res.samples.items()}
    scan = s["height_m"] == s["height_m"]
    dt_r, dt_c = s["true_row"] - s["planned_row"], s["true_col"] - s["planned_col"]
    dm_r, dm_c = s["row"] - s["planned_row"], s["col"] - s["planned_col"]
    print(f"{name:24s}: true - planned rms row {np.sqrt(np.mean(dt_r**2)):.3f} px, col {np.sqrt(np.mean(dt_c**2)):.3f} px "
          f"(mean col {np.mean(dt_c):+.3f}); measured - planned rms col {np.sqrt(np.mean(dm_c**2)):.3f} px; "
          f"measured - true rms col {np.sqrt(np.mean((s['col'] - s['true_col'])**2)):.3f} px", flush=True)
