"""The bounded, linear .gwy decoder: same objects as gwyfile, refusals for every malformed size."""

import struct
import time

import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.io.gwy_container import parse_gwy_bytes


def _file(tmp_path):
    from gwyfile.objects import GwyContainer, GwyDataField

    c = GwyContainer()
    z = np.arange(12.0).reshape(3, 4)
    c["/0/data"] = GwyDataField(z, xreal=4e-6, yreal=3e-6, si_unit_xy="m", si_unit_z="m")
    c["/0/data/title"] = "Height"
    c["/0/meta"] = GwyContainer({"a": "bc", "n": 3})
    p = tmp_path / "a.gwy"
    c.tofile(str(p))
    return p, z


def test_same_objects_as_gwyfile(tmp_path):
    import gwyfile

    p, z = _file(tmp_path)
    ours, theirs = parse_gwy_bytes(p.read_bytes(), p.name), gwyfile.load(str(p))
    assert set(ours) == set(theirs)
    np.testing.assert_array_equal(ours["/0/data"].data, z)
    assert ours["/0/data"]["xreal"] == 4e-6 and ours["/0/data"]["si_unit_z"]["unitstr"] == "m"
    assert ours["/0/data/title"] == "Height" and dict(ours["/0/meta"]) == {"a": "bc", "n": 3}
    assert type(ours["/0/data"]) is type(theirs["/0/data"])


def test_every_truncation_is_one_line(tmp_path):
    p, _ = _file(tmp_path)
    data = p.read_bytes()
    for n in range(4, len(data) - 1, max(1, len(data) // 200)):
        with pytest.raises(InputError) as e:
            parse_gwy_bytes(data[:n], "a.gwy")
        assert "\n" not in str(e.value) and str(e.value).startswith("a.gwy: ")


def test_counts_and_depth_are_checked_before_allocation():
    def obj(body, name=b"GwyContainer"):
        return name + b"\0" + struct.pack("<I", len(body)) + body
    for body, word in ((b"s\0S" + struct.pack("<I", 0xFFFFFFF0), "string array"),
                       (b"d\0D" + struct.pack("<I", 1 << 30), "array"),
                       (b"o\0O" + struct.pack("<I", 1 << 30), "object array"),
                       (b"x\0?" + b"\0", "unknown type code")):
        with pytest.raises(InputError, match=word):
            parse_gwy_bytes(b"GWYP" + obj(body), "b.gwy")
    deep = b"GwyContainer\0" + struct.pack("<I", 0)
    for _ in range(100):
        body = b"o\0o" + deep
        deep = b"GwyContainer\0" + struct.pack("<I", len(body)) + body
    with pytest.raises(InputError, match="nested deeper"):
        parse_gwy_bytes(b"GWYP" + deep, "deep.gwy")


def test_many_components_are_linear():
    def many(n):
        comps = b"".join(b"k%d\0i" % i + struct.pack("<i", i) for i in range(n))
        return b"GWYP" + b"GwyContainer\0" + struct.pack("<I", len(comps)) + comps
    small, big = many(20_000), many(160_000)

    def best(data, n):                       # the fastest of 3: what the machine's load adds is noise
        times = []
        for _ in range(3):
            t0 = time.process_time()
            assert len(parse_gwy_bytes(data, "x.gwy")) == n
            times.append(time.process_time() - t0)
        return min(times)
    t_small, t_big = best(small, 20_000), best(big, 160_000)
    # 8x the components: linear would be ~8x, quadratic (gwyfile 0.3) ~64x
    assert t_big < 25 * max(t_small, 1e-3)


def test_component_budget(monkeypatch):
    monkeypatch.setenv("AFMSCAN_MAX_MEMORY", "1MiB")
    comps = b"".join(b"k%d\0i" % i + struct.pack("<i", i) for i in range(5000))
    with pytest.raises(InputError, match="components"):
        parse_gwy_bytes(b"GWYP" + b"GwyContainer\0" + struct.pack("<I", len(comps)) + comps, "m.gwy")
