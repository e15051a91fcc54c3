"""Issue 27: `afmscan bench recon` with auto choosing by calibrated evidence (selection="evidence")
instead of its default. Research driver: rebinds the "auto" entry of the method table, so it needs
the in-process scheduler.

    python research/recon27/bench_evidence.py --sizes 256,512 --fractions 0.1,0.15,0.2 \
        --patterns random,mupath --methods biharmonic,auto --scheduler synchronous --out OUT
"""
import sys

from afmscan.cli import main
from afmscan.recon import api
from afmscan.recon.auto import auto_reconstruct

if "synchronous" not in sys.argv:
    sys.exit("bench_evidence.py: pass --scheduler synchronous (the rebinding lives in this process)")
_, _, desc = api.METHODS["auto"]
api.METHODS["auto"] = (auto_reconstruct, {"selection": "evidence"}, desc + " [selection: evidence]")
main(["bench", "recon", *sys.argv[1:]], prog_name="afmscan")
