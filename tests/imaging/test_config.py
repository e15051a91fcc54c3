"""ImageConfig: the one place of image_specimen's settings and defaults."""

import doctest
import json

import pytest

from afmscan._shared.errors import InputError
from afmscan.imaging import batch, config
from afmscan.imaging.config import ImageConfig


def test_doctests():
    assert doctest.testmod(config).failed == 0
    assert doctest.testmod(batch).failed == 0


def test_from_changes_refuses_an_unknown_setting_and_keeps_unset_ones():
    base = ImageConfig(fraction=0.2)
    assert ImageConfig.from_changes(base, seed=None, pattern="random") == ImageConfig(fraction=0.2, pattern="random")
    with pytest.raises(InputError, match="'fractoin'"):
        ImageConfig.from_changes(base, fractoin=0.3)
    with pytest.raises(TypeError, match="ImageConfig"):
        ImageConfig.from_changes("mupath")               # the old positional pattern


@pytest.mark.parametrize("changes, match", [
    ({"fraction": 1.5}, "--fraction"),
    ({"controller": "pid"}, "--controller"),
    ({"recon": "nope"}, "nope"),
    ({"levelling": "sphere"}, "levelling"),
    ({"path_reference": "min"}, "path_reference"),
    ({"pattern": "random", "path_offsets": True}, "--path-offsets"),
    ({"pattern": "mupath", "frame_time_s": 2.0}, "--frame-time"),
])
def test_check_refuses_each_bad_setting(changes, match):
    with pytest.raises(InputError, match=match):
        ImageConfig(**changes).check()


def test_raster_ignores_the_fraction():
    assert ImageConfig(pattern="raster", fraction=7.0).check().pattern == "raster"


def test_summary_is_json():
    from afmscan.control import MPCConfig

    s = ImageConfig(shape=(32, 32), mpc=MPCConfig()).summary()
    assert json.loads(json.dumps(s))["shape"] == [32, 32]
    assert s["recon"] == ImageConfig().method and s["mpc"]["horizon"] == MPCConfig().horizon


def test_a_config_and_keyword_changes_give_the_same_run():
    from afmscan.imaging import image_specimen
    from afmscan.sim.specimens import cs20ng_grating

    spec = cs20ng_grating((32, 32))
    a = image_specimen(spec, ImageConfig(fraction=0.25, seed=4, recon="linear", instrument="ideal",
                                         equal_time_raster=False)).report
    b = image_specimen(spec, fraction=0.25, seed=4, recon="linear", instrument="ideal", equal_time_raster=False).report
    for k in ("sampling", "reconstruction", "times_s", "seed"):
        assert a[k] == b[k], k
