"""Issue 27: how biased is auto's held-out score, per candidate family? Research (monkeypatches
auto._heldout_errors, the one place auto scores a candidate on the held-out samples).

For each map x size x pattern x fraction (the recon bench's cases and seeds), runs auto and
records, for every candidate fitted on the training samples, its held-out RMS and its true RMS
over the unsampled pixels (against the map). Prints per family and set the median of
    b = (true_f / true_ref) / (held_f / held_ref)
(ref: the clipped Laplacian spline, the first candidate): the factor by which held-out evidence
flatters a family against the spline. JSON to the path given.

    python research/recon27/holdout_bias.py OUT.json [SIZES] [FRACTIONS] [PATTERNS]
"""
import json
import sys

import numpy as np

from afmscan.bench import recon_bench as rb
from afmscan.recon import auto

out_path = sys.argv[1]
sizes = [int(s) for s in (sys.argv[2] if len(sys.argv) > 2 else "256").split(",")]
fracs = [float(s) for s in (sys.argv[3] if len(sys.argv) > 3 else "0.1,0.15,0.2").split(",")]
pats = (sys.argv[4] if len(sys.argv) > 4 else "mupath").split(",")
paths = rb.discover_images(rb.default_image_paths())
images, _ = rb.prepare_images(paths, sizes)

state = {}
_orig = auto._heldout_errors


def _heldout_errors(test, groups, x):
    out = _orig(test, groups, x)
    e, per_group = out[0], out[1]
    t, u = state["truth"], state["unsampled"]
    state["log"].append((e, (float(np.sqrt(np.mean((x[u] - t[u]) ** 2))), per_group.tolist())))
    return out


auto._heldout_errors = _heldout_errors
rows = []
for im, case, mask in rb.sampled_cases([im for im in images if im["name"] != "minicircle_small"], fracs, pats):
    z, pat, frac = im["z"], case["pattern"], case["fraction"]
    r, c = np.nonzero(mask)
    state.update(truth=z, unsampled=~mask, log=[])
    res = auto.auto_reconstruct(z[r, c], r.astype(float), c.astype(float), z.shape)
    held2true = dict(state["log"])
    cands = []
    for cd in res.candidates:
        tr = held2true.get(cd["holdout_rms_m"])
        if tr is not None:
            cands.append({"name": cd["name"], "params": {k: str(v) for k, v in cd["params"].items()},
                          "held": cd["holdout_rms_m"], "true": tr[0], "groups": tr[1]})
    rows.append({"image": im["name"], "set": rb.image_set(im["name"]), "size": im["size"], "pattern": pat,
                 "fraction": frac, "chose": res.method, "kind": res.holdout["kind"], "cands": cands})
    ref = cands[0]
    best_true = min(cands, key=lambda q: q["true"])
    print(f"{im['name']:16s} {im['size']} {pat} {frac:.2f}: chose {res.method:6s} best-true {best_true['name']:6s} "
          + " ".join(f"{q['name']}:{(q['true'] / ref['true']) / (q['held'] / ref['held']):.2f}"
                     for q in cands[1:] if q["name"] in ("wbp", "bp", "bp-tv")), flush=True)
json.dump(rows, open(out_path, "w"))
