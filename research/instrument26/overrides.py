"""Profile overrides for the issue-26 research drivers: ``part.key:value,...`` on an Instrument."""
from dataclasses import replace


def apply_overrides(inst, text):
    """``inst`` with ``text``'s values (e.g. ``z.path_slope_mean:0,timing.z_descent_max_m_per_s:1.3e-5``)."""
    for kv in filter(None, (text or "").split(",")):
        k, v = kv.split(":")
        part, key = k.split(".")
        inst = replace(inst, **{part: replace(getattr(inst, part), **{key: float(v)})})
    return inst
