"""The integer FGM (afmscan.control.fixed_point): formats, rounding."""

import numpy as np
import pytest

from afmscan.control.fixed_point import QFormat, qformat_for, round_shift


def test_round_shift_and_formats():
    x = np.array([5, 6, 7, -5, -6, -7, 8, -8], np.int64)
    assert round_shift(x, 2).tolist() == [1, 2, 2, -1, -1, -2, 2, -2]   # round half up
    assert round_shift(x, 0).tolist() == x.tolist()
    assert round_shift(x, -1).tolist() == (2 * x).tolist()
    f = qformat_for(1.0, 16)
    assert (f.int_bits, f.frac) == (1, 14)
    assert qformat_for(0.49, 16).int_bits == 0
    q = QFormat(8, 4)
    assert q.to_int([100.0, -100.0, 0.03]).tolist() == [127, -128, 0]
    with pytest.raises(ValueError):
        qformat_for(1e6, 8)
