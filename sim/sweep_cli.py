"""``sim sweep CONFIG`` (Monte Carlo, :mod:`sim.sweep`) and ``sim roa`` (:mod:`sim.roa`).

    sim sweep sweep.toml --out DIR [--workers N | --scheduler tcp://HOST:PORT]
    sim sweep sweep.toml --replay INDEX [--out DIR]
    sim sweep RESULTS_DIR --replay INDEX        # the config recorded in RESULTS_DIR/sweep.json
    sim roa --controller lqr,noc3,noc5 --friction lugre [--q 100,1,1,1 --r 1] --out DIR
            [--friction CONTACT=MODEL,... --friction-param CONTACT.NAME=VALUE ...]
            [--axes theta,thetadot] [--range theta=-1.2,1.2 ...] [--grid 41,41]

``sim roa`` varies the plant's states by name: by default (:func:`default_axes`) the state its
failure predicate bounds (the SIPC's and the Furuta's pendulum angle) and that state's rate,
over a range by unit (:data:`RANGES`: angles and angular rates; give others with ``--range``).

The weight sweep of the paper's figures is ``sim weight-sweep`` (:mod:`hjb_paper.cli`).
Bad input is one line and exit code 2 (:func:`sim.cli.main`), with nothing overwritten. Heavy
modules are imported only when a command runs.
"""

from __future__ import annotations

import math
import sys

from sim.args import UsageError, integer, integers, names, number, numbers, workers
from sim.defaults import ROA_RANGES

__all__ = ["COMMANDS", "RANGES", "add_commands", "default_axes", "run_command"]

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
    sweep.add_argument("--generated", metavar="DIR", help="generated artefacts (generated/)")
    roa = commands.add_parser("roa", help="region of attraction over one or two states")
    roa.add_argument("--controller", default="lqr,noc3,noc5", help="comma-separated (all three)")
    roa.add_argument(
        "--friction",
        action="append",
        help="MODEL at every contact (none, classic, exponential, karnopp, lugre, dahl), or "
        "CONTACT=MODEL[,CONTACT=MODEL...], repeatable, as sim run takes it (lugre)",
    )
    roa.add_argument(
        "--friction-param",
        action="append",
        default=[],
        metavar="[CONTACT.]NAME=VALUE",
        help="a friction parameter (Fc, Fs, vs, Fv, sigma0, sigma1), as sim run takes it",
    )
    roa.add_argument("--q", help="diagonal of Q, one number per state (all 1)")
    roa.add_argument("--r", help="R (1)")
    roa.add_argument(
        "--axes",
        help="one or two states to vary, by the plant's names (the state its failure "
        "predicate bounds and its rate: the SIPC's theta,thetadot)",
    )
    roa.add_argument(
        "--range", action="append", default=[], metavar="STATE=LOW,HIGH",
        help="grid range of an axis; repeatable (default by unit: rad -1.2,1.2, rad/s -3,3)",
    )  # fmt: skip
    roa.add_argument("--grid", help="points per axis (41 each)")
    roa.add_argument("--scan-end", default="1.5", help="end of the first axis' scan (1.5)")
    roa.add_argument("--t-final", default="40", help="run length in s (40)")
    roa.add_argument("--workers", help="parallel processes (CPU count)")
    roa.add_argument("--generated", metavar="DIR", help="generated artefacts (generated/)")
    roa.add_argument("--out", required=True, metavar="DIR", help="output folder")


def _sweep(args) -> int:
    import json
    import time
    from pathlib import Path

    from sim.sweep import load_config, load_results, replay, run_sweep

    source = Path(args.config)
    if args.replay is not None:
        index = integer(args.replay, "--replay", minimum=0)
        row, _ = replay(source, index, args.generated)  # a results folder or a config file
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
    sweep = load_config(args.config, args.generated)
    start = time.perf_counter()
    rows = run_sweep(
        sweep,
        args.out,
        workers=n_workers,
        scheduler=args.scheduler,
        connect_timeout=timeout,
        progress=False if args.no_progress else None,
        generated=args.generated,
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


#: Default grid range of an axis by the unit of its state (:data:`sim.defaults.ROA_RANGES`).
RANGES = ROA_RANGES


def default_axes(plant) -> list[str]:
    """The axes of ``sim roa`` when ``--axes`` is not given: :func:`sim.roa.default_axes`
    (``plant``: :class:`sim.sweep.PlantNames`).

    Raises
    ------
    UsageError
        No failure predicate naming a state (then ``--axes`` must name them).
    """
    from sim.roa import default_axes as by_manifest

    try:
        return list(by_manifest(plant))
    except ValueError as exc:
        raise UsageError(f"--{exc}") from None


def _ranges(args, axes: list[str], plant) -> list[tuple[float, float]]:
    given = {}
    for text in args.range:
        name, sep, values = text.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"--range: expected STATE=LOW,HIGH, got {text!r}")
        given[name.strip()] = tuple(numbers(values, f"--range {name.strip()}", 2))
    stray = sorted(set(given) - set(axes))
    if stray:
        raise UsageError(f"--range: {', '.join(stray)} is not an axis (--axes {','.join(axes)})")
    units = dict(zip(plant.states, plant.units or ("",) * len(plant.states), strict=True))
    missing = [a for a in axes if a not in given and units[a] not in RANGES]
    if missing:
        raise UsageError(f"--range: give {missing[0]}=LOW,HIGH (no default range for it)")
    return [given.get(a, RANGES.get(units[a])) for a in axes]


def _roa(args) -> int:
    from sim.atomic import check_folder
    from sim.roa import estimate, write_outputs

    check_folder(args.out)  # before computing: a folder hjb-synth did not write is refused
    controllers = names(args.controller, "--controller")
    from sim.args import friction_option, friction_params_option
    from sim.roa import check_axes
    from sim.sweep import plant_names

    names_of_plant = plant_names(args.generated)
    if args.axes is None:
        axes = default_axes(names_of_plant)
    else:
        axes = names(args.axes, "--axes")
    check_axes(names_of_plant, axes)  # before the ranges, by the axes' units
    friction = friction_option(args.friction)  # estimate checks it before any synthesis
    friction_params = friction_params_option(args.friction_param)
    counts = [41] * len(axes)
    if args.grid is not None:
        counts = integers(args.grid, "--grid", len(axes), minimum=2)
    q = None if args.q is None else numbers(args.q, "--q")
    r = None if args.r is None else number(args.r, "--r", positive=True)
    ranges = _ranges(args, axes, names_of_plant)
    t_final = number(args.t_final, "--t-final", positive=True)
    scan_end = number(args.scan_end, "--scan-end", positive=True)
    n_workers = workers(args.workers)
    result = estimate(
        controllers,
        friction,
        friction_params=friction_params,
        q=q,
        r=r,
        axes=axes,
        ranges=ranges,
        counts=counts,
        t_final=t_final,
        scan_end=scan_end,
        workers=n_workers,
        generated=args.generated,
    )
    write_outputs(result, args.out)
    first, unit = result.axes[0], result.units[0]
    parts = [
        f"{c.controller} {first}_max {c.edge:.4f} {unit}, {c.fraction:.0%} of grid"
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
