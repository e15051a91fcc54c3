"""Issue 25: every read is bounded by what the file claims and by the budget, and malformed header
values are user errors naming the file and the key (exit 2), never internal errors (exit 1).

The fuzz tests read 2 000 seeded mutations of small valid files per reader in this process
(:mod:`afmscan.bench.fuzz`, shared with ``afmscan bench fuzz``, which runs 20 000 per reader).
"""

import struct
import time
import zlib

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan._shared.budget import Deadline
from afmscan._shared.errors import InputError, ResourceLimitError
from afmscan.bench.fuzz import (READERS, _gwy_bytes, _gwy_field, _mi_bytes, fuzz_reader, mutations, read_target,
                                seed_files)
from afmscan.cli import main
from afmscan.io import read_specimen

N_FUZZ = 2000


@pytest.mark.parametrize("reader", list(READERS))
def test_every_mutation_reads_or_is_a_user_error(reader):
    t0 = time.perf_counter()
    r = fuzz_reader(reader, N_FUZZ, seed=0)
    seconds = time.perf_counter() - t0
    assert r["files"] == N_FUZZ
    assert r["internal_error"] == 0 and r["warning"] == 0 and r["slow"] == 0, r["failures"][:5]
    # the mutations reach both outcomes (a mutator that broke every file would test only the first check)
    assert r["ok"] > N_FUZZ // 50 and r["user_error"] > N_FUZZ // 50, r
    assert seconds < 60


def test_the_seeds_are_valid_files(tmp_path):
    for reader, seeds in seed_files().items():
        for i, data in enumerate(seeds):
            p = tmp_path / f"seed{i}{READERS[reader]}"
            p.write_bytes(data)
            read_target(p)          # raises if a seed is not a readable file


def test_mutations_are_reproducible_from_seed_and_index():
    a = [(i, d, b) for i, d, b in mutations("gwy", 30, seed=7)]
    b = [(i, d, b) for i, d, b in mutations("gwy", 30, seed=7)]
    c = [(i, d, b) for i, d, b in mutations("gwy", 30, seed=8)]
    assert a == b and a != c


@pytest.mark.parametrize("reader", [r for r in READERS if r != "npz"])
def test_mutated_files_through_the_command_line_exit_0_or_2(tmp_path, reader):
    codes = set()
    for i, _desc, data in mutations(reader, 400, seed=3):
        if i % 40:
            continue
        p = tmp_path / f"m{i}{READERS[reader]}"
        p.write_bytes(data)
        res = CliRunner().invoke(main, ["convert", str(p), "--out", str(tmp_path / f"o{i}.npy")])
        assert res.exit_code in (0, 2), (i, res.output)
        if res.exit_code == 2:
            assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.output
        codes.add(res.exit_code)
    assert 2 in codes


