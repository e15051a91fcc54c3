"""Issue 27: which candidate auto chose how often, by set and pattern, from `afmscan bench recon ...
--methods biharmonic,auto` results.json files (blends and hybrids with their α / τ and sparse part;
several files are read as one run).

    python research/recon27/choice_counts.py OUT/results.json [OUT2/results.json ...]
"""
import json
import sys
from collections import Counter


def label(row):
    name, p = row["choice"], row.get("choice_params") or {}
    if name == "blend":
        return f"blend {p['sparse']} α={p['alpha']:g}"
    if name == "hybrid":
        return f"hybrid {p['sparse']} τ={p['tau']:g}"
    if name == "tps":
        return f"tps {p.get('energy', '')}".strip()
    return name


rows = {}                                   # a case in two files counts once (the last)
for path in sys.argv[1:]:
    for r in json.load(open(path))["rows"]:
        if r["method"] == "auto" and "choice" in r:
            rows[(r["image"], r["size"], r["pattern"], r["fraction"])] = r
counts, families = {}, {}
for r in rows.values():
    counts.setdefault((r["set"], r["pattern"]), Counter())[label(r)] += 1
    fam = {"tps": "spline", "blend": "blend", "hybrid": "hybrid"}.get(r["choice"], "sparse")
    families.setdefault((r["set"], r["pattern"]), Counter())[fam] += 1
print("| set | pattern | cases | by family | chosen (count) |\n|---|---|---|---|---|")
for (st, pat), cnt in sorted(counts.items()):
    fam = families[(st, pat)]
    print(f"| {st} | {pat} | {sum(cnt.values())} | " + ", ".join(f"{k} {v}" for k, v in fam.most_common()) + " | "
          + ", ".join(f"{k} {v}" for k, v in cnt.most_common()) + " |")
