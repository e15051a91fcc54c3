"""``README.md`` of an export: what is inside, how to build and check it, what it costs."""

from __future__ import annotations
from .. import __version__

__all__ = ["readme_text"]


def _g(x, digits=3):
    return f"{x:.{digits}g}"


def _verification(checks, fixed):
    if checks is None:
        return ("Not run at export time. `afmscan export ... --verify` compiles this folder with `cc` and "
                "checks it against afmscan's closed loop (see docs/export.md of afmscan); or replay QPs "
                "yourself as above.\n")
    lines = [f"Measured at export time (`--verify`): afmscan's closed loop (numba kernel, float FGM) over "
             f"{checks['samples']} samples of steps of both axes, every QP logged "
             f"({checks['constraint_active_fraction']:.1%} of them with a bound active); this folder "
             f"compiled with `cc {checks['cflags']}`.\n", "| check | result |", "|---|---|"]
    if fixed is None:
        s = checks["step"]
        lines += [f"| `afmscan_fgm` on the {checks['n_qps']} logged QPs: max abs(U - U_afmscan) / du_max | "
                  f"{_g(checks['fgm_max_abs_error_over_du_max'])} |",
                  f"| `afmscan_step` on the logged y, r: max abs(u - u_afmscan) / du_max | "
                  f"{_g(s['u_max_abs_error_over_du_max'])} |",
                  f"| ... max abs(du - du_afmscan) / du_max | {_g(s['du_max_abs_error_over_du_max'])} |",
                  f"| ... max abs(U - U_afmscan) / du_max | {_g(s['U_max_abs_error_over_du_max'])} |",
                  f"| ... max abs(xi - xi_afmscan) / max abs(xi) | {_g(s['xi_max_rel_error'])} |"]
    else:
        s = checks["step"]
        lines += [f"| `afmscan_fgm_int` on the {checks['n_qps']} quantised QPs: entries differing from "
                  f"afmscan's fixed-point kernel | {checks['fgm_int_mismatches']} |",
                  f"| `afmscan_fgm` (volts): entries differing from the kernel's | {checks['fgm_volts_mismatches']} |",
                  f"| `afmscan_step`: entries of U differing from the kernel on the step's own xi, U0 | "
                  f"{s['fgm_mismatches']} |",
                  f"| fixed against float: max abs(U - U_float) / du_max on the logged QPs | "
                  f"{_g(checks['fixed_vs_float_fgm_max_abs_error_over_du_max'])} |",
                  f"| `afmscan_step` against the float loop: max abs(u - u_float) / du_max | "
                  f"{_g(s['u_vs_float_loop_max_abs_error_over_du_max'])} |"]
    tm = checks.get("timing")
    if tm:
        lines += ["", "Time per call (CPU time; a machine shared with other jobs, so read the ratios):", "",
                  "| | C (this folder) | numba peer | C / numba |", "|---|---|---|---|",
                  f"| FGM, one QP (both axes) | {tm['c_fgm_us']:.2f} us | {tm['numba_fgm_batch_us']:.2f} us "
                  f"(the closed loop's FGM, float, q = Phi xi precomputed) | {tm['fgm_ratio_c_over_numba']:.2f} |"]
        if "numba_fixed_kernel_us" in tm:
            lines.append(f"| FGM, one QP, fixed point | {tm['c_fgm_us']:.2f} us | {tm['numba_fixed_kernel_us']:.2f} us "
                         f"(afmscan's integer kernel, dense MIMO QP) | {tm['fgm_ratio_c_over_numba_fixed']:.2f} |")
        lines.append(f"| one sample | {tm['c_step_us']:.2f} us (`afmscan_step`) | {tm['numba_closed_loop_sample_us']:.2f} "
                     f"us (closed loop, truth plant included) | {tm['step_ratio_c_over_numba_loop']:.2f} |")
    return "\n".join(lines) + "\n"


