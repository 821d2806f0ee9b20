"""The closed-loop kernel of this tree against the one of ``main`` (issue 13: no regression),
and the DIPC with friction at its three joints.

SIPC: the run of ``bench/closed_loop_bench.py`` (20 s, LQR with Q = diag(100, 1, 1, 1), R = 1,
theta0 = 0.2325, rtol 1e-8, atol 1e-10, 10 ms grid) under no friction, Coulomb and LuGre, with
DOPRI5 and DOP853. ``main``'s sources are exported (``git archive``) and its ``synth`` writes
its kernel; this tree's writes the new one. Both are timed in this run, alternately:

- from C: one driver source compiled against each kernel (it picks the call by the header), the
  kernel's flags (:data:`sim.compiled.CFLAGS`), median of 201 runs per round (CPU time),
  rounds alternated;
- from Python: ``run_compiled`` by controller name in a process of each tree (each tree's
  call form: ``main`` before issue 13 has only ``run_compiled(controller, friction, x0,
  t_final, ...)``), alternated.

DIPC (``examples/dipc.py:dipc_joints``, LQR Q = I, R = 1): 20 s from theta1 = 0.1, phi = -0.05
with the cart on Coulomb friction and both joints on Stribeck (exponential) friction (the
example's parameters), rtol 1e-8,
atol 1e-10, 10 ms grid; its error against the same run at rtol 1e-12.

Call overhead (item 9): the per-call cost of ``run_compiled`` on a t_final = 0.01 s run (a few
steps: the Python side and the call, not the loop), 1000 calls a round, in a process of each
tree: ``main`` by controller name (its only form), this tree by name and with a loaded
:class:`sim.compiled.Kernel`; CPU and wall medians of the rounds, processes alternated.

Routing: ``sim.simulate.simulate(..., engine="auto")`` (prepare the setup, route to the kernel,
build the result and its metrics) against a direct ``run_compiled`` of the same run,
alternated, CPU medians of 41 pairs: the SIPC (LQR of ``generated/``, LuGre, 20 s) and the
Furuta pendulum (``synth design --plant furuta --degree 1``, Coulomb at the arm, 10 s), whose
folder is used once its files have settled (:data:`sim.cbuild.SETTLE_NS` after they were
written: younger files are hashed on every call). Beside them, in the same run, where the
routing time goes: ``prepare`` alone and ``sim.metrics.summary`` of the result's grid alone.

Compensation (item 4): the whole process ``sim compensate --method anc-signal --signal-only``
over 120 s (LQR Q = diag(100, 1, 1, 1), LuGre, the identification experiment included, its
figures and files written) against a plain ``sim run`` of the same loop, side by side
(alternated, medians of 3), and once the same compensation on the reference engine.

    .venv/bin/python bench/kernel_regression_bench.py [--write] [--against REV]
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## Closed-loop kernel: issue 13 against main"
Q = (100.0, 1.0, 1.0, 1.0)
X0 = (0.0, 0.2325, 0.0, 0.0)
FRICTION = ("none", "classic", "lugre")
ROUNDS = 5
C_ROUNDS = 11  # the C driver's rounds: cheap, and the closest call (LuGre DOPRI5)
DIPC_TARGET_MS = 3.0

GENERATE = r"""
import sys
from pathlib import Path
from synth.generate import write_generated
from synth.specs import ControllerSpec
Q = {q!r}
diag = tuple(tuple(Q[i] if i == j else 0.0 for j in range(4)) for i in range(4))
write_generated(Path(sys.argv[1]), [ControllerSpec("sipc_lqr", "sipc", 1, diag, ((1.0,),))])
"""

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include "sipc_lqr_closed_loop.h"
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
static double now(void) { struct timespec t; clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
                          return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec; }
static double T[4000], Y[4000 * 5], U[4000], F[4000];
int main(int argc, char **argv) {
    const double y0[5] = {@X0@}, p[4] = {0.815, 0.21, 0.305, 9.81};
    /* Table 2 by the header's index macros (the new kernel has one more, Karnopp's dv) */
    double fp[8] = {0};
    fp[SIPC_LQR_CLOSED_LOOP_FP_FC] = 0.431; fp[SIPC_LQR_CLOSED_LOOP_FP_FS] = 0.844;
    fp[SIPC_LQR_CLOSED_LOOP_FP_VS] = 0.105; fp[SIPC_LQR_CLOSED_LOOP_FP_FV] = 3.0;
    fp[SIPC_LQR_CLOSED_LOOP_FP_SIGMA0] = 121.0; fp[SIPC_LQR_CLOSED_LOOP_FP_SIGMA1] = 70.0;
    const int model = atoi(argv[1]), method = atoi(argv[2]), repeats = atoi(argv[3]);
    double y_end[5], t_end, times[1001];
    int n_out;
    long counts[5];
    for (int r = 0; r < repeats; ++r) {
        const double t0 = now();
#ifdef SIPC_LQR_CLOSED_LOOP_N_DIMENSIONS /* issue 13's kernel: a model per contact */
        sipc_lqr_closed_loop_simulate(y0, p, &model, fp, NULL, 0, 0.0, NULL, 20.0, method, 1e-8,
                                      1e-10, 0.0, 1e6, 0.01, T, Y, U, F, NULL, 4000, &n_out,
                                      &t_end, y_end, counts);
#else
        sipc_lqr_closed_loop_simulate(y0, p, model, fp, NULL, 0.0, 20.0, method, 1e-8, 1e-10,
                                      0.0, 1e6, 0.01, T, Y, U, F, 4000, &n_out, &t_end, y_end,
                                      counts);
#endif
        times[r] = now() - t0;
    }
    for (int r = 0; r < repeats; ++r) printf("%.9g\n", times[r]);
    fprintf(stderr, "%ld %ld %.17g\n", counts[0], counts[2], y_end[0]);
    return 0;
}
"""

