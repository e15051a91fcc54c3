"""First-run warm-up: a child compiles the reconstruction's kernels with the job's argument types."""

import os
import subprocess
import sys
import time

import pytest

from afmscan.imaging import warmup

_CHECK = r'''
import sys
import numpy as np
from afmscan.imaging import warmup
from afmscan.imaging.run import image_specimen
import afmscan.imaging.run as run_mod
from afmscan.sim.specimens import cs20ng_grating

print("cached-before", warmup.recon_kernels_cached())
orig = run_mod.reconstruct
seen = {}
def spy(*a, **k):
    out = orig(*a, **k)
    for d in warmup._dispatchers(warmup._RECON_KERNEL_MODULES):
        seen[d.__name__] = (sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values()))
    return out
run_mod.reconstruct = spy
image_specimen(cs20ng_grating((96, 96)), recon=sys.argv[1], equal_time_raster=False)
used = {k: v for k, v in seen.items() if v != (0, 0)}
print("used", len(used), "misses", sum(m for _, m in used.values()))
'''


def test_the_warmup_compiles_what_the_job_then_loads(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "AFMSCAN_CACHE_DIR": str(tmp_path / "c")}
    env.pop("AFMSCAN_NO_WARMUP", None)
    child = subprocess.run([sys.executable, "-c", "import sys; from afmscan.imaging.warmup import _compile; "
                            "_compile(sys.argv[1])", "auto"], env=env, capture_output=True, text=True, timeout=600)
    assert child.returncode == 0, child.stderr
    job = subprocess.run([sys.executable, "-c", _CHECK, "auto"], env=env, capture_output=True, text=True, timeout=600)
    assert job.returncode == 0, job.stderr
    lines = dict(line.split(" ", 1) for line in job.stdout.strip().splitlines())
    assert lines["cached-before"] == "True"
    used, misses = lines["used"].split(" misses ")
    assert int(used) >= 3 and int(misses) == 0          # every kernel the job ran came from the cache


def test_nothing_starts_when_cached_or_switched_off(monkeypatch):
    monkeypatch.setattr(warmup, "recon_kernels_cached", lambda: True)
    assert warmup.start_recon_warmup("auto") is None
    monkeypatch.setattr(warmup, "recon_kernels_cached", lambda: False)
    monkeypatch.setenv("AFMSCAN_NO_WARMUP", "1")
    assert warmup.start_recon_warmup("auto") is None


def test_a_child_still_running_is_ended():
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    t0 = time.perf_counter()
    warmup.stop_warmup(child, timeout_s=0.1)
    assert child.poll() is not None and time.perf_counter() - t0 < 10
    warmup.stop_warmup(None)


@pytest.mark.parametrize("cold", [True, False])
def test_the_job_starts_the_warmup_only_on_a_cold_cache(tmp_path, monkeypatch, cold):
    from afmscan.imaging import job

    started = []
    monkeypatch.setattr(warmup, "recon_kernels_cached", lambda: not cold)
    real = warmup.start_recon_warmup

    def spy(method):
        child = real(method)
        started.append(child)
        return child

    monkeypatch.setattr(job, "start_recon_warmup", spy)
    from afmscan.sim.specimens import write_sample

    src = tmp_path / "s.gsf"
    write_sample("grating", str(src), shape=(48, 48))
    run, _, _ = job.image_file(str(src), tmp_path / "out", recon="tps", rrd=False)
    assert (started[0] is not None) is cold and run.report["first_run_warmup"] is cold
    if cold:
        assert started[0].poll() is not None            # ended with the job
