"""How close do another machine's last bits bring sim's drawn vertices to a quantisation
boundary, and how likely is a flip per figure? (sim.plotting's docstring, docs/benchmarks.md,
"The same bytes on any CPU".)

    python bench/plot_flip_bench.py [--t-final 120] [--figures]

Runs the main job's compensation run (docs/compensation_run: ANC signal reading, NOC3, LuGre,
Q = diag(100,1,1,1), R = 1, 10 ms output; ``--t-final`` s) and, with ``--figures``, ``sim
figures``, each in a subprocess under this machine's default paths and under another
machine's (:func:`tests.test_generated_on_any_cpu.other_machine`: an older OpenBLAS kernel,
glibc's non-FMA libm, numpy's baseline SIMD), recording the cells of every drawn line and
scatter (``sim.plotting._cells``, :func:`sim.plotting.pixel_path`'s step: the device
coordinates before quantisation) and every call of :func:`sim.plotting.view_limits`. Per
figure it prints

- the largest difference of a drawn coordinate between the two (pixels), and of an
  autoscaled limit (in units of its rounding quantum);
- the closest a differing coordinate comes to a cell boundary of :data:`PIXEL_QUANTUM`;
- the expected number of flips: the sum of ``|d| / quantum`` over the kept vertices' x and y
  and over the limits (the probability that a grid offset uniformly distributed against the
  data puts a boundary between the two values), beside the same sum over all vertices
  (without the column reduction); and the flips that happened.
"""

from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
COMPENSATION = ["compensate", "--method", "anc-signal", "--signal-only", "--controller", "noc3",
                "--friction", "lugre", "--q", "100,1,1,1", "--r", "1", "--output-step",
                "0.01"]  # fmt: skip


def record(out: Path, argv: list[str]) -> None:
    """Run ``sim argv`` in this process with sim.plotting's quantisation steps recorded."""
    import sim.plotting as plotting
    from sim.cli import main

    calls = []
    cells, limits = plotting._cells, plotting.view_limits

    def recorded_cells(x, y, reduce):  # each line once per drawing, scatter points too
        calls.append(("path", np.array(x, float), np.array(y, float), reduce))
        return cells(x, y, reduce)

    def view_limits(lo, hi, log=False, keep=()):
        calls.append(("limits", lo, hi, log, plotting.LIMIT_DIGITS))
        return limits(lo, hi, log, keep)

    cls = plotting._figure_class()
    savefig = cls.savefig

    def saved(self, fname, *args, **kwargs):
        savefig(self, fname, *args, **kwargs)  # the drawing, and so the vertices, are here
        width, height = self.get_size_inches() * kwargs["dpi"]
        drawn = sum(c[0] == "figure" for c in calls) + 1
        name = Path(fname).name if isinstance(fname, str | Path) else f"figure {drawn}"
        calls.append(("figure", name, width, height))

    draw = cls.draw

    def drawn(self, renderer):  # savefig draws twice (the first without output)
        calls.append(("draw",))
        return draw(self, renderer)

    plotting._cells, plotting.view_limits = recorded_cells, view_limits
    cls.savefig, cls.draw = saved, drawn
    code = main(argv)
    assert code == 0, code
    out.write_bytes(pickle.dumps(calls))


def _by_figure(calls):
    """``{(figure name, width, height): [calls]}``: the calls up to the end of each savefig
    belong to it, its vertices those of its last draw."""
    out, pending = {}, []
    for call in calls:
        if call[0] == "figure":
            out[call[1:]] = pending
            pending = []
        elif call[0] == "draw":
            pending = [c for c in pending if c[0] != "path"]
        else:
            pending.append(call)
    return out


def _limit_quantum(lo, hi, log, digits):
    if log:
        lo, hi = np.log10(lo), np.log10(hi)
    return 10.0 ** (np.floor(np.log10(abs(hi - lo))) - digits + 1), (lo, hi)