PYTHON_TIMING = r"""
import inspect, json, statistics, sys, time
from sim.compiled import run_compiled
folder, friction, method, repeats = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
x0 = {x0!r}
if list(inspect.signature(run_compiled).parameters)[1] == "friction":  # before issue 13
    def run():
        return run_compiled("sipc_lqr", friction, x0, 20.0, method=method, rtol=1e-8,
                            atol=1e-10, out_step=0.01, generated=folder)
else:
    def run():
        return run_compiled("sipc_lqr", x0, t_final=20.0, friction=friction, method=method,
                            rtol=1e-8, atol=1e-10, output_step=0.01, generated=folder)
run()
times = []
for _ in range(repeats):
    t0 = time.process_time(); run(); times.append(time.process_time() - t0)
print(json.dumps(statistics.median(times)))
"""


OVERHEAD = r"""
import inspect, json, statistics, sys, time
from sim.compiled import run_compiled
folder, variant, rounds = sys.argv[1], sys.argv[2], int(sys.argv[3])
x0 = {x0!r}
if list(inspect.signature(run_compiled).parameters)[1] == "friction":  # before issue 13
    def run():
        return run_compiled("sipc_lqr", "lugre", x0, 0.01, rtol=1e-8, atol=1e-10,
                            out_step=0.01, generated=folder)
else:
    from sim.compiled import load_kernel
    kernel = load_kernel("sipc_lqr", folder) if variant == "kernel" else "sipc_lqr"
    def run():
        return run_compiled(kernel, x0, t_final=0.01, friction="lugre", rtol=1e-8, atol=1e-10,
                            output_step=0.01, generated=folder)
run()
wall, cpu = [], []
for _ in range(rounds):
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(1000):
        run()
    wall.append((time.perf_counter() - t0) / 1000)
    cpu.append((time.process_time() - c0) / 1000)
print(json.dumps([statistics.median(cpu), statistics.median(wall)]))
"""


def export_tree(rev: str, where: Path) -> Path:
    """``rev``'s synth and sim (with pyproject) under ``where``."""
    where.mkdir(parents=True)
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "synth", "sim", "pyproject.toml"],
        check=True, capture_output=True,
    )  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(where)], input=archive.stdout, check=True)
    return where


def generate(tree: Path, out: Path) -> Path:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    code = GENERATE.format(q=Q)
    # cwd: the tree, since ``python -c`` puts the current folder before PYTHONPATH
    subprocess.run([sys.executable, "-c", code, str(out)], check=True, env=env, cwd=tree,
                   capture_output=True)  # fmt: skip
    return out


def wait_settled(folder: Path) -> None:
    """Until every file of ``folder`` has settled (:func:`sim.cbuild.settled`): sim's caches
    keep only settled files, so a folder written just now is checked in full on every call,
    and the timings would not be of the cached path a user's calls take."""
    from sim.cbuild import file_stamp, settled

    while not all(settled(file_stamp(p), time.time_ns()) for p in folder.iterdir()):
        time.sleep(0.1)


