import numpy as np
import pytest

from afmscan.control import design_controller


@pytest.fixture(scope="session")
def cc():
    """The C compiler; tests that compile skip cleanly without one."""
    from afmscan.export.verify import find_cc

    path = find_cc()
    if path is None:
        pytest.skip("no C compiler ('cc') on PATH: the compiled-export tests are skipped")
    return path


@pytest.fixture(scope="session")
def controller(stage_model):
    """The default design (what `afmscan step` and `afmscan export` use without options)."""
    return design_controller(stage_model)


@pytest.fixture(scope="session")
def build():
    """``build(files, tmp_path, cc)``: compile an export's C files with the issue's strict flags."""
    from afmscan.export.verify import build_export

    def make(files, folder, cc):
        folder.mkdir(parents=True, exist_ok=True)
        return build_export({k: v for k, v in files.items() if k.endswith((".c", ".h"))}, str(folder), cc)
    return make


def to_mimo(controller, logs):
    """Per-axis loop logs (run_arrays with log_qp) in the MIMO ordering of --save-qp."""
    _, _, index = controller.mimo_qp()
    m = len(controller.axes)
    n = len(logs["y"])
    N = controller.config.horizon
    xi = np.zeros((n, sum(len(i) for i in index)))
    U0, U = np.zeros((n, N * m)), np.zeros((n, N * m))
    for k, a in enumerate(controller.axes):
        xi[:, index[k]] = logs["xi"][:, k, :a.n_states]
        U0[:, k::m] = logs["U0"][:, k]
        U[:, k::m] = logs["U"][:, k]
    return xi, U0, U


@pytest.fixture(scope="session")
def loop_with_dropout(stage_model, controller):
    """afmscan's closed loop (numba kernel) over steps to 20 um and back, with a 2 ms sensor
    dropout (the innovation gate must hold the estimate), every QP logged."""
    from afmscan.sim.closed_loop import run_arrays
    from afmscan.sim.packing import initial_state, pack_loop
    from afmscan.stage.disturbance_stream import DisturbanceStream
    from afmscan.stage.truth import truth_plant

    truth = truth_plant(stage_model)
    n = 600
    r_m = np.zeros((n, 2))
    r_m[:300] = [20e-6, -12e-6]
    r_m[300:] = [-3e-6, 4e-6]
    r_V = r_m / stage_model.sensor_m_per_V
    gain = np.ones((n, 2))
    gain[200:250] = 0.0                                       # the sensor drops out
    arrays = pack_loop(controller, truth, "mpc")
    stream = DisturbanceStream(truth, 3, True)
    drift, noise = stream.peek(n)
    logs = run_arrays(arrays, initial_state(arrays), r_V, drift, noise, log_qp=True, sensor_gain=gain)
    xi, U0, U = to_mimo(controller, logs)
    return {"y": logs["y"], "r": r_V, "u": logs["u"], "du": logs["du"], "dhat": logs["dhat"],
            "xi": xi, "U0": U0, "U": U}
