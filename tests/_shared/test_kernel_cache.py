"""Which numba dispatchers count as a stage's kernels for the cache check (afmscan._shared.kernels)."""

from afmscan._shared.kernels import _dispatchers
from afmscan.recon import _admm_kernel


def test_inlined_helpers_are_not_counted_as_kernels():
    # a helper with inline="always" is compiled only inside its callers and never gets a cache
    # entry of its own: counting it made a warm cache look cold (the first-run warm-up test)
    names = {d.py_func.__name__ for d in _dispatchers(("afmscan.recon._admm_kernel",))}
    assert "_iso_shrink" not in names and _admm_kernel._iso_shrink.targetoptions.get("inline") == "always"
    assert "post_kernel" in names
