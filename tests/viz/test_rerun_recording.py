import numpy as np

from afmscan.viz.rerun_recording import keep_indices


def test_keep_indices_keeps_edges_dense_states_and_a_stride():
    dt = 1.6e-4
    state = np.repeat(np.tile([0, 1, 2, 3, 4], 40), np.tile([30, 12, 40, 400, 3], 40))
    t = np.arange(len(state)) * dt
    edges = np.flatnonzero(np.diff(state)) + 1
    for budget in (20_000, 4_000):
        keep = keep_indices(t, state, budget=budget)
        assert len(keep) <= budget and np.all(np.diff(keep) > 0)
        assert set(edges) <= set(keep) and set(edges - 1) <= set(keep)  # every state's first and last sample
        assert set(np.flatnonzero(state <= 1)) <= set(keep)             # moves and engages every 0.16 ms
    keep = keep_indices(t, state, budget=20_000)
    assert np.diff(t[keep]).max() <= 1e-3 + 1e-12                       # the rest every 1 ms at most
    assert len(keep) < 0.3 * len(state)                                 # ... and not more often
    keep = keep_indices(t, state, budget=4_000)
    assert np.diff(t[keep]).max() > 1e-3                                # a tight budget widens the stride
    tight = keep_indices(t, state, budget=2_000)                        # dense part over half the budget
    assert len(tight) <= 2_000 and tight[0] == 0 and tight[-1] == len(state) - 1
    np.testing.assert_array_equal(keep_indices(t[:1], state[:1], 10), [0])
