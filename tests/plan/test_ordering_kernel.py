"""The ordering kernels (numba) against their numpy twins."""

import numpy as np

from afmscan.plan import _ordering_kernel, _ordering_numpy


def test_ordering_kernels_match_numpy_twins():
    rng = np.random.default_rng(1)
    s = rng.uniform(0, 1, (60, 2))
    e = s + rng.uniform(0, 0.05, (60, 2))
    np.testing.assert_array_equal(_ordering_kernel.greedy_order(s, e, np.zeros(2)), _ordering_numpy.greedy_order(s, e, np.zeros(2)))
    order = np.arange(60)
    nb_all = np.array([np.argsort(np.hypot(*(s - s[i]).T))[1:] for i in range(60)])
    k_order, _ = _ordering_kernel.two_opt(s, order, nb_all, 100)
    n_order = _ordering_numpy.two_opt(s, order, 100)
    # both reach a 2-opt local optimum; with full neighbour lists neither can be improved
    for o in (k_order, n_order):
        assert sorted(o) == list(range(60))
        assert np.array_equal(_ordering_numpy.two_opt(s, o, 1), o)