# ---- TIFF: the page's decoded bytes bounded across strips ---------------------------------------
def _shared_strip_tiff(path, rows=4096, cols=4096, rows_per_strip=1, row_blob=False):
    """uint8 ``rows x cols`` with deflate strips of ``rows_per_strip`` rows that all point at one blob:
    one that inflates to the whole page (the issue's 65 KB file), or with ``row_blob`` to exactly one
    strip (a legal file whose decoding takes a while)."""
    blob = zlib.compress(b"\0" * (cols * rows_per_strip if row_blob else rows * cols), 9)
    n = -(-rows // rows_per_strip)
    ntags = 9
    off_arr = 8 + 2 + 12 * ntags + 4
    cnt_arr = off_arr + 4 * n
    blob_at = cnt_arr + 4 * n

    def tag(code, typ, count, value):
        return struct.pack("<HHI", code, typ, count) + (struct.pack("<I", value) if typ == 4
                                                        else struct.pack("<HH", value, 0))
    ifd = struct.pack("<H", ntags) + b"".join([
        tag(256, 4, 1, cols), tag(257, 4, 1, rows), tag(258, 3, 1, 8), tag(259, 3, 1, 8), tag(262, 3, 1, 1),
        tag(273, 4, n, off_arr), tag(277, 3, 1, 1), tag(278, 4, 1, rows_per_strip), tag(279, 4, n, cnt_arr)])
    data = (b"II*\0" + struct.pack("<I", 8) + ifd + b"\0\0\0\0" + struct.pack(f"<{n}I", *([blob_at] * n))
            + struct.pack(f"<{n}I", *([len(blob)] * n)) + blob)
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("rows_per_strip,word", [(1, "corrupt"), (64, "decompression bomb")],
                         ids=["4096 one-row strips (total data)", "64 strips (each inflates to the page)"])
def test_tiff_strips_sharing_one_page_sized_blob_are_refused_fast(tmp_path, rows_per_strip, word):
    p = _shared_strip_tiff(tmp_path / "shared.tif", rows_per_strip=rows_per_strip)
    assert p.stat().st_size < 70_000
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=word):
        read_specimen(p)
    assert time.perf_counter() - t0 < 2.0          # hung > 200 s before issue 25
    res = CliRunner().invoke(main, ["convert", str(p), "--out", str(tmp_path / "o.npy")])
    assert res.exit_code == 2 and "shared.tif" in res.stderr


def test_tiff_strips_sharing_a_strip_sized_blob_are_read(tmp_path):
    p = _shared_strip_tiff(tmp_path / "dedup.tif", rows=64, cols=64, rows_per_strip=1, row_blob=True)
    with pytest.raises(InputError, match="constant"):      # read whole: all zeros
        read_specimen(p)


def test_max_time_stops_a_slow_read_in_the_decode_loop(tmp_path):
    p = _shared_strip_tiff(tmp_path / "slow.tif", rows=4096, cols=1024, rows_per_strip=1, row_blob=True)
    t0 = time.perf_counter()
    res = CliRunner().invoke(main, ["--max-time", "1ms", "convert", str(p), "--out", str(tmp_path / "o.npy")])
    assert time.perf_counter() - t0 < 10
    err = res.stderr.strip().splitlines()
    assert res.exit_code == 2 and len(err) == 1, res.output
    assert "slow.tif" in err[0] and "time budget of 0.001 s" in err[0] and "--max-time" in err[0]
    assert not (tmp_path / "o.npy").exists()


def test_deadline_raises_once_the_time_is_up():
    d = Deadline("reading x.tif", seconds=0.05)
    d.check()
    time.sleep(0.06)
    with pytest.raises(ResourceLimitError, match=r"reading x.tif: stopped after .* time budget of 0.05 s"):
        d.check()


# ---- malformed header values name the file and the key ------------------------------------------
def _gwy(tmp, name, **replace):
    field = [(k, *replace[k]) if k in replace else (k, c, v) for k, c, v in _gwy_field()]
    p = tmp / name
    p.write_bytes(_gwy_bytes(field))
    return p


@pytest.mark.parametrize("name,replace,words", [
    ("inf_xres.gwy", {"xres": ("d", float("inf"))}, ["inf_xres.gwy", "xres", "not a finite number"]),
    ("str_xreal.gwy", {"xreal": ("s", "wide")}, ["str_xreal.gwy", "xreal", "'wide'", "not a number"]),
    ("str_data.gwy", {"data": ("S", ["1"] * 64)}, ["str_data.gwy", "data", "not an array of numbers"]),
    ("tiny_xreal.gwy", {"xreal": ("d", 1e-300)}, ["tiny_xreal.gwy", "xreal", "1e-300"]),
    ("neg_yreal.gwy", {"yreal": ("d", -1.0)}, ["neg_yreal.gwy", "yreal", "not a positive length"]),
    ("huge_z.gwy", {"data": ("D", [1e308, -1e308] * 32)}, ["huge_z.gwy", "beyond any physical height"]),
], ids=lambda v: v if isinstance(v, str) else None)
def test_malformed_gwy_values_are_user_errors_naming_file_and_key(tmp_path, name, replace, words):
    p = _gwy(tmp_path, name, **replace)
    res = CliRunner().invoke(main, ["convert", str(p), "--out", str(tmp_path / "o.npy")])
    err = res.stderr.strip().splitlines()
    assert res.exit_code == 2 and len(err) == 1, res.output
    for w in words:
        assert w in err[0], err[0]
    assert "--size" not in err[0]


