"""C99 sources of an exported controller, from templates kept as package data.

The templates (``afmscan/export/templates/*.in``) are C files with ``${name}`` holes
(:class:`string.Template`): the C reads, diffs and compiles as C in review, and only the
sizes, constants and tables are generated here. (Python string templates inside this module
would hide ~400 lines of C in string literals; a template engine such as Jinja would be a
new dependency for what ``string.Template`` does.)

Doubles are written with :func:`repr`, the shortest text that reads back to the same double
(C compilers convert decimal literals correctly rounded), int32 tables as integers.
"""

from __future__ import annotations

import math
from importlib import resources
from string import Template

import numpy as np

from .._shared.errors import InputError
from .. import __version__

__all__ = ["c_double", "render_c_sources", "HEADER", "SOURCE", "REPLAY"]

HEADER, SOURCE, REPLAY = "afmscan_mpc.h", "afmscan_mpc.c", "replay.c"
_PER_LINE = 4


def _template(name):
    return Template(resources.files(__package__).joinpath("templates", name).read_text(encoding="utf-8"))


def c_double(x):
    """A C literal that reads back as the double ``x`` (``repr`` round-trips)."""
    x = float(x)
    if math.isnan(x):
        raise InputError("a table holds NaN; it cannot be exported")
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "(-HUGE_VAL)"
    s = repr(x)
    return s if ("." in s or "e" in s) else s + ".0"


def c_int(x):
    x = int(x)
    if x == -(2 ** 31):
        return "INT32_MIN"
    return str(x)


def _array(ctype, name, values, fmt, comment):
    flat = list(np.asarray(values).ravel())
    shape = " * ".join(str(d) for d in np.shape(values)) or "1"
    lines = [", ".join(fmt(v) for v in flat[i:i + _PER_LINE]) for i in range(0, len(flat), _PER_LINE)]
    body = ",\n    ".join(lines)
    return f"/* {comment} */\nstatic const {ctype} {name}[{shape}] = {{\n    {body}\n}};\n"


def _describe_tuning(t):
    cfg = t.config["mpc_config"]
    return (f"N = {cfg['horizon']}, {cfg['weighting']} weighting, gamma = {cfg['gamma']:g}, J_max = {cfg['J_max']}, "
            f"warm start {'on' if cfg['warm_start'] else 'off'}, kappa(H) = {t.L / t.mu:.0f}")


