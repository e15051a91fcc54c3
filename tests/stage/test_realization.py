"""Real modal (block-diagonal) coordinates, as the closed-loop kernel runs the truth plant and
the estimator."""

import numpy as np
import pytest

from afmscan.stage.realization import block_diagonal_form


def _tf(A, B, C, z):
    return (C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B))[0, 0]


@pytest.mark.parametrize("axis", ["x", "y"])
def test_block_diagonal_form_is_the_same_system(stage_model, axis):
    from afmscan.stage.truth import truth_plant

    for a in (stage_model.axis(axis), truth_plant(stage_model).linear.axis(axis)):
        f = block_diagonal_form(a.A, a.B, a.C)
        assert f.modal and f.cond_T < 10
        P = f.n_pairs
        mask = np.zeros_like(f.A, bool)
        for p in range(P):
            mask[2 * p:2 * p + 2, 2 * p:2 * p + 2] = True
        mask[np.arange(2 * P, a.order), np.arange(2 * P, a.order)] = True
        assert not f.A[~mask].any()                                   # exactly block diagonal
        np.testing.assert_allclose(f.T @ f.T_inv, np.eye(a.order), atol=1e-12)
        np.testing.assert_allclose(f.T_inv @ a.A @ f.T, f.A, atol=1e-12)
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(f.A)), np.sort_complex(np.linalg.eigvals(a.A)),
                                   atol=1e-12)
        for w in (1e-3, 0.1, 1.0, 3.0):
            z = np.exp(1j * w)
            g0 = _tf(a.A, a.B, a.C, z)
            assert abs(_tf(f.A, f.B, f.C, z) - g0) <= 1e-11 * abs(g0)


def test_repeated_or_defective_poles_fall_back_to_the_dense_form():
    A = np.array([[0.9, 1.0], [0.0, 0.9]])                           # a Jordan block
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    f = block_diagonal_form(A, B, C)
    assert not f.modal and f.n_pairs == -1
    np.testing.assert_array_equal(f.A, A)
    np.testing.assert_array_equal(f.T, np.eye(2))
    # distinct real poles: all 1 x 1 blocks
    g = block_diagonal_form(np.diag([0.5, 0.9]) + np.triu(np.ones((2, 2)), 1) * 0.1, B, C)
    assert g.modal and g.n_pairs == 0 and not g.A[0, 1] and not g.A[1, 0]
