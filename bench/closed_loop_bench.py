"""The compiled closed loop against the reference engine and a lambdify + solve_ivp baseline.

One 20 s LQR + LuGre run from theta0 = 0.2325 with Q = diag(100, 1, 1, 1), R = 1 (the weights of
``bench/harness_bench.py``: the loop keeps a limit cycle instead of falling), at 1e-8 accuracy:
every engine runs at the loosest tolerance of a ladder whose max error in X (m) and theta (rad)
at its own output times, against a tight reference, is <= 1e-8. Tight reference: the baseline's
right-hand side (independent of the generated code) under DOP853 at rtol 1e-13 with dense output.

Engines (same process, medians of repeats):

- compiled: ``sim.compiled.run_compiled`` (generated C kernel, DOPRI5 and DOP853, with u and F),
  measured twice: output at its step ends (``out_step = 0``, the footing of the baselines, whose
  accuracy is measured at their step ends) and on a 10 ms grid of its dense output;
- reference: ``sim.stick_slip.simulate`` on the generated CasADi dynamics and controller (LSODA);
- baselines: eq. (1) from ``synth.plants.sipc()`` with LuGre typed in sympy, lambdified, under
  ``scipy.integrate.solve_ivp``. *The* baseline of the target is the one issue 3 defines, "written
  the way a user would without this toolkit (sympy.lambdify of the same equations + scipy
  solve_ivp at the same tolerance)": ``lambdify`` with its default modules and ``solve_ivp`` with
  its default method (RK45) at the compiled engine's rtol and atol. Two stronger baselines are
  measured beside it, so the ratio is not flattered by a weak one: ``lambdify(modules="math")``
  (scalar math, about 1.3x faster per call) under LSODA and under RK45, each at the loosest
  tolerance of the ladder that reaches the accuracy.

The floor: floating-point operations counted in the generated C (arithmetic operators in the
plant, law and friction code per right-hand side, times the right-hand sides the run evaluated,
plus the integrator's own per step and per DOP853 dense output, from the coefficient tables),
the libm calls timed by a C microbenchmark; against the measured time.

    .venv/bin/python bench/closed_loop_bench.py [--write]   # --write: docs/benchmarks.md
"""

from __future__ import annotations

import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from sim import stick_slip
from sim.atomic import write_text
from sim.cbuild import FP_FLAGS
from sim.compiled import CFLAGS, METHODS, run_compiled
from sim.friction import LuGre
from synth.emit.closed_loop import KERNEL_DIR
from synth.generate import write_generated
from synth.plants import sipc
from synth.specs import ControllerSpec, DynamicsSpec

ROOT = Path(__file__).resolve().parents[1]
Q = (100.0, 1.0, 1.0, 1.0)
X0 = (0.0, 0.2325, 0.0, 0.0)
T_FINAL = 20.0
ACCURACY = 1e-8
LADDER = tuple(m * 10.0**-e for e in range(6, 13) for m in (1.0, 0.3))[:-1]  # 1e-6 .. 1e-12
P = (0.815, 0.21, 0.305, 9.81)
TARGET_MS, TARGET_RATIO = 2.0, 200.0
STEP_CONTROL_CALLS = 2  # log and exp of the error norm per attempted step (err^a = exp(a log err))
SECTION = "## Compiled closed loop"
CFLAGS_C = tuple(f for f in CFLAGS if f not in ("-shared", "-fPIC"))  # the kernel's, as a program
ADAPTIVE = ("dopri5", "dop853")
OUTPUTS = {"grid": 0.01, "steps": 0.0}  # the compiled engine's out_step: 10 ms grid, step ends


def controller_folder(tmp: Path) -> Path:
    diag = tuple(tuple(Q[i] if i == j else 0.0 for j in range(4)) for i in range(4))
    out = tmp / "gen"
    write_generated(
        out,
        [
            ControllerSpec("sipc_lqr", "sipc", 1, diag, ((1.0,),)),
            DynamicsSpec("sipc_dynamics", "sipc"),
        ],
    )
    return out


