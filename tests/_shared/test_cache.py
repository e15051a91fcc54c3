"""The on-disk array cache: hits, misses, damaged entries, switched off, unwritable."""

import os
import stat

import numpy as np
import pytest

from afmscan._shared import cache


@pytest.fixture
def where(tmp_path, monkeypatch):
    monkeypatch.setenv("AFMSCAN_CACHE_DIR", str(tmp_path / "c"))
    monkeypatch.delenv("AFMSCAN_NO_CACHE", raising=False)
    return tmp_path / "c"


def test_round_trip_and_key(where):
    a = {"Q": np.arange(6.0).reshape(2, 3), "n": np.array(3)}
    key = cache.cache_key("x", np.eye(2, dtype=int), 1.5, "v1")
    assert cache.load_arrays("k", key) is None
    cache.store_arrays("k", key, a)
    got = cache.load_arrays("k", key)
    assert set(got) == {"Q", "n"} and np.array_equal(got["Q"], a["Q"]) and got["Q"].dtype == a["Q"].dtype
    # every part of the key matters: the values, the dtype and the shape of an array
    assert key != cache.cache_key("x", np.eye(2, dtype=int), 1.5, "v2")
    assert key != cache.cache_key("x", np.eye(2, dtype=np.int32), 1.5, "v1")
    assert cache.cache_key("x", np.zeros(4, int)) != cache.cache_key("x", np.zeros((2, 2), int))
    assert not any(n.startswith(".") for n in os.listdir(where / "k"))     # no temporary left behind


def test_computed_floats_enter_a_key_only_rounded():
    """Keys are portable: a float array is refused; quantize() rounds it to a stated fraction of
    its largest value, so last-bit differences (another CPU) give the same key."""
    with pytest.raises(TypeError, match="quantize"):
        cache.cache_key("x", np.eye(2))
    rng = np.random.default_rng(0)
    a = rng.standard_normal(1000)
    moved = a * (1 + 1e-13 * rng.standard_normal(a.shape))
    assert not np.array_equal(a, moved)
    assert cache.cache_key("x", cache.quantize(a)) == cache.cache_key("x", cache.quantize(moved))
    # values that are zero to rounding give 0 whatever their last bits (a structural zero computed as 1e-18)
    assert cache.quantize([1.0, 1e-18]) == cache.quantize([1.0, -3e-17])
    # a change of a rounding step or more changes the key; so do the shape and the step
    assert cache.quantize(a) != cache.quantize(a * (1 + 1e-3))
    assert cache.quantize(a) != cache.quantize(a.reshape(10, 100))
    assert cache.quantize(a) != cache.quantize(a, rel=1e-6)
    assert cache.quantize(np.zeros(3)) == cache.quantize(np.zeros(3))


def test_damaged_or_tampered_entries_are_not_trusted(where):
    key = cache.cache_key("y")
    cache.store_arrays("k", key, {"Q": np.ones(3)})
    path = where / "k" / f"{key}.npz"
    path.write_bytes(path.read_bytes()[:40])                        # truncated
    assert cache.load_arrays("k", key) is None
    np.savez(path, Q=np.zeros(3), _digest=np.array("0" * 64))      # arrays that do not match their digest
    assert cache.load_arrays("k", key) is None
    np.savez(path, Q=np.zeros(3))                                  # no digest at all
    assert cache.load_arrays("k", key) is None
    cache.store_arrays("k", key, {"Q": np.full(3, 2.0)})           # recomputed and stored again
    assert np.array_equal(cache.load_arrays("k", key)["Q"], np.full(3, 2.0))


def test_switched_off_and_unwritable(where, monkeypatch, tmp_path):
    key = cache.cache_key("z")
    monkeypatch.setenv("AFMSCAN_NO_CACHE", "1")
    cache.store_arrays("k", key, {"Q": np.ones(2)})
    assert not (where / "k").exists() and cache.load_arrays("k", key) is None
    monkeypatch.delenv("AFMSCAN_NO_CACHE")
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("AFMSCAN_CACHE_DIR", str(blocker / "sub"))
    cache.store_arrays("k", key, {"Q": np.ones(2)})                # best effort: no error
    assert cache.load_arrays("k", key) is None


