"""The recording's own viridis table is matplotlib's, index for index."""

import numpy as np


def test_viridis_table_is_matplotlibs():
    from matplotlib import colormaps

    from afmscan.viz.rerun_recording import _viridis_rgb

    x = np.r_[np.linspace(0.0, 1.0, 20001), 1 / 256, 255 / 256, 0.5]
    want = (colormaps["viridis"](x)[:, :3] * 255).astype(np.uint8)
    np.testing.assert_array_equal(_viridis_rgb(x * 40 - 10, -10, 30), want)
