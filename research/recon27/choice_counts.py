"""Issue 27: which candidate auto chose how often, by set and pattern, from `afmscan bench recon ...
--methods biharmonic,auto` results.json files (blends and hybrids with their α / τ and sparse part).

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


counts = {}
for path in sys.argv[1:]:
    for r in json.load(open(path))["rows"]:
        if r["method"] == "auto" and "choice" in r:
            counts.setdefault((r["set"], r["pattern"]), Counter())[label(r)] += 1
print("| set | pattern | cases | chosen (count) |\n|---|---|---|---|")
for (st, pat), cnt in sorted(counts.items()):
    print(f"| {st} | {pat} | {sum(cnt.values())} | " + ", ".join(f"{k} {v}" for k, v in cnt.most_common()) + " |")