def compare(a_calls, b_calls) -> list[dict]:
    """One row per figure (module docstring)."""
    from sim.plotting import PIXEL_QUANTUM, column_extremes

    q = PIXEL_QUANTUM

    a_fig, b_fig = _by_figure(a_calls), _by_figure(b_calls)
    assert list(a_fig) == list(b_fig)
    rows = []
    for name, width, height in a_fig:
        row = dict(figure=name, vertices=0, kept=0, max_px=0.0, closest=np.inf,
                   expected=0.0, expected_all=0.0, flips=0, limits=0, max_limit=0.0,
                   expected_limits=0.0, limit_flips=0)  # fmt: skip
        for ca, cb in zip(a_fig[name, width, height], b_fig[name, width, height], strict=True):
            if ca[0] == "limits":
                quantum, (alo, ahi) = _limit_quantum(*ca[1:])
                _, (blo, bhi) = _limit_quantum(*cb[1:])
                for u, v in ((alo, blo), (ahi, bhi)):
                    if not (np.isfinite(u) and np.isfinite(v)):
                        continue
                    d = abs(u - v) / quantum
                    row["limits"] += 1
                    row["max_limit"] = max(row["max_limit"], d)
                    row["expected_limits"] += min(d, 1.0)
                    row["limit_flips"] += np.floor(u / quantum) != np.floor(v / quantum)
                continue
            _, xa, ya, reduce = ca
            _, xb, yb, _ = cb
            xqa = (np.floor(xa / q) + 0.5) * q
            yqa = (np.floor(ya / q) + 0.5) * q
            keep = column_extremes(xqa, yqa) if reduce else np.ones(xa.size, bool)
            # a vertex off the canvas moves no pixel unless a neighbour is on it (Agg clips
            # segments to the canvas before it simplifies and rasterises them)
            inside = (xa >= 0) & (xa <= width) & (ya >= 0) & (ya <= height)
            near = inside.copy()
            near[1:] |= inside[:-1]
            near[:-1] |= inside[1:]
            keep &= near
            row["vertices"] += xa.size
            row["kept"] += int(keep.sum())
            for u, v in ((xa, xb), (ya, yb)):
                ok = np.isfinite(u) & np.isfinite(v)
                d = np.abs(u - v)[ok]
                frac = (u[ok] / q) % 1.0
                dist = np.minimum(frac, 1.0 - frac) * q
                kept = keep[ok]
                moved = (d > 0) & kept
                row["max_px"] = max(row["max_px"], float(d[kept].max(initial=0.0)))
                if moved.any():
                    row["closest"] = min(row["closest"], float(dist[moved].min()))
                row["expected"] += float(np.minimum(d[kept] / q, 1.0).sum())
                row["expected_all"] += float(np.minimum(d / q, 1.0).sum())
                flipped = np.floor(u[ok] / q) != np.floor(v[ok] / q)
                row["flips"] += int((flipped & kept).sum())
        rows.append(row)
    return rows


def run(argv: list[str], env: dict, out: Path):
    cmd = [sys.executable, __file__, "--record", str(out), "--", *argv]
    proc = subprocess.run(cmd, env={**os.environ, **env, "PYTHONPATH": str(ROOT)},
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return pickle.loads(out.read_bytes())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=120.0)
    parser.add_argument("--figures", action="store_true", help="also `sim figures`")
    parser.add_argument("--record", help=argparse.SUPPRESS)
    parser.add_argument("rest", nargs="*", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.record:
        record(Path(args.record), args.rest)
        return
    sys.path.insert(0, str(ROOT))
    from tests.test_generated_on_any_cpu import other_machine

    other = other_machine()
    print(f"other machine: {other}")
    with tempfile.TemporaryDirectory() as tmp:
        commands = {"compensation": [*COMPENSATION, "--t-final", f"{args.t_final:g}"]}
        if args.figures:
            commands["figures"] = ["figures"]
        for label, argv in commands.items():
            recorded = [
                run([*argv, "--out", f"{tmp}/{label}{i}"], env, Path(tmp) / f"{label}{i}.pkl")
                for i, env in enumerate(({}, other))
            ]
            print(f"\n{label}: {' '.join(argv)}")
            print("| figure | vertices | kept | max d (px) | closest to a boundary (px) "
                  "| expected flips: kept / all vertices | flips | limits | max d (limit "
                  "quanta) | expected limit flips | limit flips |")  # fmt: skip
            print("|---" * 11 + "|")
            for r in compare(*recorded):
                print(f"| {r['figure']} | {r['vertices']} | {r['kept']} | {r['max_px']:.2g} "
                      f"| {r['closest']:.2g} | {r['expected']:.2g} / {r['expected_all']:.2g} "
                      f"| {r['flips']} | {r['limits']} | {r['max_limit']:.2g} "
                      f"| {r['expected_limits']:.2g} | {r['limit_flips']} |")  # fmt: skip


if __name__ == "__main__":
    main()
