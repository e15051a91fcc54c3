"""Where the saturated linear law fails, per gamma (K does not depend on N). 60 ms steps on both axes.
PYTHONPATH=src python research/linear_fail.py"""
from afmscan.control import MPCConfig, design_controller
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant
from afmscan.sim.step import step_response, step_report

model = npxy100a(); truth = truth_plant(model)
for g, amps in ((30, (7.0, 7.2)), (100, (16.9, 17.1)), (200, (25.1, 25.3)), (300, (29.4, 29.6)), (400, (30.0,)), (1500, (30.0,))):
    c = design_controller(model, MPCConfig(horizon=4, gamma=g))
    out = []
    for a in amps:
        rep = step_report(step_response(c, truth, a * 1e-6, ("x", "y"), 0.06, kind="linear"), c, a * 1e-6, ("x", "y"))
        ok = rep["stable"] and all(t is not None for t in rep["settle_time_s"].values())
        out.append(f"{a} um: {'settles' if ok else 'FAILS'}")
    print(f"gamma {g}: " + "; ".join(out), flush=True)
