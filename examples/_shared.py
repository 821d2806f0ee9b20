"""What ``examples/furuta.py`` and ``examples/dipc.py`` share: the design step, their command
line, and a region of attraction over two initial states by simple runs through the public API
(each start of a grid over two states, the others at rest, is one :func:`sim.simulate` run; a
start is stabilised when the run ends ``ok`` with the named states within ``tolerance`` of 0).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def region_of_attraction(run, n: int, axes: dict, settled: tuple, tolerance: float):
    """``(values_a, values_b, stabilised)``: ``axes`` is ``{state index: (low, high)}`` (two
    entries), ``run(x0)`` a :class:`sim.simulate.SimulationResult`, ``settled`` the names of
    the states that must end within ``tolerance`` of 0."""
    (ia, (a0, a1)), (ib, (b0, b1)) = axes.items()
    values = {ia: np.linspace(a0, a1, n), ib: np.linspace(b0, b1, n)}
    stabilised = np.zeros((n, n), dtype=bool)
    for i, a in enumerate(values[ia]):
        for j, b in enumerate(values[ib]):
            x0 = [0.0] * run.n_states
            x0[ia], x0[ib] = float(a), float(b)
            r = run(tuple(x0))
            final = max(abs(r.state(s)[-1]) for s in settled)
            stabilised[i, j] = r.status == "ok" and final < tolerance
    return values[ia], values[ib], stabilised


def figure(path: Path, a, b, stabilised, labels: tuple[str, str], title: str) -> None:
    """Stabilised starts green, the others red crosses (drawn by :func:`sim.plotting.figure`:
    the same bytes on any CPU)."""
    from sim.plotting import figure as drawn_figure

    with drawn_figure(path, dpi=100, figsize=(5, 4), layout="constrained") as fig:
        ax = fig.subplots()
        A, B = np.meshgrid(a, b, indexing="ij")
        ax.scatter(A[stabilised], B[stabilised], c="tab:green", s=18, label="stabilised")
        ax.scatter(A[~stabilised], B[~stabilised], c="tab:red", marker="x", s=18, label="not")
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=8)


def design(out: Path, plant: str, degree: int) -> Path:
    """``synth design --plant PLANT --degree D --out OUT/design``; the folder."""
    from synth.cli import main as synth_main

    folder = out / "design"
    argv = ["design", "--plant", plant, "--degree", str(degree), "--out", str(folder)]
    if synth_main(argv) != 0:
        raise SystemExit("synth design failed")
    return folder


def arguments(argv, doc: str, out: str, grid: int):
    """``(args, grid, t_final)`` of an example's command line (``--smoke``: 3 x 3, 2 s)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--out", default=out)
    parser.add_argument("--degree", type=int, default=3)
    parser.add_argument("--grid", type=int, default=grid, help="ROA grid points per axis")
    parser.add_argument("--t-final", type=float, default=10.0)
    parser.add_argument("--smoke", action="store_true", help="a small, fast run (the tests)")
    args = parser.parse_args(argv)
    grid, t_final = (3, 2.0) if args.smoke else (args.grid, args.t_final)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    return args, grid, t_final
