"""The simulated microscope: the closed loop (stage + MPC), setpoint steps, the sub-sampled
scan state machine, the raster, the z loop, time prediction and synthetic specimens."""

from .adaptive_scan import simulate_adaptive_scan
from .closed_loop import simulate
from .instrument import Instrument, load_instrument
from .path_scan import simulate_path
from .predict import predict_times
from .raster import simulate_raster
from .scan import ScanTiming, TargetScan, simulate_scan
from .specimens import make_specimen
from .step import step_response
from .z_feedback import z_follow

__all__ = ["simulate", "step_response", "TargetScan", "ScanTiming", "simulate_scan", "simulate_adaptive_scan",
           "simulate_path", "simulate_raster", "z_follow", "predict_times", "make_specimen", "Instrument",
           "load_instrument"]
