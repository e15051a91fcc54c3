"""The shared argument checks: one rule each, one-line InputError naming the argument."""

import pytest

from afmscan._shared.errors import InputError
from afmscan._shared.validate import MAX_PIXELS, check_fraction, check_int, check_positive, check_shape


def test_check_shape():
    assert check_shape((512, 256)) == (512, 256)
    for bad, word in (((1, 64), "1 x 64"), ((0, 5), "at least"), ((2.5, 3), "whole"), ((3,), "two"),
                      ("ab", "two"), ((5000, 5000), "Mpx")):
        with pytest.raises(InputError, match=word):
            check_shape(bad, "--shape")
    assert check_shape((5000, 5000), max_pixels=None) == (5000, 5000)
    assert 4096 * 4096 == MAX_PIXELS


def test_check_fraction_positive_int():
    assert check_fraction(0.1) == 0.1 and check_fraction(1) == 1.0
    for bad in (0, -0.1, 1.5, float("nan"), "x", None, True):
        with pytest.raises(InputError, match="fraction"):
            check_fraction(bad)
    assert check_positive("5e-6", "--size", "m") == 5e-6
    for bad in (0, -1, float("inf"), float("nan"), "abc"):
        with pytest.raises(InputError, match="--size"):
            check_positive(bad, "--size", "m")
    assert check_positive(0, "--noise", allow_zero=True) == 0
    with pytest.raises(InputError, match="limit"):
        check_positive(2.0, "--x", maximum=1.0)
    assert check_int("12", "--horizon", minimum=1) == 12
    for bad in (0, 10_001, 2.5, "x", True):
        with pytest.raises(InputError, match="--horizon"):
            check_int(bad, "--horizon", minimum=1, maximum=10_000)