def build_driver(folder: Path, tmp: Path, tag: str) -> Path:
    from sim.compiled import CFLAGS

    flags = [f for f in CFLAGS if f not in ("-shared", "-fPIC")]
    src = tmp / f"driver_{tag}.c"
    src.write_text(DRIVER.replace("@X0@", ", ".join(map(repr, (*X0, 0.0)))))
    exe = tmp / f"driver_{tag}"
    cmd = ["cc", *flags, f"-I{folder}", "-o", str(exe), str(src),
           str(folder / "sipc_lqr_closed_loop.c"), "-lm"]  # fmt: skip
    subprocess.run(cmd, check=True)
    return exe


def c_time(exe: Path, model: int, method: int, repeats: int = 201) -> tuple[float, str]:
    out = subprocess.run([str(exe), str(model), str(method), str(repeats)], check=True,
                         capture_output=True, text=True)  # fmt: skip
    return statistics.median(float(v) for v in out.stdout.split()), out.stderr.strip()


def instructions(exe: Path, model: int, method: int) -> int | None:
    """Instructions of one run (callgrind, load-independent): 3 runs less 1, halved."""
    import re
    import shutil

    if shutil.which("valgrind") is None:
        return None
    counts = []
    for repeats in (1, 3):
        out = subprocess.run(
            ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", str(exe),
             str(model), str(method), str(repeats)],
            check=True, capture_output=True, text=True,
        )  # fmt: skip
        counts.append(int(re.search(r"Collected : (\d+)", out.stderr).group(1)))
    return (counts[1] - counts[0]) // 2


def python_time(tree: Path, folder: Path, friction: str, method: str, repeats: int = 101):
    env = {**os.environ, "PYTHONPATH": str(tree), "HJB_CACHE": str(folder.parent / "cache")}
    code = PYTHON_TIMING.format(x0=X0)
    out = subprocess.run(
        [sys.executable, "-c", code, str(folder), friction, method, str(repeats)],
        check=True, capture_output=True, text=True, env=env, cwd=tree,
    )  # fmt: skip
    return json.loads(out.stdout)


def overhead_figures(trees: dict, folders: dict, processes: int = 3) -> dict:
    """``{variant: (cpu, wall)}`` per call (s), medians over ``processes`` alternated
    processes of 7 rounds each: ``main`` by name, this tree by name and with a Kernel."""
    variants = {"main by name": ("main", "name"), "new by name": ("this tree", "name"),
                "new, loaded Kernel": ("this tree", "kernel")}  # fmt: skip
    got = {k: [] for k in variants}
    for _ in range(processes):
        for label, (tree, variant) in variants.items():
            env = {**os.environ, "PYTHONPATH": str(trees[tree]),
                   "HJB_CACHE": str(folders[tree].parent / "cache")}  # fmt: skip
            out = subprocess.run(
                [sys.executable, "-c", OVERHEAD.format(x0=X0), str(folders[tree]), variant, "7"],
                check=True, capture_output=True, text=True, env=env, cwd=trees[tree],
            )  # fmt: skip
            got[label].append(json.loads(out.stdout))
    return {k: tuple(statistics.median(v[i] for v in runs) for i in (0, 1))
            for k, runs in got.items()}  # fmt: skip