def render_c_sources(t, version=None):
    """The three C files of an export of :class:`~afmscan.export.tables.ControllerTables`.

    Returns
    -------
    dict
        File name -> text: ``afmscan_mpc.h``, ``afmscan_mpc.c``, ``replay.c``.
    """
    if version is None:
        version = __version__
    fx = t.fixed
    names = t.axis_names
    tables, sizes, inits = [], [], []
    e_off = r_off = 0
    for k, a in enumerate(t.axes):
        def add(ctype, nm, values, fmt, comment):
            tables.append(_array(ctype, f"{nm}_{k}", values, fmt, f"axis {a.name}: {comment}"))
            sizes.append(f"sizeof {nm}_{k}")
            return f"{nm}_{k}"
        fields = [f".n = {a.n}", f".nd = {a.nd}", f".nt = {a.nt}", f".e_off = {e_off}", f".r_off = {r_off}",
                  ".Aet = " + add("double", "AET", np.asarray(a.Ae).T, c_double,
                                  f"estimator A_o ({a.ne} x {a.ne}) stored by columns"),
                  ".Be = " + add("double", "BE", a.Be, c_double, "estimator B_o"),
                  ".Ce = " + add("double", "CE", a.Ce, c_double, "estimator C_o"),
                  ".Me = " + add("double", "ME", a.Me, c_double, "estimator filter gain"),
                  f".gate = {c_double(a.gate)}",
                  ".Nxi = " + add("double", "NXI", a.Nxi, c_double, "steady-state map N_xi (eq. 4)"),
                  ".xi_index = " + add("int", "XI_INDEX", a.xi_index, c_int,
                                       "positions of its incremental state in xi")]
        if fx is None:
            fields += [".Phit = " + add("double", "PHIT", np.asarray(a.Phi).T, c_double,
                                        f"Phi of eq. (6) ({t.N} x {a.nt}) stored by columns"),
                       ".Mt = " + add("double", "MT", np.asarray(a.M).T, c_double,
                                      f"I - H/L ({t.N} x {t.N}) stored by columns")]
        else:
            fields += [".Phi_q = " + add("int32_t", "PHI_Q", fx.Phi_int[k], c_int,
                                         f"Phi T^-1 / (L du_max) in {fx.fp.fmt_Phi.describe()} ({t.N} x {a.nt})"),
                       ".M_q = " + add("int32_t", "M_Q", fx.M_int[k], c_int,
                                       f"I - H/L in {fx.fp.fmt_M.describe()} ({t.N} x {t.N}, row-major)"),
                       ".ub_q = " + add("int32_t", "UB_Q", fx.ub_int[k], c_int, "box in iterate units"),
                       ".T = " + add("double", "T", fx.T[k], c_double, "state scaling T (Section V-A)")]
        inits.append("    {" + ", ".join(fields) + "},  /* " + a.name + " */\n")
        e_off += a.ne
        r_off += a.nd
    if fx is None:
        axis_fgm_fields = ("    const double *Phit;     /* Phi, N x nt, by columns */\n"
                           "    const double *Mt;       /* I - H/L, N x N, by columns */\n")
        if t.tol_V > 0:          # the early exit of MPCConfig.fgm_tol_V
            early = dict(
                tol_decl=f"static const double FGM_TOL_V = {c_double(t.tol_V)};  /* early exit when no move "
                         f"changes by more */\n",
                step_decl="            double step = 0.0;\n",
                step_update="                if (fabs(un - w[i]) > step)\n                    step = fabs(un - w[i]);\n",
                step_test="            if (step <= FGM_TOL_V)\n                break;\n")
        else:                    # exactly J_max iterations, as Algorithm 1
            early = dict(tol_decl="", step_decl="", step_update="", step_test="")
        fgm = _template("fgm_float.c.in").substitute(
            early, inv_L=c_double(t.inv_L), beta=c_double(t.beta), b1=c_double(1.0 + t.beta))
        fixed_api = ""
        fgm_note = ("In double precision; U0 and U in control V.")
    else:
        fp = fx.fp
        axis_fgm_fields = ("    const int32_t *Phi_q;   /* N x nt, row-major */\n"
                           "    const int32_t *M_q;     /* N x N, row-major */\n"
                           "    const int32_t *ub_q;    /* N */\n"
                           "    const double *T;        /* nt: z = T xi */\n")
        fgm = _template("fgm_fixed.c.in").substitute(
            word=fp.word, fmt_M=fp.fmt_M.describe(), fmt_Phi=fp.fmt_Phi.describe(), fmt_z=fp.fmt_z.describe(),
            fmt_v=fp.fmt_v.describe(), fmt_beta=fp.fmt_beta.describe(), sh_M=fp.sh_M, sh_Phi=fp.sh_Phi,
            sh_b=fp.sh_b, guard=fp.guard, lo=c_int(fp.fmt_v.min_int), hi=c_int(fp.fmt_v.max_int), b1_int=c_int(fp.b1_int), b2_int=c_int(fp.b2_int),
            z_scale=c_double(2.0 ** fp.fmt_z.frac), v_scale=c_double(2.0 ** fp.fmt_v.frac),
            v_lsb=c_double(2.0 ** -fp.fmt_v.frac), unit=c_double(fp.du_scale))
        fixed_api = (
            f"\n/* Fixed point ({fx.qformat}, {fp.word}-bit words): the integer FGM and its conversions. */\n"
            f"#define AFMSCAN_WORD_BITS {fp.word}\n"
            f"#define AFMSCAN_Z_FRAC {fp.fmt_z.frac}        /* z = T xi in {fp.fmt_z.describe()} */\n"
            f"#define AFMSCAN_ITERATE_FRAC {fp.fmt_v.frac}  /* iterates in {fp.fmt_v.describe()}, "
            f"units of du_max */\n"
            "/* Algorithm 1 in integers, bit for bit afmscan's fixed-point kernel; U0 inside the box. */\n"
            "void afmscan_fgm_int(const int32_t z[AFMSCAN_NX], const int32_t U0[AFMSCAN_NU], "
            "int32_t U[AFMSCAN_NU]);\n"
            "/* z = T xi rounded (half to even) and saturated to the word. */\n"
            "void afmscan_quantize_state(const double xi[AFMSCAN_NX], int32_t z[AFMSCAN_NX]);\n"
            "/* volts to iterate units, rounded, saturated, projected onto the box. */\n"
            "void afmscan_quantize_iterate(const double U_V[AFMSCAN_NU], int32_t U[AFMSCAN_NU]);\n"
            "void afmscan_iterate_to_volts(const int32_t U[AFMSCAN_NU], double U_V[AFMSCAN_NU]);\n")
        fgm_note = ("In fixed point: xi and U0 are quantised (afmscan_quantize_state, _iterate), the\n"
                    " * iterations run in integers (afmscan_fgm_int) and U comes back in control V.")
    common = dict(
        version=version, axis_list=", ".join(names), NY=t.m, N=t.N, NX=t.nx, NU=t.nu, J_max=t.J_max,
        NE=sum(a.ne for a in t.axes), NT_MAX=max(a.nt for a in t.axes), ND=sum(a.nd for a in t.axes), fixed=int(fx is not None),
        qformat=fx.qformat if fx is not None else "not used", Ts_s=c_double(t.Ts_s), du_max=c_double(t.du_max_V),
        arithmetic=("fixed point " + fx.qformat) if fx is not None else "double precision",
        rate_Hz=f"{1.0 / t.Ts_s:g}", tuning=_describe_tuning(t),
        sensor_um_per_V=f"{t.config['model']['sensor_m_per_V'] * 1e6:g}", axis0=names[0],
        second_axis="".join(f"du_{n}(0), " for n in names[1:]))
    header = _template("afmscan_mpc.h.in").substitute(common, fixed_api=fixed_api, fgm_note=fgm_note)
    warm_expr = ("i < AFMSCAN_NU - AFMSCAN_NY ? s->U[i + AFMSCAN_NY] : s->U[i]" if t.warm_start else "0.0")
    source = _template("afmscan_mpc.c.in").substitute(
        common, tables="\n".join(tables), axis_fgm_fields=axis_fgm_fields, axes_init="".join(inits),
        table_bytes_expr="\n    " + "\n    + ".join(sizes), fgm=fgm, warm_expr=warm_expr)
    replay = _template("replay.c.in").substitute(common)
    return {HEADER: header, SOURCE: source, REPLAY: replay}
