"""Issue 27: `auto`'s 512² process CPU time, two source trees timed in turn on the same cases.

On a shared, busy machine two runs of ``auto_timing_cases.py`` made minutes apart differ by the
machine's state as much as by the code. Here two worker processes, one per source tree (each with
its own ``PYTHONPATH``), load the bench's cases and time :func:`afmscan.recon.auto.auto_reconstruct`
by ``time.process_time``, one thread, warm, best of ``--repeats``; the driver alternates the two
workers case by case and repeat by repeat (never both at once), so both see the same load. Each row
gives both CPU times, their ratio, whether the choice and the image are the same (the largest
pixel difference over the map's range) and the PSNR of both.

    OMP_NUM_THREADS=1 python research/recon27/auto_timing_ab.py --a /tmp/base/src --b src \
        --set reported --out ab.json

``--set``/``--maps``/``--size``/``--fractions``/``--patterns`` as in ``auto_timing_cases.py``.
"""
import argparse
import json
import os
import pickle
import subprocess
import sys

import numpy as np

REPORTED = ("circles", "squares_holes", "PMN-PT", "sapphire", "may12_WORKS")

WORKER = r"""
import pickle, sys, time
import numpy as np
from afmscan.bench.recon_cases import sampled_cases
from afmscan.bench.recon_images import default_image_paths, discover_images, prepare_images
from afmscan.recon.auto import auto_reconstruct
from afmscan.recon.metrics import image_metrics
cfg = pickle.loads(bytes.fromhex(sys.argv[1]))
images, _ = prepare_images(discover_images(default_image_paths()), [cfg["size"]])
images = [im for im in images if im["name"] in cfg["maps"]]
data = [(case, im["z"], im["z"][mask], *np.nonzero(mask))
        for im, case, mask in sampled_cases(images, cfg["fractions"], cfg["patterns"])]
auto_reconstruct(data[0][2], data[0][3], data[0][4], data[0][1].shape)   # warm (compile, caches)
out = sys.stdout.buffer
pickle.dump([(d[0]["image"], d[0]["pattern"], d[0]["fraction"]) for d in data], out)
out.flush()
for line in sys.stdin:
    i = int(line)
    case, z, v, r, c = data[i]
    c0 = time.process_time()
    res = auto_reconstruct(v, r, c, z.shape)
    t = time.process_time() - c0
    m = image_metrics(z, res.image)
    choice = res.method + (f" a={res.params['alpha']}" if res.method == "blend" else
                           f" t={res.params['tau']}" if res.method == "hybrid" else "")
    if res.method in ("blend", "hybrid"):
        choice += f" {res.params['sparse']}"
    pickle.dump({"cpu_s": t, "choice": choice, "psnr_db": m["psnr_db"], "ssim": m["ssim"],
                 "image": res.image}, out)
    out.flush()
"""


def start(src, cfg):
    env = dict(os.environ, PYTHONPATH=src, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    p = subprocess.Popen([sys.executable, "-c", WORKER, pickle.dumps(cfg).hex()], env=env,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=False)
    names = pickle.load(p.stdout)
    return p, names


def ask(p, i):
    p.stdin.write(f"{i}\n".encode())
    p.stdin.flush()
    return pickle.load(p.stdout)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--a", required=True, help="PYTHONPATH of the first tree (before)")
    ap.add_argument("--b", required=True, help="PYTHONPATH of the second tree (after)")
    ap.add_argument("--set", choices=("reported", "calibration"), default="reported")
    for name, default in (("maps", None), ("size", "512"), ("fractions", "0.1,0.15,0.2"),
                          ("patterns", "mupath,random"), ("repeats", "3"), ("out", None)):
        ap.add_argument("--" + name, default=default)
    a = ap.parse_args()
    a.size, a.repeats = int(a.size), int(a.repeats)
    calibration = ("SBS-PMMA", "grid", "gold111_stm_Z", "PTO")
    maps = a.maps.split(",") if a.maps else (REPORTED if a.set == "reported" else calibration)
    cfg = {"size": a.size, "maps": maps, "fractions": [float(f) for f in a.fractions.split(",")],
           "patterns": a.patterns.split(",")}
    (pa, names), (pb, names_b) = start(a.a, cfg), start(a.b, cfg)
    assert names == names_b, "the two trees built different cases"
    rows = []
    print(f"{'case':30s} {'cpu a':>6s} {'cpu b':>6s} {'b/a':>5s}  {'choice a -> b':32s} "
          f"{'img diff':>8s} {'PSNR a -> b':>15s}")
    for i, name in enumerate(names):
        ra = rb = None
        for _ in range(a.repeats):
            xa, xb = ask(pa, i), ask(pb, i)
            ra = xa if ra is None or xa["cpu_s"] < ra["cpu_s"] else ra
            rb = xb if rb is None or xb["cpu_s"] < rb["cpu_s"] else rb
        img_a, img_b = ra.pop("image"), rb.pop("image")
        rng = float(np.ptp(img_a)) or 1.0
        diff = float(np.abs(img_a - img_b).max()) / rng
        row = {"image": name[0], "pattern": name[1], "fraction": name[2], "a": ra, "b": rb,
               "image_diff_rel": diff}
        rows.append(row)
        label = f"{name[0]} {name[1]} {name[2]:.2f}"
        ch = ra["choice"] if ra["choice"] == rb["choice"] else f"{ra['choice']} -> {rb['choice']}"
        print(f"{label:30s} {ra['cpu_s']:6.2f} {rb['cpu_s']:6.2f} {rb['cpu_s'] / ra['cpu_s']:5.2f}  "
              f"{ch:32s} {diff:8.1e} {ra['psnr_db']:6.2f} -> {rb['psnr_db']:6.2f}", flush=True)
    for p in (pa, pb):
        p.stdin.close()
        p.wait()
    ta = np.array([r["a"]["cpu_s"] for r in rows])
    tb = np.array([r["b"]["cpu_s"] for r in rows])
    print(f"mean {ta.mean():.3f} -> {tb.mean():.3f} s (ratio {np.mean(tb / ta):.3f}); <= 1 s: "
          f"{int(np.sum(ta <= 1.0))} -> {int(np.sum(tb <= 1.0))} of {len(rows)}; worst "
          f"{ta.max():.2f} -> {tb.max():.2f} s; choices changed: "
          f"{sum(r['a']['choice'] != r['b']['choice'] for r in rows)}; largest image difference "
          f"{max(r['image_diff_rel'] for r in rows):.1e} of the range")
    if a.out:
        with open(a.out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
