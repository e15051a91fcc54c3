"""Stage models: SISO axes, the MIMO model of eq. (1), the default NPXY100A and the truth plant."""
from .axis import AxisModel, axis_from_zpk, axis_modes, first_resonance_Hz
from .model import StageModel, assemble_stage, load_model, save_model
from .npxy100a import load_stage, npxy100a
from .truth import TruthPlant, truth_plant

__all__ = ["AxisModel", "axis_from_zpk", "axis_modes", "first_resonance_Hz", "StageModel", "assemble_stage",
           "load_model", "load_stage", "save_model", "npxy100a", "truth_plant", "TruthPlant"]
