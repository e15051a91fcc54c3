"""A seeded imaging run is repeatable bit for bit."""

import numpy as np


def test_seeded_imaging_run_is_bit_for_bit(tmp_path):
    from afmscan.imaging import image_specimen
    from afmscan.io.specimen import specimen_from_array

    yy, xx = np.mgrid[0:32, 0:32]
    spec = specimen_from_array(-20e-9 * (((xx % 8) < 4) & ((yy % 8) < 4)), 0.6e-6)
    a = image_specimen(spec, pattern="mupath", fraction=0.2, seed=5, equal_time_raster=True)
    b = image_specimen(spec, pattern="mupath", fraction=0.2, seed=5, equal_time_raster=True)
    np.testing.assert_array_equal(a.reconstruction_m, b.reconstruction_m)
    np.testing.assert_array_equal(a.raster.image_m, b.raster.image_m)
    for k in a.scan.samples:
        np.testing.assert_array_equal(a.scan.samples[k], b.scan.samples[k])
    assert a.report["times_s"] == b.report["times_s"]