def test_inverse_optimal_weights_come_from_the_cache(where, stage_model, monkeypatch):
    from afmscan.control import _inverse_optimal_seed, mpc

    monkeypatch.setattr(_inverse_optimal_seed, "seeded_weights", lambda axis: None)   # not the shipped weights

    axis = stage_model.axes[0]
    mpc._INVERSE_Q_CACHE.clear()
    q1 = mpc._inverse_optimal_Q(axis)
    files = list((where / "inverse-optimal").iterdir())
    assert len(files) == 1
    mpc._INVERSE_Q_CACHE.clear()
    # a hit does not solve the SDPs again: make solving impossible and ask again
    import afmscan.control.inverse_optimal as io_mod
    orig = io_mod.design_axis
    io_mod.design_axis = None
    try:
        q2 = mpc._inverse_optimal_Q(axis)
    finally:
        io_mod.design_axis = orig
    assert np.array_equal(q1, q2)
    # an entry that is not valid for the model in hand is not used: the stored gain of another
    # model is refused by check_weights and the SDPs are solved again (here: would fail)
    mpc._INVERSE_Q_CACHE.clear()
    with np.load(files[0]) as z:
        stored = {k: np.array(z[k]) for k in z.files if k != "_digest"}
    key = files[0].name[:-4]
    cache.store_arrays("inverse-optimal", key, {"Q": stored["Q"], "K": stored["K"] * 1.01})
    io_mod.design_axis = None
    try:
        with pytest.raises(TypeError):
            mpc._inverse_optimal_Q(axis)
    finally:
        io_mod.design_axis = orig
    mpc._INVERSE_Q_CACHE.clear()


def test_an_entry_that_is_not_a_sane_file_is_ignored_and_recomputed(where, bad_entry, within, caplog):
    kind, plant = bad_entry
    key = cache.cache_key("bad", kind)
    cache.store_arrays("k", key, {"Q": np.ones(3)})
    path = where / "k" / f"{key}.npz"
    plant(path)
    with caplog.at_level("WARNING", logger="afmscan.cache"):
        assert within(10, cache.load_arrays, "k", key) is None
        within(10, cache.store_arrays, "k", key, {"Q": np.full(3, 2.0)})
    refused = [r.getMessage() for r in caplog.records if "ignoring the cache entry" in r.getMessage()]
    assert len(refused) == 1 and str(path) in refused[0] and "\n" not in refused[0], caplog.text
    if kind == "huge-sparse":           # a regular file: replaced by the new entry
        assert np.array_equal(cache.load_arrays("k", key)["Q"], np.full(3, 2.0))
    else:                               # anything else is left alone (a folder may be the user's)
        assert not path.is_file() or path.is_symlink()
        assert path.is_symlink() or (path.is_dir() if kind == "folder" else stat.S_ISFIFO(path.lstat().st_mode))


def test_an_entry_whose_arrays_inflate_past_the_limit_is_refused(where, monkeypatch, caplog):
    import io
    import zipfile

    key = cache.cache_key("bomb")
    path = where / "k" / f"{key}.npz"
    path.parent.mkdir(parents=True)
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (1 << 20,)})
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:          # 8 MiB of zeros in a few KiB
        zf.writestr("Q.npy", buf.getvalue() + bytes(8 << 20))
    monkeypatch.setenv("AFMSCAN_MAX_MEMORY", str(16 << 20))              # entries up to 2 MiB
    assert path.stat().st_size < cache.entry_limit_bytes()
    with caplog.at_level("WARNING", logger="afmscan.cache"):
        assert cache.load_arrays("k", key) is None
    assert "decompress above the limit" in caplog.text


def test_a_link_to_a_good_entry_is_not_followed(where, caplog):
    key, other = cache.cache_key("link"), cache.cache_key("target")
    cache.store_arrays("k", other, {"Q": np.ones(2)})
    (where / "k" / f"{key}.npz").symlink_to(where / "k" / f"{other}.npz")
    with caplog.at_level("WARNING", logger="afmscan.cache"):
        assert cache.load_arrays("k", key) is None
    assert "a link" in caplog.text
