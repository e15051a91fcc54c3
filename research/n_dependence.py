"""Does N change the closed loop at gamma 1500 when constraints bind? Large steps, FGM at J 20 and
near-exact (J 2000), N = 4, 8, 12.   PYTHONPATH=src python research/n_dependence.py"""
from afmscan.control import MPCConfig, design_controller
from afmscan.stage import npxy100a
from afmscan.stage.truth import truth_plant
from afmscan.sim.step import step_response, step_report

model = npxy100a(); truth = truth_plant(model)
amps = [10e-6, 20e-6, 28e-6, 30e-6, 32e-6, 33e-6]
ms = lambda d: " / ".join("never" if v is None else f"{v*1e3:.2f}" for v in d.values())
for N, J in ((4, 20), (4, 2000), (8, 2000), (12, 2000)):
    c = design_controller(model, MPCConfig(horizon=N, gamma=1500, J_max=J))
    row = []
    for a in amps:
        r = step_response(c, truth, a, ("x", "y"), 0.06)
        rep = step_report(r, c, a, ("x", "y"))
        row.append(f"{a*1e6:g}um {ms(rep['settle_time_s'])} act {rep['constraint_active_fraction']:.1%}")
    lin = []
    for a in amps:
        r = step_response(c, truth, a, ("x", "y"), 0.06, kind="linear")
        rep = step_report(r, c, a, ("x", "y"))
        lin.append(f"{a*1e6:g}um {ms(rep['settle_time_s'])} {'stable' if rep['stable'] else 'UNSTABLE'}")
    print(f"N={N} J={J}: " + "; ".join(row), flush=True)
print("linear: " + "; ".join(lin))
