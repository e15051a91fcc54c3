"""Issue 27: `afmscan bench recon` with auto choosing by a named selection rule (the default is
calibrated evidence since issue 27; ``--selection preference`` re-runs the fixed smooth preference of
before). Research driver: rebinds the "auto" entry of the method table, so it needs the in-process
scheduler.

    python research/recon27/bench_evidence.py [--selection evidence|preference] --sizes 256,512 \
        --fractions 0.1,0.15,0.2 --patterns random,mupath --methods biharmonic,auto \
        --scheduler synchronous --out OUT
"""
import sys

from afmscan.cli import main
from afmscan.recon import api
from afmscan.recon.auto import SELECTIONS, auto_reconstruct

args = sys.argv[1:]
selection = SELECTIONS[0]
if args[:1] == ["--selection"]:
    selection, args = args[1], args[2:]
if selection not in SELECTIONS:
    sys.exit(f"bench_evidence.py: --selection must be one of {', '.join(SELECTIONS)}")
if "synchronous" not in args:
    sys.exit("bench_evidence.py: pass --scheduler synchronous (the rebinding lives in this process)")
_, _, desc = api.METHODS["auto"]
api.METHODS["auto"] = (auto_reconstruct, {"selection": selection}, desc + f" [selection: {selection}]")
main(["bench", "recon", *args], prog_name="afmscan")
