"""The simulated microscope: the closed loop (stage + MPC), setpoint steps, the sub-sampled
scan state machine, the raster, the z loop, time prediction and synthetic specimens."""
