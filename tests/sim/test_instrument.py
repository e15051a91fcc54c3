"""Instrument profiles: the shipped ones load, document every parameter, round-trip, and bad files are user errors."""

import dataclasses

import numpy as np
import pytest

from afmscan._shared.errors import InputError
from afmscan.sim.instrument import DEFAULT_INSTRUMENT, instrument_names, instrument_toml, load_instrument
from afmscan.sim.scan import ScanTiming
from afmscan.sim.z_errors import ZErrors


def test_shipped_profiles():
    assert {"ideal", "npxy100a-2019"} <= set(instrument_names())
    assert load_instrument().name == DEFAULT_INSTRUMENT == "npxy100a-2019"
    ideal = load_instrument("ideal")
    # the ideal profile is the model before profiles: ScanTiming's and ZErrors' defaults
    assert ideal.timing == ScanTiming() and ideal.z == ZErrors()


@pytest.mark.parametrize("name", ["ideal", "npxy100a-2019"])
def test_every_parameter_has_a_unit_and_a_source(name):
    inst = load_instrument(name)
    params = inst.summary()["parameters"]
    n_fields = len(dataclasses.fields(ScanTiming)) - 1 + len(dataclasses.fields(ZErrors))
    assert len(params) == n_fields
    for key, p in params.items():
        assert p.get("unit") and len(p.get("source", "")) > 10, key


def test_the_calibrated_timing_is_the_published_per_path_times():
    """Per μ-path, the data's 10 % 1 Hz run (514 paths): engage 0.71 s, tip-up 0.48 s, pre-scan 3.06 s."""
    t = load_instrument().timing
    n = 514
    assert t.engage_s * n == pytest.approx(0.71, rel=0.01)
    assert t.tipup_s * n == pytest.approx(0.48, rel=0.01)
    assert t.prescan_samples * 40e-6 * n == pytest.approx(3.06, rel=0.02)


def test_a_profile_round_trips_through_its_toml(tmp_path):
    inst = load_instrument()
    p = tmp_path / "mine.toml"
    p.write_text(instrument_toml(inst))
    back = load_instrument(str(p))
    assert back == inst and back.sources == inst.sources


@pytest.mark.parametrize("text,match", [
    ("name = 'x'\n[z.tip_radius]\nvalue = 1\n", "unknown parameter z.tip_radius"),
    ("[z.tip_radius_m]\nvalue = 'big'\n", "is not a number"),
    ("[z.tip_radius_m]\nvalue = -1e-9\n", "must not be negative"),
    ("[timing.prescan_samples]\nvalue = 1.5\n", "whole number"),
    ("[timing.z_descent_max_m_per_s]\nvalue = 0\n", "z_descent_max_m_per_s must be positive"),
    ("[z.tip_radius_m]\nunit = 'm'\n", "must be a table with value"),
    ("colour = 'red'\n", "unknown entries colour"),
    ("this is = not toml [", "not a valid TOML"),
])
def test_bad_profiles_are_user_errors_naming_file_and_key(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as e:
        load_instrument(str(p))
    assert "bad.toml" in str(e.value) or "bad.toml" in str(e.value.args)


def test_a_missing_or_huge_profile_is_refused(tmp_path):
    with pytest.raises(InputError, match="no such file or profile"):
        load_instrument(str(tmp_path / "nope.toml"))
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (2 << 20))
    with pytest.raises(InputError, match="at most"):
        load_instrument(str(big))


def test_cli_instrument_option(tmp_path):
    from click.testing import CliRunner

    from afmscan.cli import main

    r = CliRunner().invoke(main, ["image", "nope.png", "--instrument", "bogus", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "bogus" in r.output and "npxy100a-2019" in r.output
    assert not (tmp_path / "o").exists()
    np.testing.assert_equal(load_instrument("ideal").z.tip_radius_m, 0.0)
