"""MPC of the stage: incremental form, condensed QP, FGM solver, estimator, linear law."""
from .mpc import MPCConfig, StageController, design_controller

__all__ = ["MPCConfig", "StageController", "design_controller"]