def routing_figures(tmp: Path, pairs: int = 41) -> dict:
    """``{plant: {"simulate": (cpu, wall), "run_compiled": (cpu, wall), "prepare": (cpu, wall),
    "summary": (cpu, wall)}}`` per call (s), medians of ``pairs`` alternated calls. The same
    run: ``simulate`` bounds the kernel's step by the output step (``h``), and both reach the
    same states."""
    from sim.compiled import run_compiled
    from sim.simulate import _metrics, prepare, simulate

    furuta = tmp / "furuta"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-m", "synth", "design", "--plant", "furuta", "--degree",
                    "1", "--out", str(furuta)], check=True, env=env, capture_output=True)  # fmt: skip
    wait_settled(furuta)
    arm = {"Fc": 0.003, "Fv": 1e-4}
    solver = dict(rtol=1e-8, atol=1e-10, output_step=0.01)
    runs = {
        "SIPC": (("lqr", "lugre", X0, 20.0), dict(engine="auto", **solver)),
        "Furuta": (("furuta_lqr", {"arm": "classic"}, (0.0, 0.2, 0.0, 0.0), 10.0),
                   dict(friction_params={"arm": arm}, generated=furuta, engine="auto", **solver)),
    }  # fmt: skip
    direct = {
        "SIPC": lambda: run_compiled("sipc_lqr", X0, t_final=20.0, friction="lugre", h=0.01,
                                     **solver),
        "Furuta": lambda: run_compiled("furuta_lqr", (0.0, 0.2, 0.0, 0.0), t_final=10.0,
                                       friction={"arm": ("classic", arm)}, generated=furuta,
                                       h=0.01, **solver),
    }  # fmt: skip
    out = {}
    for plant, (args, options) in runs.items():
        a, b = simulate(*args, **options), direct[plant]()
        assert a.config["solver"]["engine"] == "compiled", a.config["solver"]
        assert a.status == b.status and a.t_end == b.t_end  # the same run (b: + a fall row)
        assert np.abs(a.x - b.x[: a.t.size]).max() < 1e-12
        setup = prepare(*args, **options)
        fields = dict(t=a.t, x=a.x, u=a.u, status=a.status, fall_time=a.fall_time)
        calls = {
            "simulate": lambda args=args, options=options: simulate(*args, **options),
            "run_compiled": direct[plant],
            "prepare": lambda args=args, options=options: prepare(*args, **options),
            "summary": lambda fields=fields, setup=setup: _metrics(fields, setup),
        }  # fmt: skip
        times = {k: ([], []) for k in calls}
        for _ in range(pairs):
            for name, call in calls.items():
                t0, c0 = time.perf_counter(), time.process_time()
                call()
                times[name][0].append(time.process_time() - c0)
                times[name][1].append(time.perf_counter() - t0)
        out[plant] = {k: tuple(map(statistics.median, v)) for k, v in times.items()}
    return out


def dipc_figures(tmp: Path) -> dict:
    from sim.compiled import load_kernel, run_compiled
    from synth.generate import write_generated
    from synth.specs import ControllerSpec

    eye = lambda n: tuple(tuple(float(i == j) for j in range(n)) for i in range(n))  # noqa: E731
    folder = tmp / "dipc"
    spec = f"{ROOT / 'examples' / 'dipc.py'}:dipc_joints"
    write_generated(folder, [ControllerSpec("dipc_joints_lqr", spec, 1, eye(6), eye(1))])
    kernel = load_kernel("dipc_joints_lqr", folder)
    joints = ("exponential", {"Fc": 0.01, "Fs": 0.02, "vs": 0.05, "Fv": 0.0})
    friction = {"cart": ("classic", {"Fc": 0.5, "Fv": 0.0}), "joint1": joints, "joint2": joints}
    x0 = (0.0, 0.1, -0.05, 0.0, 0.0, 0.0)

    def run(rtol):
        return run_compiled(kernel, x0, t_final=20.0, friction=friction, rtol=rtol,
                            atol=rtol * 1e-2, output_step=0.01)  # fmt: skip

    tight, fast = run(1e-12), run(1e-8)
    times, cpu = [], []
    for _ in range(101):
        t0, c0 = time.perf_counter(), time.process_time()
        run(1e-8)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {
        "time": statistics.median(times),
        "cpu": statistics.median(cpu),
        "status": fast.status,
        "steps": fast.n_steps,
        "rhs": fast.n_rhs,
        "switches": fast.n_switches,
        "stuck_rows": int((fast.mode == 0).any(axis=1).sum()),
        "rows": int(fast.t.size),
        "error": float(np.abs(fast.x - tight.x).max()),
    }


COMMON = ["--controller", "lqr", "--q", "100,1,1,1", "--r", "1", "--t-final", "120"]


def process_time(args: list[str], out: Path) -> float:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "sim", *args, "--out", str(out)], check=True, env=env,
                   capture_output=True)  # fmt: skip
    return time.perf_counter() - t0


def compensation_figures(tmp: Path) -> dict:
    compensate = ["compensate", "--method", "anc-signal", "--signal-only", *COMMON]
    plain = ["run", "--friction", "lugre", *COMMON]
    process_time(plain, tmp / "warm")  # controller and kernels built once, outside the timing
    process_time(compensate, tmp / "warm_c")
    times = {"compensate": [], "run": []}
    for _ in range(3):
        times["compensate"].append(process_time(compensate, tmp / "c"))
        times["run"].append(process_time(plain, tmp / "r"))
    out = {k: statistics.median(v) for k, v in times.items()}
    out["reference"] = process_time([*compensate, "--engine", "reference"], tmp / "ref")
    return out