def test_mi_buffer_range_1e308_is_a_user_error(tmp_path):
    p = tmp_path / "range.mi"
    p.write_bytes(_mi_bytes(True).replace(b"bufferRange   1.5", b"bufferRange   1e308", 1))
    res = CliRunner().invoke(main, ["convert", str(p), "--out", str(tmp_path / "o.npy")])
    assert res.exit_code == 2 and "range.mi" in res.stderr and "Topography" in res.stderr, res.output
    assert "RuntimeWarning" not in res.output and "Overflow" not in res.output


@pytest.mark.parametrize("key,value", [("xLength", "inf"), ("xLength", "-1"), ("yPixels", "nan"),
                                       ("xPixels", "1e308")])
def test_mi_header_values_name_the_key(tmp_path, key, value):
    data = _mi_bytes(False)
    old = next(ln for ln in data.split(b"\n") if ln.startswith(key.encode()))
    p = tmp_path / "bad.mi"
    p.write_bytes(data.replace(old, f"{key:<14}{value}".encode(), 1))
    with pytest.raises(InputError, match=rf"bad\.mi.*{key}"):
        read_specimen(p)


def test_npy_heights_of_1e308_say_what_is_wrong_with_the_file(tmp_path):
    z = np.zeros((8, 8))
    z[0, :4] = 1e308
    z[1, :4] = -1e308
    np.save(tmp_path / "huge.npy", z)
    with pytest.raises(InputError, match=r"huge\.npy has 8 height values beyond any physical height"):
        read_specimen(tmp_path / "huge.npy")


@pytest.mark.parametrize("header", ["XReal = inf", "XReal = 1e-300", "XRes = 1e308", "YReal = abc"])
def test_gsf_header_values_name_the_key(tmp_path, header):
    from afmscan.io.writers import write_gsf

    p = tmp_path / "a.gsf"
    write_gsf(p, np.arange(64.0).reshape(8, 8) * 1e-9, 1e-6, 1e-6, "h")
    data = p.read_bytes()
    key = header.split(" ")[0]
    start = data.index(key.encode() + b" = ")
    end = data.index(b"\n", start)
    text = data[:start] + header.encode() + data[end:]
    nul = text.index(b"\0")
    text = text[:nul].rstrip(b"\0") + b"\0" * (4 - nul % 4) + data[data.index(b"\0") + 4 - data.index(b"\0") % 4:]
    p.write_bytes(text)
    with pytest.raises(InputError, match=rf"a\.gsf.*{key}"):
        read_specimen(p)


def test_png_gwy_xreal_value_names_the_key_not_size(tmp_path):
    from afmscan.io.specimen import height_png_bytes, specimen_from_array

    data = height_png_bytes(specimen_from_array(np.arange(64.0).reshape(8, 8) * 1e-9, 1e-6))
    # the tEXt chunk "Gwy::XReal\0<repr>" with its CRC recomputed
    at = data.index(b"Gwy::XReal\0")
    length = struct.unpack(">I", data[at - 8:at - 4])[0]
    payload = b"Gwy::XReal\0" + b"1e-300"
    chunk = struct.pack(">I", len(payload)) + b"tEXt" + payload + struct.pack(
        ">I", zlib.crc32(b"tEXt" + payload) & 0xFFFFFFFF)
    p = tmp_path / "tiny.png"
    p.write_bytes(data[:at - 8] + chunk + data[at + length + 4:])
    with pytest.raises(InputError, match=r"tiny\.png: header Gwy::XReal = '1e-300'") as exc:
        read_specimen(p, size_m=5e-6)
    assert "--size" not in str(exc.value)
