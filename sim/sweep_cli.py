"""``sim sweep CONFIG`` (Monte Carlo, :mod:`sim.sweep`) and ``sim roa`` (:mod:`sim.roa`).

    sim sweep sweep.toml --out DIR [--workers N | --scheduler tcp://HOST:PORT]
    sim sweep sweep.toml --replay INDEX [--out DIR]
    sim sweep RESULTS_DIR --replay INDEX        # the config recorded in RESULTS_DIR/sweep.json
    sim roa --controller lqr,noc3,noc5 --friction lugre [--q 100,1,1,1 --r 1] --out DIR

The weight sweep of the paper's figures is ``sim weight-sweep`` (:mod:`sim.reproduction_cli`).
Bad input is one line and exit code 2 (:func:`sim.cli.main`), with nothing overwritten. Heavy
modules are imported only when a command runs.
"""

from __future__ import annotations

import math
import sys

from sim._args import UsageError, integer, integers, names, number, numbers, workers

__all__ = ["COMMANDS", "add_commands", "run_command"]

COMMANDS = ("sweep", "roa")


def add_commands(commands) -> None:
    """Add ``sim sweep CONFIG`` and ``sim roa`` to ``sim``'s subparsers."""
    sweep = commands.add_parser("sweep", help="Monte Carlo sweep described by a TOML config")
    sweep.add_argument(
        "config", help="TOML Monte Carlo config (sim.sweep), or with --replay a results folder"
    )
    sweep.add_argument("--out", metavar="DIR", help="results folder (needed unless --replay)")
    sweep.add_argument("--workers", help="parallel processes (CPU count)")
    sweep.add_argument("--scheduler", help="dask.distributed scheduler, tcp://HOST:PORT")
    sweep.add_argument("--connect-timeout", default="5", help="seconds to reach it (5)")
    sweep.add_argument("--replay", metavar="INDEX", help="run one index again, print its row")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    roa = commands.add_parser("roa", help="region of attraction over (theta0, thetadot0)")
    roa.add_argument("--controller", default="lqr,noc3,noc5", help="comma-separated (all three)")
    roa.add_argument("--friction", default="lugre", help="none, classic, exponential, lugre")
    roa.add_argument("--q", help="diagonal of Q, 4 numbers (1,1,1,1)")
    roa.add_argument("--r", help="R (1)")
    roa.add_argument("--theta-range", default="-1.2,1.2", help="theta0 grid, rad (-1.2,1.2)")
    roa.add_argument("--thetadot-range", default="-3,3", help="thetadot0 grid, rad/s (-3,3)")
    roa.add_argument("--grid", default="41,41", help="points in theta0, thetadot0 (41,41)")
    roa.add_argument("--t-final", default="40", help="run length in s (40)")
    roa.add_argument("--workers", help="parallel processes (CPU count)")
    roa.add_argument("--out", required=True, metavar="DIR", help="output folder")


def _sweep(args) -> int:
    import json
    import time
    from pathlib import Path

    from sim.sweep import load_config, load_results, replay, run_sweep

    source = Path(args.config)
    if args.replay is not None:
        index = integer(args.replay, "--replay", minimum=0)
        row, _ = replay(source, index)  # a results folder or a config file
        out = {"row": row}
        folder = Path(args.out) if args.out else source if source.is_dir() else None
        if folder is not None and (folder / "results.csv").is_file():
            recorded = [r for r in load_results(folder) if r["index"] == index]
            if recorded:
                out["matches_recorded"] = all(
                    _same(row[k], v) for k, v in recorded[0].items() if k != "q"
                )
        print(json.dumps(out, indent=1))
        return 0
    if source.is_dir():
        raise UsageError(f"{source} is a folder: a results folder is taken only with --replay")
    if not args.out:
        raise UsageError("sim sweep CONFIG needs --out DIR (the results folder)")
    n_workers = workers(args.workers)
    timeout = number(args.connect_timeout, "--connect-timeout", positive=True)
    sweep = load_config(args.config)
    start = time.perf_counter()
    rows = run_sweep(
        sweep,
        args.out,
        workers=n_workers,
        scheduler=args.scheduler,
        connect_timeout=timeout,
        progress=False if args.no_progress else None,
    )
    seconds = time.perf_counter() - start
    counts: dict = {}
    for row in rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    outcome = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    print(f"sim: sweep: {len(rows)} runs ({outcome}) in {seconds:.1f} s; wrote {args.out}")
    return 0


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, int | float) and isinstance(b, int | float) and not isinstance(a, bool):
        return float(a) == float(b)
    return a == b


def _roa(args) -> int:
    from sim.atomic import check_folder
    from sim.roa import estimate, write_outputs

    check_folder(args.out)  # before computing: a folder hjb-synth did not write is refused
    controllers = names(args.controller, "--controller")
    n_theta, n_thetadot = integers(args.grid, "--grid", 2, minimum=2)
    q = None if args.q is None else numbers(args.q, "--q", 4)
    r = None if args.r is None else number(args.r, "--r", positive=True)
    theta_range = tuple(numbers(args.theta_range, "--theta-range", 2))
    thetadot_range = tuple(numbers(args.thetadot_range, "--thetadot-range", 2))
    t_final = number(args.t_final, "--t-final", positive=True)
    n_workers = workers(args.workers)
    result = estimate(
        controllers,
        args.friction,
        q=q,
        r=r,
        theta_range=theta_range,
        thetadot_range=thetadot_range,
        n_theta=n_theta,
        n_thetadot=n_thetadot,
        t_final=t_final,
        workers=n_workers,
    )
    write_outputs(result, args.out)
    parts = [
        f"{c.controller} theta_max {c.theta_max:.4f} rad, {c.fraction:.0%} of grid"
        for c in result.controllers.values()
    ]
    summary = f"sim: roa ({result.friction}): {'; '.join(parts)}"
    print(f"{summary}; {result.seconds:.1f} s; wrote {args.out}")
    return 0


def run_command(args) -> int:
    """Run ``sim sweep CONFIG`` or ``sim roa`` (one of :data:`COMMANDS`)."""
    if args.command == "roa":
        return _roa(args)
    return _sweep(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use: sim sweep CONFIG ... or sim roa ...")
