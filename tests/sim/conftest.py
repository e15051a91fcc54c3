import pytest

from afmscan.control import design_controller
from afmscan.stage.truth import truth_plant


@pytest.fixture(scope="session")
def setup(stage_model):
    """The default controller and the truth plant of the NPXY100A."""
    return design_controller(stage_model), truth_plant(stage_model)


@pytest.fixture(scope="session")
def truth_setup(stage_model):
    """The truth plant of the NPXY100A (for tests that design their own controller)."""
    return truth_plant(stage_model)
