import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
# ../shared beside the clone (CI, /work/main); AFMSCAN_SHARED points elsewhere (a helper's clone)
SHARED = pathlib.Path(os.environ.get("AFMSCAN_SHARED", ROOT.parent / "shared"))
SHARED_DATA = SHARED / "data"


@pytest.fixture(scope="session")
def shared_data():
    """Path to ../shared/data; skips the test when the shared folder is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is absent (fresh clone): real-data test skipped")
    return SHARED_DATA


@pytest.fixture(scope="session")
def stage_model():
    from afmscan.stage import npxy100a

    return npxy100a()



@pytest.fixture(params=("fifo", "dev-zero-link", "huge-sparse", "folder"))
def bad_entry(request):
    """``(kind, plant)``: ``plant(path)`` replaces the cache entry at ``path`` with a thing that must be
    ignored (with a warning) and recomputed, never read: a FIFO (hung the run), a link to
    /dev/zero (grew to 2.2 GB), a sparse file far above the size limit, or a folder."""
    kind = request.param

    def plant(path):
        path = pathlib.Path(path)
        if path.exists() or path.is_symlink():
            path.unlink()
        if kind == "fifo":
            os.mkfifo(path)
        elif kind == "dev-zero-link":
            path.symlink_to("/dev/zero")
        elif kind == "huge-sparse":
            with open(path, "wb") as fh:
                fh.truncate(64 << 30)           # 64 GiB of holes: no disk used, far above the limit
        else:
            path.mkdir()
    return kind, plant


@pytest.fixture
def within():
    """``within(seconds, fn, *args)``: ``fn(*args)`` in a thread; fails (instead of hanging the suite)
    if it takes longer."""
    import threading

    def run(seconds, fn, *args):
        out = {}
        t = threading.Thread(target=lambda: out.setdefault("r", fn(*args)), daemon=True)
        t.start()
        t.join(seconds)
        assert not t.is_alive(), f"{fn.__name__} still running after {seconds} s (blocked on the entry?)"
        return out.get("r")
    return run


@pytest.fixture(scope="session")
def fgm_setup(stage_model):
    """A small controller (N = 8, output weighting) and the QPs of a 5 um closed-loop step
    (the integer FGM's tests in tests/control and the studies in tests/studies)."""
    from afmscan.control import MPCConfig, design_controller
    from afmscan.stage.truth import truth_plant
    from afmscan.studies.fgm_accuracy import trajectory_qps

    ctrl = design_controller(stage_model, MPCConfig(horizon=8, weighting="output", gamma=1.0))
    qps = trajectory_qps(ctrl, truth_plant(stage_model), 5e-6, 0.01, 0, n_states=12, window_s=0.006)
    return ctrl, qps


@pytest.fixture(scope="session")
def fixed_design():
    """``fixed_design(qps, ctrl, W, z_max=None, **kw)``: the fixed-point FGM of those QPs at W bits."""
    import numpy as np

    from afmscan.control.fixed_point import design_fixed_point, state_scaling

    def make(qps, ctrl, W, z_max=None, **kw):
        T = state_scaling(ctrl)
        zm = np.abs(qps["xi_e"] * T).max() if z_max is None else z_max
        return design_fixed_point(qps["H"], qps["Phi"], qps["du_max"], W, T, zm, qps["L"], qps["mu"], **kw)
    return make