def baseline_rhs(folder: Path, modules="math"):
    """The closed loop typed in sympy and lambdified: ``f(t, [X, theta, Xdot, thetadot, z])``.

    ``modules=None``: lambdify's default (numpy/scipy functions), as a user would write it.
    """
    import json

    plant = sipc()
    fr = LuGre()
    X, th, Xd, thd = plant.states
    u = plant.inputs[0]
    z = sp.Symbol("z")
    K = json.loads((folder / "sipc_lqr.coefficients.json").read_text())["K"][0]
    law = sum(k * s for k, s in zip(K, plant.states, strict=True))
    g = (fr.Fc + (fr.Fs - fr.Fc) * sp.exp(-((Xd / fr.vs) ** 2))) / fr.sigma0
    zdot = Xd - sp.Abs(Xd) * z / g
    F = fr.sigma0 * z + fr.sigma1 * zdot + fr.Fv * Xd
    rhs = [e.subs(plant.parameters).subs(u, law - F) for e in plant.rhs] + [zdot]
    args = (sp.Symbol("t"), [X, th, Xd, thd, z])
    f = sp.lambdify(args, rhs, modules=modules)  # None: lambdify's default modules
    return lambda t, y: f(t, y)


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def error(t, x, dense) -> float:
    return float(np.abs(x[:, :2] - dense(t).T[:, :2]).max())


def loosest(run, err_of):
    """First tolerance of the ladder meeting ACCURACY: ``(rtol, result, error)``."""
    for rtol in LADDER:
        out = run(rtol)
        e = err_of(out)
        if e <= ACCURACY:
            return rtol, out, e
    raise RuntimeError("no tolerance of the ladder reaches the accuracy")


LIBM_BENCH = r"""
#include <math.h>
#include <stdio.h>
#include <time.h>
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);
                          return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(void) {
    const int n = 20000000; volatile double sink = 0; double acc = 0, x = 0.1, t0;
    t0 = now(); for (int i = 0; i < n; ++i) { acc += sin(x); x += 1e-7; } sink = acc;
    printf("sin %.3f\n", (now() - t0) / n * 1e9);
    acc = 0; x = 0.1; t0 = now(); for (int i = 0; i < n; ++i) { acc += exp(-x); x += 1e-7; }
    sink = acc; printf("exp %.3f\n", (now() - t0) / n * 1e9);
    acc = 0; x = 0.1; t0 = now(); for (int i = 0; i < n; ++i) { acc += x * 1.0000001 + 1e-9; x += 1e-7; }
    sink = acc; printf("op %.3f\n", (now() - t0) / n / 3 * 1e9);
    (void)sink; return 0;
}
"""


C_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include "sipc_lqr_closed_loop.h"
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);
                          return t.tv_sec + 1e-9 * t.tv_nsec; }
