import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
# ../shared beside the clone (CI, /work/main); AFMSCAN_SHARED points elsewhere (a helper's clone)
SHARED = pathlib.Path(os.environ.get("AFMSCAN_SHARED", ROOT.parent / "shared"))
SHARED_DATA = SHARED / "data"


@pytest.fixture(scope="session")
def shared_data():
    """Path to ../shared/data; skips the test when the shared folder is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is absent (fresh clone): real-data test skipped")
    return SHARED_DATA


@pytest.fixture(scope="session")
def stage_model():
    from afmscan.stage import npxy100a

    return npxy100a()
