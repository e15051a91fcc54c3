"""Every real height map in the shared data passes ``info``, ``convert`` and ``image`` with the
defaults, plus ``--size`` only where the file has none (issue 28).

The image runs keep the defaults that decide whether a file can be imaged (its own grid and
size, the μ-path length relative to the width, the instrument) and cut only the work: a 2 %
fraction, no equal-time raster, no recording; and, unless ``AFMSCAN_SLOW_TESTS=1``, only the
smallest file of each format. The full-default batch over the same files is
``afmscan image FILES... --out DIR`` (README, "Your own files").
"""

import json
import os

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main

#: Not a height map: a real sub-sampled scan (mask and z-piezo volts), scored elsewhere.
NOT_MAPS = {"cs_hardware_2017-08-22_mupath_7pct.npz"}


def real_maps(shared_data):
    """(path, --size arguments) of every height map under afm/: a size only for .npy files
    (from index.json: they carry none) and nothing for the formats with their own."""
    afm = shared_data / "afm"
    index = json.loads((afm / "index.json").read_text())
    out = []
    for p in sorted(afm.rglob("*")):
        if not p.is_file() or p.name in NOT_MAPS or p.suffix.lower() not in (".npy", ".nid", ".mi", ".png", ".gwy",
                                                                              ".gsf", ".tif", ".tiff", ".spm", ".ibw"):
            continue
        size = []
        if p.suffix == ".npy":
            e = index[p.name]
            width = e.get("x_range_m") or e["pixel_size_m"][1] * e["shape"][1]
            size = ["--size", f"{width!r}"]
        out.append((p, size))
    return out


def _run(args):
    res = CliRunner().invoke(main, [str(a) for a in args], terminal_width=200)
    return res.exit_code, res.output + (repr(res.exception) if res.exception and res.exit_code not in (0, 1, 2)
                                        else "")


def test_every_real_map_has_info_and_converts(shared_data, tmp_path):
    maps = real_maps(shared_data)
    assert len(maps) >= 15, [p.name for p, _ in maps]         # 11 .npy, 2 .nid, the .mi, the .png
    failed = {}
    for p, size in maps:
        code, out = _run(["info", p])
        if code != 0:
            failed[f"info {p.name}"] = out.strip()
            continue
        dst = tmp_path / f"{p.stem}-{p.suffix[1:]}.gsf"
        code, out = _run(["convert", p, "--out", dst, *size])
        if code != 0:
            failed[f"convert {p.name}"] = out.strip()
            continue
        from afmscan.io import read_specimen

        back = read_specimen(dst)
        if size:
            assert back.x_size_m == pytest.approx(float(size[1]), rel=1e-6), p.name
        assert np.all(np.isfinite(back.z_m)), p.name
    assert not failed, failed


def _one_per_format(maps):
    """The smallest file of each format (every file with ``AFMSCAN_SLOW_TESTS=1``: ~3 min here)."""
    if os.environ.get("AFMSCAN_SLOW_TESTS") == "1":
        return maps
    best = {}
    for p, size in maps:
        if p.suffix not in best or p.stat().st_size < best[p.suffix][0].stat().st_size:
            best[p.suffix] = (p, size)
    return sorted(best.values())


def test_every_real_map_images_with_the_defaults(shared_data, tmp_path):
    failed = {}
    for p, size in _one_per_format(real_maps(shared_data)):
        out_dir = tmp_path / f"{p.stem}-{p.suffix[1:]}"
        code, out = _run(["image", p, *size, "--out", out_dir, "--fraction", "0.02", "--no-raster", "--no-rrd",
                          "--no-progress"])
        if code != 0:
            failed[p.name] = out.strip().splitlines()[-1] if out.strip() else f"exit {code}"
            continue
        r = json.loads((out_dir / "report.json").read_text())
        assert (out_dir / "comparison.png").stat().st_size > 0
        assert np.isfinite(r["reconstruction"]["psnr_db"]), p.name
        assert r["specimen"]["shape"] == list(np.load(out_dir / "reconstruction.npy").shape), p.name
    assert not failed, failed