def readme_text(t, ops, mem, budget, checks=None):
    """The README of an export of ``t`` (:class:`~afmscan.export.tables.ControllerTables`)."""
    fx = t.fixed
    cfg = t.config["mpc_config"]
    names = ", ".join(t.axis_names)
    arith = f"fixed point {fx.qformat} ({fx.word}-bit words)" if fx is not None else "double precision"
    axes_rows = "\n".join(f"| {a.name} | {a.n} | {a.nd} | {a.nt} |" for a in t.axes)
    fixed_api = ""
    fixed_sec = ""
    if fx is not None:
        fp = fx.fp
        fixed_api = (
            "- `void afmscan_fgm_int(const int32_t z[NX], const int32_t U0[NU], int32_t U[NU])`: the same in "
            "integers, bit for bit afmscan's fixed-point kernel (`control.fixed_point.fgm_fixed`); `z = T xi` in "
            f"{fp.fmt_z.describe()}, `U0` and `U` in iterate units ({fp.fmt_v.describe()}, one unit = du_max), "
            "`U0` inside the box;\n"
            "- `afmscan_quantize_state`, `afmscan_quantize_iterate`, `afmscan_iterate_to_volts`: the conversions "
            "`afmscan_fgm` wraps around it (round half to even, saturation to the word).\n")
        fixed_sec = f"""
## Fixed point ({fx.qformat})

`--fixed Qm.n` names the format of the FGM iterates (f, t, U, v in units of du_max, the box is
[-1, 1]): m = {fx.qformat[1:].split('.')[0]} integer bits, n fraction bits and a sign bit make a word of
W = m + n + 1 = {fp.word} bits. Every other quantity gets afmscan's format for the same W:

| quantity | format |
|---|---|
| I - H/L | {fp.fmt_M.describe()} |
| Phi T^-1 / (L du_max) | {fp.fmt_Phi.describe()} |
| z = T xi (state scaling of the paper's Section V-A) | {fp.fmt_z.describe()} (holds abs(z) up to {fx.z_max:.3g}) |
| iterates f, t, U, v | {fp.fmt_v.describe()} |
| beta, 1 + beta | {fp.fmt_beta.describe()} |
| MAC accumulator | iterate format + {fp.guard} guard bits, int64 |

Products are exact in int64 and rounded half up (add 2^(s-1), shift right by s) to the
accumulator; dot products are rounded to the iterate format and saturated to the word; line 4 is
an integer clip. The estimator and the error state stay in double (the FGM is the part the
paper puts on the FPGA's MAC array); xi is quantised as it enters the FGM and saturates beyond
z_max = {fx.z_max:.3g} (afmscan's closed loop over the largest setpoint change of the stage, with
25 % headroom). The integer tables are in `tables.json` (`fixed_point`).
"""
    b = budget
    return f"""# afmscan controller export: {names}, {arith}

Generated by afmscan {__version__}. The MPC of Braker & Pao (2017) as afmscan designed it:
horizon N = {t.N}, {cfg['weighting']} weighting, R = gamma I with gamma = {cfg['gamma']:g},
J_max = {t.J_max} FGM iterations, kappa(H) = {t.L / t.mu:.0f}, du_max = {t.du_max_V:g} V per sample,
{1.0 / t.Ts_s:g} Hz. Do not edit these files: export again.

| file | what |
|---|---|
| `afmscan_mpc.h`, `afmscan_mpc.c` | the controller, C99, no dynamic memory, static const tables |
| `replay.c` | a main that replays logged QPs or samples from stdin (checks against afmscan) |
| `tables.json` | the same matrices and constants (for LabVIEW FPGA or HDL), with the paper's MIMO QP |
| `README.md` | this file |

## Build

    cc -std=c99 -O2 -Wall -Wextra -Werror -c afmscan_mpc.c        # into your project
    cc -std=c99 -O2 afmscan_mpc.c replay.c -o replay -lm          # the replay tool

Keep IEEE double arithmetic (no `-ffast-math`){" and the default rounding mode: the quantisation rounds half to even with `nearbyint`" if fx is not None else ""}.

## API (`afmscan_mpc.h`)

- `void afmscan_init(afmscan_state *s)`: a loop at rest at the origin;
- `void afmscan_step(afmscan_state *s, const double y[NY], const double r[NY], double u[NY])`: one sample,
  the whole controller: disturbance estimator (Kalman filter in filter form, innovation gate
  {t.axes[0].gate:g} V), error state xi = [xhat, delay register, u(k-1)] - N_xi (r - dhat), warm start
  (last solution shifted by one move, the last repeated, clipped to the box), the FGM, and
  u = u(k-1) + du(0). y and r in sensor volts, u in control volts. The state keeps the sample's
  `xi`, `U0`, `U` and `dhat` for logging. **Outside it**: the ADC that gives y, the DAC and the
  amplifier that take u (afmscan's simulation clips the applied input to the amplifier's slew and
  range after the controller), and the z feedback loop;
- `void afmscan_fgm(const double xi[NX], const double U0[NU], double U[NU])`: the QP step alone
  (Algorithm 1), on the data `afmscan step --save-qp FILE.npz` logs (`xi_e`, `U0`, `U`);
{fixed_api}
Orderings (those of `--save-qp`): xi = per axis its own states, then its delay register
(oldest first), then u(k-1) of each axis (NX = {t.nx}); U by time, axis a's move i is
`U[i*NY + a]` (NU = {t.nu}). Sizes per axis:

| axis | own states n | delay samples | incremental state nt |
|---|---|---|---|
{axes_rows}

A sample in an interrupt routine:

    static afmscan_state s;                 /* afmscan_init(&s) once */
    void on_sample(void) {{
        double y[AFMSCAN_NY], r[AFMSCAN_NY], u[AFMSCAN_NY];
        read_sensors(y); next_setpoint(r);  /* sensor volts */
        afmscan_step(&s, y, r, u);
        write_amplifier(u);                 /* control volts */
    }}

## Check it against afmscan

    afmscan step --amplitude 8um --save-qp qp.npz      # same tuning options as this export
    python -c "import numpy as np; d = np.load('qp.npz'); np.savetxt('qp.txt', np.hstack([d['xi_e'], d['U0']]), '%.17g')"
    ./replay < qp.txt > U.txt                           # compare with d['U']

`./replay step` takes rows of y then r and prints u, xi, U0, U per sample; `./replay info` the sizes;
`--repeat R` times R more passes (seconds per call on stderr).

## Cost per sample

| part | multiply-adds |
|---|---|
| estimator (innovation, filter, prediction) | {ops['estimator']} |
| error state | {ops['error_state']} |
| FGM line 1, f = Phi xi / L | {ops['fgm_f']} |
| FGM, {t.J_max} iterations x {ops['per_iteration']} (lines 3 and 5) | {ops['fgm_iterations']} |
| **total** | **{ops['total']}** ({ops['flops']} flops{', FGM products each also rounded and saturated' if fx is not None else ''}) |

plus {ops['compares']} compares (gate, box of the warm start, projections). The axes are solved one after the
other (H and Phi are block diagonal over the axes), which halves the FGM against the dense
{t.nu}-variable QP ({ops['fgm_dense_mimo']} multiply-adds).

Memory: {mem['tables']} bytes of static const tables, {mem['state']} bytes of `afmscan_state`
(between samples), {mem['stack_fgm']} bytes of stack in the FGM.

## FPGA budget (the paper's Fig. 3)

One sequential MAC per row of the MIMO QP, the same MACs for line 1, line 3 as
[I - H/L f][v; -1] and line 5 as [U_j+1 U_j][1 + beta; -beta], the estimator and the error
state on the same array; {b['word_bits']}-bit words, {b['clock_Hz'] / 1e6:g} MHz, Spartan-6 DSP48A1
({b['hardware']['dsp_input_bits']}-bit multipliers):

| | |
|---|---|
| MACs | {b['macs']} |
| DSP slices | {b['dsp_slices']} ({b['dsp_per_multiplier']} per multiplier) of {b['dsp_available']}: {'fits' if b['dsp_fit'] else 'does NOT fit'} |
| cycles: estimator + error state + f + {b['J_max']} x {b['cycles_per_iteration']} per iteration | {b['cycles_estimator']} + {b['cycles_error_state']} + {b['cycles_f']} + {b['J_max'] * b['cycles_per_iteration']} = {b['cycles_sample']} |
| time per sample | {b['time_sample_s'] * 1e6:.2f} us of {b['sample_period_s'] * 1e6:g} us: {'fits' if b['fits_period'] else 'does NOT fit'} |
| most iterations in the period | {b['max_J_in_period']} |
{fixed_sec}
## Verification

{_verification(checks, fx)}"""
