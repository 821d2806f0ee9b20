"""``sim compensate`` (registered by :mod:`sim.cli`).

    sim compensate --method anc-signal --controller lqr --friction lugre \
        [--x0 0,0.3488,0,0] --t-final 120 --out DIR [--count 4 --gamma 50 --signal-only]
        [--parameter-error 0.2] [--dob-bandwidth 100] [--measure STATE --input INPUT]
        [all options of sim run]

``--measure`` and ``--input`` name the compensator's measured state and the input its force
acts on, by the plant's names (default: the first contact's velocity, its position for the
ANC methods, and the first input; the SIPC's ``Xdot`` / ``X`` and ``F``).

(The paper's comparison table, ``sim compensate-report``, is :mod:`hjb_paper.cli`'s.) As
``sim run``: without ``--x0`` the run starts from the manifest's ``initial_state``, without
``--q``/``--r`` it takes the folder's generated controller. (The SIPC's generated ``Q = I,
R = 1`` loop falls under LuGre; the paper's compensation runs pass ``--q 100,1,1,1 --r 1``,
:data:`hjb_paper.defaults.COMPENSATION_Q`, where LQR and NOC3 keep a LuGre limit cycle.)
Outputs are built in a temporary folder (file) beside the destination and renamed into place.
Only the standard library is imported at module level; bad input is one line and exit code 2
(:func:`sim.cli.main`).
"""

from __future__ import annotations

from sim.args import UsageError, friction_option, integer, number
from sim.compensators import METHODS
from sim.defaults import MAX_FREQUENCIES

__all__ = ["add_commands", "run_command"]


def add_commands(commands, run_parser) -> None:
    """Add ``compensate`` (all options of ``run``)."""
    comp = commands.add_parser(
        "compensate",
        parents=[run_parser],
        conflict_handler="resolve",
        help="simulate one loop with a friction compensator and write figures 11-15",
    )
    comp.add_argument("--method", required=True, help=", ".join(METHODS))
    comp.add_argument("--count", default="4", help="number of ANC frequencies (4)")
    comp.add_argument("--gamma", help="ANC adaptation gain Gamma > 0 (anc-signal 50, anc-force 5)")
    comp.add_argument(
        "--signal-only",
        action="store_true",
        help="anc-signal: form and report the modified position, do not feed it to the controller",
    )
    comp.add_argument(
        "--parameter-error", default="0", help="relative error of the believed friction (0)"
    )
    comp.add_argument("--dob-bandwidth", default="100", help="DOB bandwidth in rad/s (100)")
    comp.add_argument("--transient", help="start of the amplitude window in s (t_final / 2)")
    comp.add_argument(
        "--measure",
        metavar="STATE",
        help="the state the compensator measures (the first contact's velocity; its position "
        "for anc-signal and anc-force)",
    )
    comp.add_argument(
        "--input", metavar="INPUT", help="the input the compensator's force acts on (the first)"
    )


def run_command(args, options) -> int:
    """Run ``sim compensate``; ``options`` is :func:`sim.cli._options`."""
    return _compensate(args, options)


def _compensate(args, options) -> int:
    from pathlib import Path

    from sim.atomic import check_folder

    out = Path(args.out)
    check_folder(out)  # before computing: a folder hjb-synth did not write is refused
    if args.method not in METHODS:
        raise UsageError(f"--method: unknown method {args.method!r} (known: {', '.join(METHODS)})")
    count = integer(args.count, "--count", minimum=1, maximum=MAX_FREQUENCIES)
    gamma = None if args.gamma is None else number(args.gamma, "--gamma", positive=True)
    opts = options(args)
    extra = {"error": number(args.parameter_error, "--parameter-error")}
    extra["bandwidth"] = number(args.dob_bandwidth, "--dob-bandwidth", positive=True)
    if args.transient is not None:
        extra["transient"] = number(args.transient, "--transient")
    from sim.compensators.experiment import compensate

    x0, t_final = opts.pop("x0", None), opts.pop("t_final")
    run = compensate(
        args.method,
        args.controller,
        friction_option(args.friction),
        x0,
        t_final,
        count=count,
        gamma=gamma,
        feed_controller=not args.signal_only,
        measure=args.measure,
        input=args.input,
        **extra,
        **opts,
    )
    from sim.compensators.output import reported_state, write_run

    write_run(out, run)
    name, unit = reported_state(run)
    unit = f" {unit}" if unit else ""
    line = (
        f"sim: {run.result.status}; physical amplitude of {name} {run.physical_amplitude:.3g}{unit}"
    )
    if run.signal_amplitude is not None:
        line += f", signal amplitude {run.signal_amplitude:.3g}{unit}"
    print(f"{line}; wrote {out}")
    return 0
