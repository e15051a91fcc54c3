import numpy as np
import pytest

from afmscan.recon.operators import (dct2, frequency_weights, gradient, gradient_adjoint, idct2,
                                     laplacian_eigenvalues, sample_set)

RNG = np.random.default_rng(7)


def _dot(a, b):
    return float(np.vdot(np.ravel(a), np.ravel(b)))


@pytest.mark.parametrize("shape", [(16, 16), (17, 23)])
def test_dct_orthonormal_and_adjoint(shape):
    x, y = RNG.standard_normal(shape), RNG.standard_normal(shape)
    assert np.allclose(idct2(dct2(x)), x)
    assert _dot(dct2(x), y) == pytest.approx(_dot(x, idct2(y)), rel=1e-12)
    assert np.linalg.norm(dct2(x)) == pytest.approx(np.linalg.norm(x))


def test_sampling_operator_adjoint():
    shape = (20, 30)
    r, c = RNG.integers(0, 20, 150), RNG.integers(0, 30, 150)
    s = sample_set(RNG.standard_normal(150), r, c, shape)
    x, v = RNG.standard_normal(shape), RNG.standard_normal(s.index.size)
    assert _dot(s.forward(x), v) == pytest.approx(_dot(x, s.adjoint(v)), rel=1e-12)
    assert np.allclose(s.forward(s.adjoint(v)), v)                # A A^T = I


@pytest.mark.parametrize("direction", ["both", "vertical"])
def test_gradient_adjoint_and_eigenvalues(direction):
    shape = (18, 25)
    x = RNG.standard_normal(shape)
    g = gradient(x, direction)
    y = tuple(RNG.standard_normal(shape) for _ in g)
    # gradient() never fills the last row/column: the adjoint ignores them too
    lhs = sum(_dot(gi, yi) for gi, yi in zip(g, y))
    assert lhs == pytest.approx(_dot(x, gradient_adjoint(y)), rel=1e-12)
    lap = gradient_adjoint(g)
    assert np.allclose(dct2(lap), laplacian_eigenvalues(shape, direction) * dct2(x))


def test_gradient_values():
    x = np.arange(12.0).reshape(3, 4)
    gy, gx = gradient(x)
    assert np.array_equal(gy[:-1], np.full((2, 4), 4.0)) and np.all(gy[-1] == 0)
    assert np.array_equal(gx[:, :-1], np.ones((3, 3))) and np.all(gx[:, -1] == 0)
    with pytest.raises(ValueError):
        gradient(x, "diagonal")


def test_frequency_weights():
    w = frequency_weights((8, 8))
    assert w[0, 0] == 0 and w.max() <= np.sqrt(2) + 1e-12 and np.all(w[1:, :] > 0)
    u = frequency_weights((8, 8), "uniform")
    assert u[0, 0] == 0 and np.all(u.ravel()[1:] == 1)
    with pytest.raises(ValueError):
        frequency_weights((8, 8), "bogus")


def test_sample_set_rounds_and_averages():
    s = sample_set([1.0, 3.0, 5.0, 7.0], [0.4, 0.0, 2.6, 3.0], [1.49, 1.2, 0.5, 1.0], (4, 4))
    # (0.4,1.49)->(0,1), (0,1.2)->(0,1): averaged; (2.6,0.5)->(3,1) halves round up; (3,1)
    assert s.index.tolist() == [1, 13]
    assert s.values.tolist() == [2.0, 6.0] and s.counts.tolist() == [2, 2]
    assert s.rows.tolist() == [0, 3] and s.cols.tolist() == [1, 1]
    assert s.mask().sum() == 2 and not s.is_complete
    unsorted = sample_set([1.0, 2.0], [1, 0], [0, 0], (2, 2))
    assert unsorted.index.tolist() == [0, 2] and unsorted.values.tolist() == [2.0, 1.0]


@pytest.mark.parametrize("values,rows,cols,msg", [
    ([np.nan], [0], [0], "NaN"),
    ([1.0], [4], [0], "outside"),
    ([1.0], [-0.6], [0], "outside"),
    ([1.0], [0], [3.5], "outside"),           # rounds to column 4
    ([1.0], [3.6], [0], "outside"),
    ([1.0, 2.0], [0], [0], "length"),
    ([], [], [], "no samples"),
])
def test_sample_set_errors(values, rows, cols, msg):
    with pytest.raises(ValueError, match=msg):
        sample_set(values, rows, cols, (4, 4))
    with pytest.raises(ValueError):
        sample_set([1.0], [0], [0], (1, 4))


def test_sample_set_accepts_half_a_pixel_beyond_the_centres():
    s = sample_set([1.0, 2.0], [-0.5, 3.49], [-0.2, 3.4], (4, 4))
    assert s.index.tolist() == [0, 15]
