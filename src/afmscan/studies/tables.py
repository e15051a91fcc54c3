"""Table I rendered for people and spreadsheets: Markdown and CSV of :func:`afmscan.studies.tuning.tune_table` rows."""

from __future__ import annotations
from .._shared.errors import InputError
from .._shared.fileio import check_output, write_text
from .._shared.jsonutil import json_default
import json
import os

__all__ = ["table_markdown", "table_csv", "write_table_files"]


def _fmt_ms(t):
    return "-" if t is None else f"{t * 1e3:.2f}"


def _err(fg):
    e = fg.get("qp_error")
    return "-" if not e else f"{e['p99']:.1e}"


def table_markdown(rows, axes=("x", "y")):
    """Table I as Markdown: N, gamma, settle times (exact QP and FGM J_max) per axis, the FGM's
    p99 solution error on its loop's QPs (bold when converged: p99 error <= 1e-2 and p99 cost
    gap <= 1e-3), kappa."""
    J = rows[0].get("J_max", 20) if rows else 20
    head = ("| N | γ | settle x [ms] | settle y [ms] | FGM J=%d x | FGM J=%d y | FGM J=%d p99 error | κ(H) "
            "| κ precond. |" % (J, J, J))
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        st = r.get("settle_time_s", {})
        ok = r.get("settled", {})
        fg = r.get("fgm", {})
        cell = lambda d, okd, a: _fmt_ms(d.get(a)) if okd.get(a, False) else "–"  # noqa: E731
        kap = "-" if r.get("kappa") is None else f"{r['kappa']:.0f}"
        kp = "-" if r.get("kappa_preconditioned") is None else f"{r['kappa_preconditioned']:.0f}"
        err = _err(fg)
        if fg.get("converged"):
            err = f"**{err}**"
        lines.append(f"| {r['N']} | {r['gamma']:g} | {cell(st, ok, axes[0])} | {cell(st, ok, axes[1])} | "
                     f"{cell(fg.get('settle_time_s', {}), fg.get('settled', {}), axes[0])} | "
                     f"{cell(fg.get('settle_time_s', {}), fg.get('settled', {}), axes[1])} | {err} | {kap} | {kp} |")
    return "\n".join(lines) + "\n"


def table_csv(rows, axes=("x", "y")):
    """Table I as CSV (times in seconds, empty when the axis does not settle)."""
    cols = (["N", "gamma", "weighting"] + [f"settle_{a}_s" for a in axes] + [f"fgm_settle_{a}_s" for a in axes]
            + ["fgm_qp_error_p50", "fgm_qp_error_p99", "fgm_qp_error_max", "fgm_qp_cost_gap_p99", "fgm_converged",
               "kappa", "kappa_preconditioned", "status"])
    out = [",".join(cols)]
    for r in rows:
        st, ok = r.get("settle_time_s", {}), r.get("settled", {})
        fg = r.get("fgm", {})
        e, g = fg.get("qp_error") or {}, fg.get("qp_cost_gap") or {}
        vals = [str(r["N"]), repr(r["gamma"]), r.get("weighting", "")]
        vals += ["" if not ok.get(a) else repr(st[a]) for a in axes]
        vals += ["" if not fg.get("settled", {}).get(a) else repr(fg["settle_time_s"][a]) for a in axes]
        vals += [repr(e[k]) if k in e else "" for k in ("p50", "p99", "max")]
        vals += [repr(g["p99"]) if "p99" in g else "", str(fg["converged"]) if "converged" in fg else ""]
        vals += ["" if r.get("kappa") is None else repr(r["kappa"]),
                 "" if r.get("kappa_preconditioned") is None else repr(r["kappa_preconditioned"]),
                 r.get("status", "")]
        out.append(",".join(vals))
    return "\n".join(out) + "\n"


def check_table_outputs(out_dir, weighting, overwrite=False):
    """Refuse a ``tune --out`` folder that cannot take the table files, before any case runs.

    The folder may exist (then it must be a writable folder, and its ``tune-<weighting>.*``
    files are replaced only with ``overwrite``) or not (then its parent must be a writable folder).
    """
    out_dir = os.fspath(out_dir)
    if os.path.islink(out_dir) and not os.path.exists(out_dir):
        raise InputError(f"--out {out_dir} is a dangling symbolic link; remove it or choose another folder")
    if os.path.exists(out_dir):
        if not os.path.isdir(out_dir):
            raise InputError(f"--out {out_dir} is a file; give a folder")
        if not os.access(out_dir, os.W_OK | os.X_OK):
            raise InputError(f"--out {out_dir}: the folder is not writable")
        for ext in ("md", "csv", "json"):
            check_output(os.path.join(out_dir, f"tune-{weighting}.{ext}"), overwrite=overwrite, name="--out")
    else:
        check_output(out_dir, kind="folder", name="--out")


def write_table_files(res, out_dir, axes=("x", "y"), overwrite=False):
    """Write ``tune-<weighting>.md``, ``.csv`` and ``.json`` of a Table I result into ``out_dir``.

    Returns
    -------
    dict
        ``{"md": path, "csv": path, "json": path}``.
    """
    os.makedirs(out_dir, exist_ok=True)
    base = os.path.join(out_dir, f"tune-{res['weighting']}")
    texts = {"md": table_markdown(res["rows"], axes), "csv": table_csv(res["rows"], axes),
             "json": json.dumps(res, indent=2, default=json_default, allow_nan=False)}
    for ext in texts:
        check_output(f"{base}.{ext}", overwrite=overwrite, name="--out")
    return {ext: str(write_text(f"{base}.{ext}", text, overwrite=overwrite)) for ext, text in texts.items()}