static double T[70000], Y[70000 * 5], U[70000], F[70000];
int main(int argc, char **argv) {
    const double y0[5] = {@X0@}, p[4] = {@P@};
    const int lugre[1] = {SIPC_LQR_CLOSED_LOOP_FRICTION_LUGRE};
    double fp[SIPC_LQR_CLOSED_LOOP_N_FP] = {0};
    @FP@
    const int method = atoi(argv[1]), repeats = atoi(argv[4]);
    const double rtol = atof(argv[2]), out_step = atof(argv[3]);
    double y_end[5], t_end, times[1001];
    int n_out;
    long counts[5];
    for (int r = 0; r < repeats; ++r) {
        const double t0 = now();
        sipc_lqr_closed_loop_simulate(y0, p, lugre, fp, NULL, 0, 0.0, NULL, @T@, method, rtol,
                                      rtol * 1e-2, 0.0, SIPC_LQR_CLOSED_LOOP_BOUND, out_step,
                                      T, Y, U, F, NULL, 70000, &n_out, &t_end, y_end, counts);
        times[r] = now() - t0;
    }
    for (int r = 0; r < repeats; ++r) printf("%.9g\n", times[r]);
    return 0;
}
"""


def c_driver_time(tmp: Path, folder: Path, method: str, rtol: float, out_step: float) -> float:
    """Median seconds of the same run called from C (no Python): the kernel alone."""
    fr = LuGre()
    names = {"Fc": "FC", "Fs": "FS", "vs": "VS", "Fv": "FV", "sigma0": "SIGMA0", "sigma1": "SIGMA1"}
    fp = " ".join(  # by the header's index macros, not by an order written here
        f"fp[SIPC_LQR_CLOSED_LOOP_FP_{macro}] = {getattr(fr, name)!r};"
        for name, macro in names.items()
    )
    code = (
        C_DRIVER.replace("@X0@", ", ".join(map(repr, (*X0, 0.0))))
        .replace("@P@", ", ".join(map(repr, P)))
        .replace("@FP@", fp)
        .replace("@T@", repr(T_FINAL))
    )
    src, exe = tmp / "driver.c", tmp / "driver"
    src.write_text(code)
    kernel = folder / "sipc_lqr_closed_loop.c"
    cmd = ["cc", *CFLAGS_C, f"-I{folder}", "-o", str(exe), str(src), str(kernel), "-lm"]
    subprocess.run(cmd, check=True)
    args = [str(exe), str(METHODS.index(method)), repr(rtol), repr(out_step), "301"]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return statistics.median(float(v) for v in out.split())


def libm_costs(tmp: Path) -> dict:
    """ns per sin, per exp and per arithmetic operation (a simple loop: throughput, not latency)."""
    src = tmp / "libm.c"
    src.write_text(LIBM_BENCH)
    exe = tmp / "libm"
    subprocess.run(
        ["cc", "-std=gnu99", "-O2", *FP_FLAGS, "-o", str(exe), str(src), "-lm"], check=True
    )
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return {k: float(v) for k, v in (line.split() for line in out.splitlines())}


def _function_body(source: str, name: str) -> str:
    start = source.index(f"static void {name}(")
    body_start = source.index("{", start)
    depth, i = 0, body_start
    while True:
        depth += {"{": 1, "}": -1}.get(source[i], 0)
        if depth == 0:
            return source[body_start : i + 1]
        i += 1


def count_ops(code: str) -> tuple[int, int]:
    """(arithmetic operators, libm calls) in C code, comments and declarations excluded."""
    code = re.sub(r"/\*.*?\*/", "", code, flags=re.S)
    code = re.sub(r"const double \w+ = \w+\[\d+\];", "", code)  # loads
    code = re.sub(r"\w+\[\d+\]", "v", code)  # indexing, not arithmetic
    calls = len(re.findall(r"\b(sin|cos|exp)\(", code))
    pows = len(re.findall(r"\bpow\(", code))  # pow(x, 2): one multiplication
    code = re.sub(r"\b\w+\(", "(", code)
    ops = len(re.findall(r"(?<![eE])[-+*/](?!=)", code)) + pows
    return ops, calls


def integrator_ops(method: str) -> tuple[int, int]:
    """Arithmetic operations of the integrator itself (``NY = 5`` components, the error norm
    over all 5 with LuGre): ``(per attempted step, per DOP853 dense output)``."""
    n = 5
    if method == "dopri5":
        # stage combinations 2 * (1+2+3+4+5+5) + 6 with the h products, error 13 + 4, dense
        # output 13 + 8, per component.
        return n * (2 * 20 + 6 + 17 + 21), 0
    # a row of n_j terms: n_j products, n_j - 1 sums, h times it, plus y: 2 n_j + 1.
    a, e5, bhh, d = _dop853_rows()
    stages = sum(2 * a[i] + 1 for i in range(2, 14))
    error = 2 * bhh + 2 * e5 - 1 + 2 + 6  # e3, e5, scale, squares
    hermite = 6
    dense = sum(2 * a[i] + 1 for i in (14, 15, 16))
    dense += sum(2 * row for row in d)
    return n * (stages + error + hermite), n * dense


def _dop853_rows():
    """Nonzero coefficients per row of DOP853's tables, counted in synth/kernel/integrators.h:
    ``({stage: terms}, E5 terms, BHH terms, [terms of each dense row])``, row 13 the weights."""
    text = (KERNEL_DIR / "integrators.h").read_text()
    a = {}
    for i, _ in re.findall(r"static const double DP8_A_(\d+)_(\d+) =", text):
        a[int(i)] = a.get(int(i), 0) + 1
    a[13] = len(re.findall(r"static const double DP8_B_\d+ =", text))
    e5 = len(re.findall(r"static const double DP8_E5_\d+ =", text))
    bhh = len(re.findall(r"static const double DP8_BHH_\d+ =", text))
    d = [len(re.findall(rf"static const double DP8_D_{r}_\d+ =", text)) for r in (4, 5, 6, 7)]
    return a, e5, bhh, d


def floor_estimate(kernel_c: Path, run, method: str, costs: dict) -> dict:
    source = kernel_c.read_text()
    plant_ops, plant_calls = count_ops(_function_body(source, "plant_dynamics"))
    law_ops, law_calls = count_ops(_function_body(source, "feedback_law"))
    # LuGre branch of friction_force (stribeck 6, zdot 5, F 5) and closed_loop (applied,
    # u + d): counted by hand.
    friction_ops, friction_calls = 18, 1
    rhs_ops = plant_ops + law_ops + friction_ops
    rhs_calls = plant_calls + law_calls + friction_calls
    step_ops, dense_ops = integrator_ops(method)
    n = run.n_steps + run.n_rejected
    ops = run.n_rhs * rhs_ops + n * step_ops + run.n_dense * dense_ops
    calls = run.n_rhs * rhs_calls + n * STEP_CONTROL_CALLS
    floor_s = (ops * costs["op"] + calls * costs["sin"]) * 1e-9
    return {
        "rhs_ops": rhs_ops,
        "rhs_calls": rhs_calls,
        "step_ops": step_ops,
        "dense_ops": dense_ops,
        "ops": ops,
        "calls": calls,
        "steps": n,
        "floor_s": floor_s,
    }


def _readings_line(ratios: dict) -> str:
    """Which readings of the baseline meet the ratio target, and which miss it (this run)."""
    meet = [f"{k} ({v:.0f}x)" for k, v in ratios.items() if v >= TARGET_RATIO]
    miss = [f"{k} ({v:.0f}x)" for k, v in ratios.items() if v < TARGET_RATIO]
    return (
        f">= {TARGET_RATIO:g}x in this run under: {', '.join(meet) or 'none'}; "
        f"not under: {', '.join(miss) or 'none'}."
    )


def _ratio_cells(t: float, baselines: dict) -> str:
    return " | ".join(f"{b_time / t:.3g}x" for b_time in baselines.values())


def main(write: bool) -> None:
    load_at_start = os.getloadavg()[0]  # 1-minute load average
    if shutil.which("cc") is None:
        sys.exit("closed_loop_bench: needs a C compiler (cc)")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        folder = controller_folder(tmp)
        f_base = baseline_rhs(folder)
        y0 = [*X0, 0.0]
        print("tight reference: baseline RHS, DOP853 rtol 1e-13 ...", flush=True)
        tight = solve_ivp(
            f_base, (0, T_FINAL), y0, "DOP853", rtol=1e-13, atol=1e-15, dense_output=True
        )
        dense = tight.sol

        def compiled(rtol, method, output):
            return run_compiled(
                "sipc_lqr", X0, t_final=T_FINAL, friction="lugre", method=method, rtol=rtol,
                atol=rtol * 1e-2, output_step=OUTPUTS[output], generated=folder,
            )  # fmt: skip

        run_compiled("sipc_lqr", X0, t_final=1.0, friction="lugre", generated=folder)  # build
        configs = {}  # (method, output) -> (rtol, run, error, time)
        for method in ADAPTIVE:
            for output in OUTPUTS:
                rtol, run, err = loosest(
                    lambda r, m=method, o=output: compiled(r, m, o),
                    lambda r: error(r.t, r.x, dense),
                )
                assert run.status == "ok", run.status
                t, _ = median_time(lambda m=method, o=output, r=rtol: compiled(r, m, o), 101)
                configs[method, output] = (rtol, run, err, t)
        best = min(configs, key=lambda k: configs[k][3])
        c_rtol, c_run, c_err, c_time = configs[best]

        dyn = ca.Function.load(str(folder / "sipc_dynamics.casadi"))
        law = ca.Function.load(str(folder / "sipc_lqr.casadi"))

        def reference(rtol):
            return stick_slip.simulate(
                lambda t, x, a: np.asarray(dyn(x, a, P)).ravel(), X0, (0.0, T_FINAL), LuGre(),
                u=lambda t, x: float(law(x)), position_index=0, velocity_index=2,
                stop=lambda t, x: abs(x[1]) - np.pi / 2, rtol=rtol, atol=rtol * 1e-2,
            )  # fmt: skip

        r_rtol, r_run, r_err = loosest(reference, lambda s: error(s.t, s.x, dense))
        r_time, _ = median_time(lambda: reference(r_rtol), 3)

        f_user = baseline_rhs(folder, modules=None)
        baseline_defs = {
            "issue": (f_user, "RK45"),  # solve_ivp's default method
            "LSODA (math)": (f_base, "LSODA"),
            "RK45 (math)": (f_base, "RK45"),
        }
        baselines = {}  # name -> (rtol, solution, error, time)
        for name, (f, method) in baseline_defs.items():

            def run_baseline(rtol, f=f, method=method):
                return solve_ivp(f, (0, T_FINAL), y0, method, rtol=rtol, atol=rtol * 1e-2)

            b_rtol, b_run, b_err = loosest(run_baseline, lambda s: error(s.t, s.y.T, dense))
            b_time, _ = median_time(lambda r=b_rtol, g=run_baseline: g(r), 3)
            baselines[name] = (b_rtol, b_run, b_err, b_time)
        times = {name: b[3] for name, b in baselines.items()}
        # issue 3's words, "at the same tolerance", read literally: the issue's baseline at the
        # fastest compiled configuration's own rtol, whether or not that reaches the accuracy
        same_time, same_run = median_time(
            lambda: solve_ivp(f_user, (0, T_FINAL), y0, rtol=c_rtol, atol=c_rtol * 1e-2), 3
        )
        same_err = error(same_run.t, same_run.y.T, dense)
        # both on the 10 ms grid: the issue's baseline asked for the grid (t_eval, solve_ivp's
        # 4th-order interpolant), at the loosest rtol whose grid values reach the accuracy
        grid = np.arange(0.0, T_FINAL + 1e-9, OUTPUTS["grid"])

        def baseline_on_grid(rtol):
            return solve_ivp(f_user, (0, T_FINAL), y0, rtol=rtol, atol=rtol * 1e-2, t_eval=grid)

        base_grid_rtol, base_grid_run, base_grid_err = loosest(
            baseline_on_grid, lambda s: error(s.t, s.y.T, dense)
        )
        base_grid_time, _ = median_time(lambda: baseline_on_grid(base_grid_rtol), 3)

        costs = libm_costs(tmp)
        c_alone = c_driver_time(tmp, folder, best[0], c_rtol, OUTPUTS[best[1]])
        call_time, _ = median_time(
            lambda: run_compiled(
                "sipc_lqr", X0, t_final=1e-4, friction="lugre", method=best[0], rtol=c_rtol,
                atol=c_rtol * 1e-2, output_step=OUTPUTS[best[1]], generated=folder,
            ),
            1001,
        )  # fmt: skip
        kernel_c = folder / "sipc_lqr_closed_loop.c"
        floors = {k: floor_estimate(kernel_c, configs[k][1], k[0], costs) for k in configs}
        rk4_time, rk4 = median_time(
            lambda: run_compiled(
                "sipc_lqr", X0, t_final=T_FINAL, friction="lugre", method="rk4", h=1e-3,
                output_step=0.01, generated=folder,
            ),
            21,
        )  # fmt: skip
        rk4_err = error(rk4.t, rk4.x, dense)
        stiff_lines = stiff_section(folder)

    output_names = {"grid": "10 ms grid", "steps": "step ends"}
    rows = [
        (f"compiled (C kernel, {m.upper()}, {output_names[o]})", rtol, err, run.n_steps,
         run.n_rhs, t)
        for (m, o), (rtol, run, err, t) in configs.items()
    ]  # fmt: skip
    rows += [
        ("compiled (C kernel, RK4 h = 1 ms, 10 ms grid)", None, rk4_err, rk4.n_steps, rk4.n_rhs,
         rk4_time),
        ("reference (stick_slip + CasADi, LSODA)", r_rtol, r_err, len(r_run.t), None, r_time),
    ]  # fmt: skip
    labels = {
        "issue": "baseline as issue 3 defines it (lambdify defaults + solve_ivp defaults, RK45)",
        "LSODA (math)": "baseline, stronger (lambdify math + solve_ivp LSODA)",
        "RK45 (math)": "baseline, stronger (lambdify math + solve_ivp RK45)",
    }
    rows += [
        (labels[name], b_rtol, b_err, b_run.t.size, b_run.nfev, b_time)
        for name, (b_rtol, b_run, b_err, b_time) in baselines.items()
    ]
    lines = [
        SECTION,
        "",
        "`bench/closed_loop_bench.py`: one 20 s LQR + LuGre run, Q = diag(100, 1, 1, 1), R = 1,",
        "theta0 = 0.2325 (a limit cycle, no fall). Every engine runs at the loosest rtol",
        f"(atol = rtol/100) of {', '.join(f'{r:g}' for r in LADDER)} whose max error in X and",
        f"theta at its output times is <= {ACCURACY:g} against a tight reference (the",
        "baseline's independent right-hand side, DOP853 rtol 1e-13, dense output). Output times:",
        "the baselines' are their step ends (what solve_ivp returns; the issue's baseline is",
        "also run on the 10 ms grid, below the table); the compiled engine is measured both",
        "ways, at its step ends (out_step = 0, the same footing) and on a 10 ms grid of its",
        "dense output (out_step = 0.01, a stricter test: the interpolant must be accurate",
        "too). Medians in one process; RHS = right-hand-side evaluations. The target's",
        "baseline is issue 3's, 'written the way a user would without this toolkit': the same",
        "equations lambdified with sympy's defaults under solve_ivp's defaults (RK45); 'at the",
        "same tolerance' is read as at the same accuracy (a baseline at the compiled engine's",
        "rtol would be run looser or tighter than it needs). Two stronger baselines (scalar",
        "`math` lambdify, LSODA and RK45) are measured beside it. Measured "
        f"{time.strftime('%Y-%m-%d %H:%M')} (load average {load_at_start:.2f} at the start).",
        "",
        "| engine | rtol | max error | steps | RHS | time (ms) | "
        + " | ".join(f"{name} baseline / engine" for name in baselines)
        + " |",
        "|---|---|---|---|---|---|" + "---|" * len(baselines),
    ]
    for name, rtol, err, steps, rhs, t in rows:
        tol = "–" if rtol is None else f"{rtol:g}"
        nrhs = "–" if rhs is None else str(rhs)
        lines.append(
            f"| {name} | {tol} | {err:.2g} | {steps} | {nrhs} | {t * 1e3:.3g} | "
            f"{_ratio_cells(t, times)} |"
        )
    verdict_ms = "meets" if c_time * 1e3 <= TARGET_MS else "misses"
    issue_ratio = times["issue"] / c_time
    strongest = min(times, key=times.get)
    grid_best = min((k for k in configs if k[1] == "grid"), key=lambda k: configs[k][3])
    g_time = configs[grid_best][3]

    grid_rtol, steps_rtol = configs["dop853", "grid"][0], configs["dop853", "steps"][0]
    dop853_note = (
        f"DOP853 needs rtol {grid_rtol:g} on the grid against {steps_rtol:g} at its step ends"
        if grid_rtol != steps_rtol
        else f"DOP853 reaches the accuracy at rtol {grid_rtol:g} both on the grid and at its step ends"
    ) + (
        ": with LuGre its steps are capped at h * (bristle rate) <= 2 so that its 7th-order "
        "interpolant stays accurate on the stiff bristle mode (uncapped it needed rtol 3e-10 on "
        "the grid), and the grid costs 3 extra right-hand sides on the steps that hold an "
        "output time."
    )

    def verdict(ratio):
        return "meets" if ratio >= TARGET_RATIO else "misses"

    lines += [
        "",
        f"Fastest compiled at {ACCURACY:g}: {best[0].upper()} with output at its "
        f"{output_names[best[1]]}, {c_time * 1e3:.3g} ms per 20 s run ({verdict_ms} the "
        f"<= {TARGET_MS:g} ms target), {issue_ratio:.0f}x the issue's baseline "
        f"({verdict(issue_ratio)} >= {TARGET_RATIO:g}x); against the strongest baseline "
        f"({strongest}) {times[strongest] / c_time:.0f}x ({verdict(times[strongest] / c_time)} "
        f"{TARGET_RATIO:g}x); {r_time / c_time:.0f}x the reference engine; "
        f"{c_run.n_rejected} rejected steps, {c_run.n_switches} velocity reversals located. "
        f"Called from C (a driver linked to the kernel, {' '.join(CFLAGS_C)}) the same run takes "
        f"{c_alone * 1e3:.3g} ms; the Python call itself (ctypes, argument checks, output "
        f"arrays: a run of 0.1 ms) costs {call_time * 1e6:.0f} us. "
        f"On the 10 ms grid the fastest is {grid_best[0].upper()}, {g_time * 1e3:.3g} ms: "
        f"{times['issue'] / g_time:.0f}x the issue's baseline ({verdict(times['issue'] / g_time)}"
        f" {TARGET_RATIO:g}x), {times[strongest] / g_time:.0f}x the strongest. " + dop853_note,
        "",
        f'Read literally, "at the same tolerance": the issue\'s baseline at the fastest compiled '
        f"configuration's rtol {c_rtol:g} takes {same_time * 1e3:.3g} ms (max error "
        f"{same_err:.2g}{'' if same_err <= ACCURACY else ', short of the accuracy'}): "
        f"{same_time / c_time:.0f}x ({verdict(same_time / c_time)} {TARGET_RATIO:g}x). "
        f"Both on the 10 ms grid (the baseline with t_eval, its 4th-order interpolant): the "
        f"issue's baseline needs rtol {base_grid_rtol:g} (max error {base_grid_err:.2g}, "
        f"{base_grid_run.nfev} RHS) and takes {base_grid_time * 1e3:.3g} ms, "
        f"{base_grid_time / g_time:.0f}x the compiled engine's grid run "
        f"({verdict(base_grid_time / g_time)} {TARGET_RATIO:g}x). "
        + _readings_line(
            {
                "same accuracy, step ends": issue_ratio,
                "same accuracy, both on the 10 ms grid": base_grid_time / g_time,
                "same accuracy, compiled on the 10 ms grid, baseline at step ends": times["issue"]
                / g_time,
                "same rtol": same_time / c_time,
                f"strongest baseline ({strongest})": times[strongest] / c_time,
            }
        ),
        "",
    ]
    fl0 = next(iter(floors.values()))
    lines += [
        f"Floor estimate: the generated C has {fl0['rhs_ops']} arithmetic operations and "
        f"{fl0['rhs_calls']} libm calls (sin, cos, exp) per closed-loop right-hand side (plant "
        f"eq. (1), the law, LuGre); the integrator adds {STEP_CONTROL_CALLS} libm calls (log, "
        "exp of the step control) and the operations below per attempted step (DOP853: and "
        "per dense output). Operations at "
        f"{costs['op']:.2f} ns and calls at {costs['sin']:.1f} ns (sin; exp {costs['exp']:.1f} "
        "ns), throughputs of simple C loops on this machine. The estimate is no strict bound: "
        "the right-hand side is one dependency chain (exp, then a division, per stage), so "
        "latency rather than throughput sets its cost, while the integrator's independent "
        "component updates overlap; a ratio near 1 says the engine spends its time in that "
        "arithmetic, not in bookkeeping, output or the Python call.",
        "",
        "| compiled | ops / step | ops / dense output | attempted steps | RHS | operations | "
        "calls | estimate (ms) | measured (ms) | measured / estimate |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (m, o), fl in floors.items():
        m_time = configs[m, o][3]
        dense_ops = fl["dense_ops"] or "–"
        lines.append(
            f"| {m.upper()}, {output_names[o]} | {fl['step_ops']} | {dense_ops} | {fl['steps']} "
            f"| {configs[m, o][1].n_rhs} | {fl['ops']} | {fl['calls']} | "
            f"{fl['floor_s'] * 1e3:.2f} | {m_time * 1e3:.2f} | {m_time / fl['floor_s']:.2f} |"
        )
    lines.append("")
    lines += stiff_lines
    text = "\n".join(lines)
    print(text)
    if write:
        write_section(SECTION, text)


def write_section(section: str, text: str) -> None:
    """Replace ``section`` (up to the next ``## ``) of docs/benchmarks.md by ``text``."""
    path = ROOT / "docs" / "benchmarks.md"
    old = path.read_text() if path.exists() else "# Benchmarks\n"
    pattern = re.compile(rf"^{re.escape(section)}\n.*?(?=^## |\Z)", re.S | re.M)
    new = (
        pattern.sub(lambda m: text, old)
        if pattern.search(old)
        else old.rstrip("\n") + "\n\n" + text
    )
    write_text(path, new)  # temporary file + rename: never half-written
    print(f"wrote {path}")


STIFF_SIGMA0 = (121.0, 1e3, 1e4, 1e5, 1e6)
STIFF_RTOL = (1e-6, 1e-8)


def stiff_section(folder: Path) -> list[str]:
    """DOPRI5 against RODAS4 as the bristles stiffen (sigma1 = max(70, sqrt(sigma0)))."""
    rows = []
    for sigma0 in STIFF_SIGMA0:
        fp = {"sigma0": sigma0, "sigma1": max(70.0, sigma0**0.5)}

        def run(method, rtol, fp=fp):
            return run_compiled(
                "sipc_lqr", X0, t_final=T_FINAL, friction={"cart": ("lugre", fp)}, method=method,
                rtol=rtol, atol=rtol * 1e-2, output_step=0.01, generated=folder,
            )  # fmt: skip

        tight = run("dopri5", 1e-11)
        for rtol in STIFF_RTOL:
            cells = []
            for method in ("dopri5", "rodas4"):
                t, r = median_time(lambda m=method, r_=rtol: run(m, r_), 5)
                err = float(np.abs(r.x[:, :2] - tight.x[:, :2]).max())
                cells.append((t, r, err))
            auto = run("auto", rtol).method
            rows.append((sigma0, fp["sigma1"], rtol, cells, auto))
    lines = [
        "### Stiff LuGre bristles",
        "",
        "The same run with stiffer bristles (sigma1 = max(70, sqrt(sigma0)) N s/m; the LuGre",
        "literature's sigma0 is often 1e5 N/m, Table 2's is 121), 10 ms grid, errors in X and",
        "theta against DOPRI5 at rtol 1e-11. The bristle rate sigma0 |v| / h(v) bounds DOPRI5's",
        "step by stability (about 3.3 / rate); RODAS4 (linearly implicit, 6 right-hand sides, the",
        'analytic Jacobian and a 5 x 5 LU a step) is bounded by accuracy only. `method="auto"` (the',
        "default of `run_compiled`, `sim run` and `sim sweep`) takes RODAS4 when sigma0 * 0.5 / Fc",
        "exceeds 1e4 1/s.",
        "",
        "| sigma0 (N/m) | rtol | DOPRI5 ms | steps | error | RODAS4 ms | steps | error "
        "| DOPRI5 / RODAS4 | auto |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for sigma0, _sigma1, rtol, ((t5, r5, e5), (tr, rr, er)), auto in rows:
        lines.append(
            f"| {sigma0:g} | {rtol:g} | {t5 * 1e3:.3g} | {r5.n_steps} | {e5:.2g} | "
            f"{tr * 1e3:.3g} | {rr.n_steps} | {er:.2g} | {t5 / tr:.2g}x | {auto} |"
        )
    lines.append("")
    return lines


if __name__ == "__main__":
    main("--write" in sys.argv[1:])
