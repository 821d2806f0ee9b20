"""The paper's commands, added to ``sim`` as a plugin: ``sim weight-sweep``, ``sim figures``,
``sim report`` and ``sim compensate-report``.

    sim weight-sweep [--out docs/weight_sweep.json] [--q I,diag(100,1,1,1)] [--r 1,0.1]
                     [--t-final 240] [--workers N]
    sim figures      [--scenario FILE.toml ...] [--out docs/figures]
    sim report       [--results docs/figures/results.json] [--sweep docs/weight_sweep.json]
                     [--out docs/report.md] [--no-verify]
    sim compensate-report --out docs/compensation.md [--q 100,1,1,1 --r 1 --t-final 120]

The generic simulator imports nothing of this package: the package registers this module
under the entry point group ``sim.commands`` (pyproject.toml), and ``sim`` adds the commands
of every module registered there (:func:`sim.cli.find_plugins`). Without an installed entry point
(a source checkout on ``PYTHONPATH``), ``python -m hjb_paper COMMAND ...`` is the same
command line (:func:`main`). A plugin module has :data:`COMMANDS`, :func:`add_commands` and
:func:`run_command`; imports stay lazy so ``sim --help`` is instant. Bad input: one line, exit
code 2 (:func:`sim.cli.main`), nothing written. Progress is shown on stderr only when it is a
terminal.
"""

from __future__ import annotations

from pathlib import Path

from hjb_paper.defaults import COMPENSATION_Q, COMPENSATION_R, PAPER_X0_TEXT
from sim.args import MAX_WORKERS, UsageError, integer, names, number, numbers, workers

__all__ = ["COMMANDS", "add_commands", "main", "run_command"]

COMMANDS = ("weight-sweep", "figures", "report", "compensate-report")
DEFAULT_Q = ",".join(f"{v:g}" for v in COMPENSATION_Q)  # "100,1,1,1"
DEFAULT_R = f"{COMPENSATION_R:g}"


def add_commands(commands) -> None:
    """Add the subcommands to ``sim``'s subparsers."""
    sweep = commands.add_parser(
        "weight-sweep", help="sweep the weights Q, R: settles / falls / limit cycle"
    )
    sweep.add_argument("--out", default="docs/weight_sweep.json", help="(docs/weight_sweep.json)")
    sweep.add_argument("--q", help="comma-separated Q labels of the grid (all)")
    sweep.add_argument("--r", help="comma-separated R values (the grid's)")
    sweep.add_argument("--t-final", help="run length in s (240)")
    sweep.add_argument("--workers", help="parallel processes (CPU count)")
    figures = commands.add_parser("figures", help="run the paper scenarios and draw their PNGs")
    figures.add_argument(
        "--scenario", action="append", default=[], metavar="FILE.toml",
        help="scenario file or shipped name; repeatable (all of hjb_paper/scenarios)",
    )  # fmt: skip
    figures.add_argument("--out", default="docs/figures", help="output folder (docs/figures)")
    report = commands.add_parser("report", help="write docs/report.md (figures, sweep, claims)")
    report.add_argument("--results", default="docs/figures/results.json")
    report.add_argument("--sweep", default="docs/weight_sweep.json", help="('' for none)")
    report.add_argument("--out", default="docs/report.md")
    report.add_argument("--no-verify", action="store_true", help="skip the eq. (19) residuals")
    report.add_argument(
        "--roa", action="append", default=[], metavar="DIR", help="include a 'sim roa' folder"
    )
    report.add_argument(
        "--compensation", metavar="FILE", help="include a 'sim compensate-report' file"
    )
    report.add_argument(
        "--compensation-run", metavar="DIR", help="include the figures of a 'sim compensate' run"
    )
    rep = commands.add_parser(
        "compensate-report", help="write the section-4/5 comparison table (markdown)"
    )
    rep.add_argument("--out", required=True, metavar="FILE", help="markdown file (replaced)")
    rep.add_argument("--q", default=DEFAULT_Q, help=f"diagonal of Q ({DEFAULT_Q})")
    rep.add_argument("--r", default=DEFAULT_R, help=f"R ({DEFAULT_R})")
    rep.add_argument("--t-final", default="120", help="end time in s (120)")
    rep.add_argument("--x0", default=PAPER_X0_TEXT, help=f"initial state ({PAPER_X0_TEXT})")
    rep.add_argument("--controllers", default="lqr,noc3", help="controllers (lqr,noc3)")
    rep.add_argument("--jobs", default="0", help="worker processes (0: one per run, max 8)")


