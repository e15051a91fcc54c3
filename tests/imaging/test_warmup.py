"""First-run warm-up: a child compiles the kernels with the job's argument types, stage by stage."""

import os
import subprocess
import sys
import time

import pytest

from afmscan.imaging import warmup

_JOB = r'''
import sys
from afmscan._shared.kernels import _dispatchers
from afmscan.imaging import warmup
from afmscan.imaging.run import image_specimen
from afmscan.sim.specimens import cs20ng_grating

print("cached-before", all(warmup.kernels_cached(s) for s in warmup.STAGES))
image_specimen(cs20ng_grating((96, 96)), recon=sys.argv[1])
for stage, mods in warmup.STAGES.items():
    used = [d for d in _dispatchers(mods) if d.stats.cache_hits or d.stats.cache_misses]
    print(stage, len(used), sum(sum(d.stats.cache_misses.values()) for d in used))
'''


def test_the_warmup_compiles_what_the_job_then_loads(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "AFMSCAN_CACHE_DIR": str(tmp_path / "c")}
    env.pop("AFMSCAN_NO_WARMUP", None)
    child = subprocess.run([sys.executable, "-c", "import sys; from afmscan.imaging.warmup import _compile; "
                            "_compile(sys.argv[1], sys.argv[2:])", "auto", "plan", "scan", "recon"],
                           env=env, capture_output=True, text=True, timeout=900)
    assert child.returncode == 0, child.stderr
    assert child.stdout.split() == ["plan", "scan", "recon"]          # one line per stage, in order
    job = subprocess.run([sys.executable, "-c", _JOB, "auto"], env=env, capture_output=True, text=True, timeout=900)
    assert job.returncode == 0, job.stderr
    out = dict(line.split(" ", 1) for line in job.stdout.strip().splitlines())
    assert out.pop("cached-before") == "True"
    for stage, figures in out.items():
        used, misses = (int(v) for v in figures.split())
        assert used >= 1 and misses == 0, stage          # every kernel the job ran came from the cache


def test_nothing_starts_when_cached_or_switched_off(monkeypatch):
    monkeypatch.setattr(warmup, "kernels_cached", lambda stage: True)
    assert warmup.start_warmup("auto") is None
    monkeypatch.setattr(warmup, "kernels_cached", lambda stage: False)
    monkeypatch.setenv("AFMSCAN_NO_WARMUP", "1")
    assert warmup.start_warmup("auto") is None


def _fake(script, stages):
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE)
    return warmup.Warmup(child, stages)


def test_wait_follows_the_child_and_gives_up_when_it_dies():
    w = _fake("import sys, time; print('plan', flush=True); time.sleep(0.3); print('scan', flush=True)",
              ["plan", "scan"])
    assert w.wait("plan") and w.wait("scan") and w.wait("recon")     # recon was never asked: no wait
    warmup.stop_warmup(w)
    w = _fake("import sys; sys.exit(3)", ["plan", "scan", "recon"])
    t0 = time.perf_counter()
    assert w.wait("scan") is False and time.perf_counter() - t0 < 30
    warmup.stop_warmup(w)
    w = _fake("import time; time.sleep(30)", ["scan"])
    assert w.wait("scan", timeout_s=0.2) is False
    t0 = time.perf_counter()
    warmup.stop_warmup(w, timeout_s=0.1)                               # ended, not waited for
    assert w.child.poll() is not None and time.perf_counter() - t0 < 10
    warmup.stop_warmup(None)


@pytest.mark.parametrize("cold", [True, False])
def test_the_job_starts_the_warmup_only_on_a_cold_cache(tmp_path, monkeypatch, cold):
    from afmscan.imaging import job
    from afmscan.sim.specimens import write_sample

    started, waited = [], []
    monkeypatch.setattr(warmup, "kernels_cached", lambda stage: not cold)
    real = warmup.start_warmup

    def spy(method, stages):
        w = real(method, stages)
        if w is not None:
            orig = w.wait
            w.wait = lambda stage, *a: (waited.append(stage), orig(stage, *a))[1]
        started.append(w)
        return w

    monkeypatch.setattr(job, "start_warmup", spy)
    src = tmp_path / "s.gsf"
    write_sample("grating", str(src), shape=(48, 48))
    run, _, _ = job.image_file(str(src), tmp_path / "out", recon="tps", rrd=False)
    assert (started[0] is not None) is cold
    assert run.report["first_run_warmup"] == (["recon"] if cold else [])
    if cold:
        assert waited == ["plan", "scan", "recon"] and started[0].child.poll() is not None
