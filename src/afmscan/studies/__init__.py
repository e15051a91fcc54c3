"""Studies of the controller and the stage, beside the product: Table I tuning sweeps,
FGM accuracy and fixed point (Fig. 4), certification bounds, the FPGA budget, faults and
model mismatch, the constraint thresholds, and the one dask launcher for sweeps."""