def _weight_sweep(args) -> int:
    from hjb_paper import weight_sweep as ws

    out = Path(args.out)
    if out.is_dir():
        raise UsageError(f"--out: {out} is a folder")
    q_grid = ws.Q_GRID
    if args.q:
        labels = [s.strip() for s in _split_labels(args.q)]
        bad = [s for s in labels if s not in ws.Q_GRID]
        if bad:
            raise UsageError(
                f"--q: unknown label(s) {', '.join(bad)} (known: {', '.join(ws.Q_GRID)})"
            )
        q_grid = {k: ws.Q_GRID[k] for k in labels}
    r_grid = ws.R_GRID if args.r is None else tuple(numbers(args.r, "--r", positive=True))
    t_final = ws.T_FINAL
    if args.t_final is not None:
        t_final = number(args.t_final, "--t-final", positive=True)
    n_workers = workers(args.workers)
    points = ws.default_points(q_grid, r_grid)
    from sim.progress import Progress

    bar = Progress(len(points), "weight-sweep")

    def report(done, total, what):
        bar.total = total  # synthesis steps included: known once the sweep starts
        bar.update(done - bar.done, what)

    try:
        runs = ws.run_sweep(points, t_final=t_final, workers=n_workers, progress=report)
    finally:
        bar.close()
    from sim.provenance import versions

    meta = {
        "t_final": t_final,
        "q_grid": {k: list(v) for k, v in q_grid.items()},
        "r_grid": list(r_grid),
        "versions": versions(),
    }
    ws.write_sweep(out, runs, meta)
    premise = ws.premise_weights(runs)
    print(f"sim: {len(runs)} runs; premise weights: {premise}; wrote {out}")
    return 0


def _split_labels(text: str) -> list[str]:
    """Split ``I,diag(100,1,1,1)`` on the commas outside parentheses."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += (ch == "(") - (ch == ")")
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    return [*out, cur]


def _figures(args) -> int:
    from hjb_paper.figures import write_figures
    from hjb_paper.scenarios import check_figure_names, load_scenario, load_scenarios
    from sim.atomic import check_folder

    out = Path(args.out)
    check_folder(out)  # before computing: a folder hjb-synth did not write is refused
    scenarios = [load_scenario(s) for s in args.scenario] if args.scenario else load_scenarios()
    check_figure_names(scenarios, "the scenarios given")
    total = sum(len(s.runs()) + len(s.figures) for s in scenarios)
    from sim.progress import Progress

    progress = Progress(total, "figures")
    try:
        written = write_figures(scenarios, out, progress=progress)
    finally:
        progress.close()
    print(f"sim: {len(scenarios)} scenarios; wrote {len(written)} files to {out}")
    return 0


def _report(args) -> int:
    from hjb_paper.report import write_report

    out = Path(args.out)
    if out.is_dir():
        raise UsageError(f"--out: {out} is a folder")
    try:
        path = write_report(
            out,
            args.results,
            args.sweep or None,
            verify=not args.no_verify,
            roa_dirs=args.roa,
            compensation=args.compensation,
            compensation_run=args.compensation_run,
        )
    except RuntimeError as exc:  # the 'synth verify' subprocess failed: the user's setup
        raise UsageError(str(exc)) from None
    print(f"sim: wrote {path}")
    return 0


def _compensation_report(args) -> int:
    q = numbers(args.q, "--q", 4)
    r = number(args.r, "--r", positive=True)
    t_final = number(args.t_final, "--t-final", positive=True)
    x0 = numbers(args.x0, "--x0", 4)
    jobs = integer(args.jobs, "--jobs", minimum=0, maximum=MAX_WORKERS)
    controllers = tuple(names(args.controllers, "--controllers"))
    out = Path(args.out)
    if out.is_dir():
        raise UsageError(f"--out: {out} is a folder")
    from hjb_paper.compensation_report import write_report

    write_report(out, controllers=controllers, q=q, r=r, t_final=t_final, x0=x0, jobs=jobs)
    print(f"sim: wrote {out}")
    return 0


def run_command(args) -> int:
    """Run ``args.command`` (one of :data:`COMMANDS`)."""
    handler = {
        "weight-sweep": _weight_sweep,
        "figures": _figures,
        "report": _report,
        "compensate-report": _compensation_report,
    }
    return handler[args.command](args)


def main(argv: list[str] | None = None) -> int:
    """``sim`` with this module's commands, whether or not its entry point is installed
    (``python -m hjb_paper figures ...`` is ``sim figures ...``)."""
    import sys

    from sim.cli import main as sim_main

    return sim_main(sys.argv[1:] if argv is None else argv, plugins=[sys.modules[__name__]])