def main(write: bool, rev: str) -> None:
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        trees = {"main": export_tree(rev, tmp / "old"), "this tree": ROOT}
        folders = {k: generate(tree, tmp / f"gen_{i}") for i, (k, tree) in enumerate(trees.items())}
        for folder in folders.values():
            wait_settled(folder)
        drivers = {k: build_driver(f, tmp, str(i)) for i, (k, f) in enumerate(folders.items())}
        # the control: main's driver again (a copy of the same binary), timed in the same
        # rounds; main again / main is the noise floor of the C column's ratios
        again = tmp / "driver_0_again"
        shutil.copy2(drivers["main"], again)
        timed = {**drivers, "main again": again}
        rows = []
        for friction in FRICTION:
            model = {"none": 0, "classic": 1, "lugre": 3}[friction]  # the codes of both tables
            for m_code, method in ((1, "dopri5"), (2, "dop853")):
                c = {k: [] for k in timed}
                py = {k: [] for k in drivers}
                check = {}
                for r in range(C_ROUNDS):
                    # each round in the other order than the last (no kernel always first)
                    for k in list(timed) if r % 2 == 0 else list(timed)[::-1]:
                        t, check[k] = c_time(timed[k], model, m_code)
                        c[k].append(t)
                        if r < ROUNDS and k in drivers:
                            py[k].append(python_time(trees[k], folders[k], friction, method, 41))
                counts = {k: check[k].split()[:2] for k in drivers}  # steps, RHS of each
                sources = [(f / "sipc_lqr_closed_loop.c").read_text() for f in folders.values()]
                assert sources[0] != sources[1], "the two trees wrote the same kernel"
                ir = {k: instructions(exe, model, m_code) for k, exe in drivers.items()}
                paired = {
                    k: statistics.median(n / o for n, o in zip(c[k], c["main"], strict=True))
                    for k in ("this tree", "main again")
                }
                rows.append((friction, method, counts,
                             {k: statistics.median(v) for k, v in c.items()},
                             {k: statistics.median(v) for k, v in py.items()}, ir,
                             paired))  # fmt: skip
        overhead = overhead_figures(trees, folders)
        routing = routing_figures(tmp)
        dipc = dipc_figures(tmp)
        comp = compensation_figures(tmp)
    lines = [
        SECTION,
        "",
        "`bench/kernel_regression_bench.py`: the SIPC run of the section above (20 s, LQR",
        "Q = diag(100, 1, 1, 1), R = 1, theta0 = 0.2325, rtol 1e-8, atol 1e-10, 10 ms grid) in the",
        f"kernel `main` ({rev}) writes and in this tree's (issue 13: the fixed C in synth/kernel/,",
        "a model per contact), timed in one run, alternately, in CPU time (the process's clock:",
        "the wall times of a shared machine vary with its load): from C (a driver linked to each",
        f"kernel, {C_ROUNDS} rounds of 201 runs; the times are medians of the rounds, new / main",
        "the median of the rounds' ratios, each round timing the kernels back to back, in turn",
        "forwards and backwards; main again: the same binary as main, timed as a third kernel in",
        "the same rounds, so main again / main is the noise floor of the ratios) and from",
        f"Python (`run_compiled` by name in a process of each tree, {ROUNDS} rounds of 41 runs,",
        "medians). Steps and RHS of",
        "both kernels (main / new where they differ). Instructions: one run of the C driver under callgrind, which",
        "does not depend on the machine's load (the times do: 2 cores shared). Measured "
        f"{time.strftime('%Y-%m-%d %H:%M')}, load average {load:.2f} at the start (2 cores).",
        "",
        "| friction | method | steps | RHS | C main (ms CPU) | C new (ms CPU) | new / main "
        "| main again / main "
        "| Python main (ms CPU) | Python new (ms CPU) | new / main | instructions main "
        "| new / main |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for friction, method, counts, c, py, ir, paired in rows:
        # "main / new" where the kernels took different steps (the stick-slip rule of
        # 04560cf re-decides a located breakaway on the state the step reached)
        steps, rhs = (
            v[0] if v[0] == v[1] else f"{v[0]} / {v[1]}"
            for v in zip(counts["main"], counts["this tree"], strict=True)
        )
        ir_cells = f"{ir['main']} | {ir['this tree'] / ir['main']:.3f}" if ir["main"] else "– | –"
        lines.append(
            f"| {friction} | {method.upper()} | {steps} | {rhs} | {c['main'] * 1e3:.3g} | "
            f"{c['this tree'] * 1e3:.3g} | {paired['this tree']:.2f} | "
            f"{paired['main again']:.2f} | "
            f"{py['main'] * 1e3:.3g} | {py['this tree'] * 1e3:.3g} | "
            f"{py['this tree'] / py['main']:.2f} | {ir_cells} |"
        )
    old = overhead["main by name"]
    lines += [
        "",
        "Call overhead: `run_compiled` on a t_final = 0.01 s run (LuGre, the SIPC LQR above), "
        "per call, medians of 7 rounds of 1000 calls in each of 3 alternated processes:",
        "",
        "| call | CPU (µs) | wall (µs) | CPU / main by name |",
        "|---|---|---|---|",
    ]
    for label, (cpu, wall) in overhead.items():
        lines.append(f"| {label} | {cpu * 1e6:.1f} | {wall * 1e6:.1f} | {cpu / old[0]:.2f} |")
    lines += [
        "",
        'Routing: `sim.simulate.simulate(..., engine="auto")` against a direct `run_compiled` '
        "of the same run (rtol 1e-8, atol 1e-10, 10 ms grid), medians of 41 alternated calls; "
        "routing = simulate - run_compiled, of which `prepare` (load and check the artefacts, "
        "build the setup) and `sim.metrics.summary` (the result's metrics) measured alone, the "
        "rest being the result's assembly:",
        "",
        "| run | simulate CPU (ms) | run_compiled CPU (ms) | routing (µs CPU) | prepare (µs CPU) "
        "| summary (µs CPU) | rest (µs CPU) | simulate wall (ms) | run_compiled wall (ms) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    labels = {"SIPC": "SIPC, LQR, LuGre, 20 s", "Furuta": "Furuta, LQR, arm Coulomb, 10 s"}
    for plant, t in routing.items():
        (s_cpu, s_wall), (d_cpu, d_wall) = t["simulate"], t["run_compiled"]
        p_cpu, m_cpu = t["prepare"][0], t["summary"][0]
        extra = s_cpu - d_cpu
        lines.append(
            f"| {labels[plant]} | {s_cpu * 1e3:.3g} | {d_cpu * 1e3:.3g} | {extra * 1e6:.0f} | "
            f"{p_cpu * 1e6:.0f} | {m_cpu * 1e6:.0f} | {(extra - p_cpu - m_cpu) * 1e6:.0f} | "
            f"{s_wall * 1e3:.3g} | {d_wall * 1e3:.3g} |"
        )
    verdict = "meets" if dipc["cpu"] * 1e3 < DIPC_TARGET_MS else "misses"
    lines += [
        "",
        "DIPC with friction at all three joints (`examples/dipc.py:dipc_joints`, LQR Q = I,",
        "R = 1, theta1 = 0.1, phi = -0.05; cart Coulomb, both joints Stribeck, the example's",
        "parameters), 20 s at rtol 1e-8, atol 1e-10, 10 ms grid: "
        f"{dipc['cpu'] * 1e3:.3g} ms CPU per run from Python ({dipc['time'] * 1e3:.3g} ms wall; "
        f"{verdict} the < {DIPC_TARGET_MS:g} ms "
        f"target), status {dipc['status']}, {dipc['steps']} steps, {dipc['rhs']} RHS, "
        f"{dipc['switches']} stick-slip switches, {dipc['stuck_rows']} of {dipc['rows']} rows "
        f"with a stuck contact; max state error against rtol 1e-12: {dipc['error']:.2g}.",
        "",
        "Compensation in the kernel: `sim compensate --method anc-signal --signal-only` over",
        "120 s (LQR Q = diag(100, 1, 1, 1), LuGre; the identification experiment, the run, its",
        "four figures and files) takes "
        f"{comp['compensate']:.3g} s as a whole process against {comp['run']:.3g} s for `sim run`",
        f"of the same loop: {comp['compensate'] / comp['run']:.2f}x (target <= 3x; medians of 3,",
        "alternated). The same compensation on the reference engine (`--engine reference`): "
        f"{comp['reference']:.3g} s, {comp['reference'] / comp['compensate']:.0f}x the compiled.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if write:
        sys.path.insert(0, str(ROOT / "bench"))
        from closed_loop_bench import write_section

        write_section(SECTION, text)


if __name__ == "__main__":
    args = sys.argv[1:]
    against = args[args.index("--against") + 1] if "--against" in args else "main"
    main("--write" in args, against)
