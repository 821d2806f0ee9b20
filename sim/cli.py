"""The ``sim`` command: closed-loop simulation of the generated controllers with friction.

    sim run --controller noc3 --friction lugre --x0 0,0.3488,0,0 --t-final 30 --out DIR
            [--q 1,1,1,1 --r 1] [--sample-time 0.001 [--delay]]
            [--parameter-scale M1=1.2 --parameter-scale M2=1.1] [--disturbance pulse:4:6:1]
            [--saturation 20] [--friction-param Fc=0.5 ...] [--smoothing-width 1e-3]
    sim run --generated DIR --controller furuta_noc3 --friction arm=lugre,pendulum=classic
            --friction-param arm.Fc=0.003 --friction-param pendulum.Fv=1e-5 --x0 0,0.1,0,0 ...

Any plant ``synth`` wrote: ``--x0`` takes its n states, ``--friction CONTACT=MODEL`` and
``--friction-param CONTACT.NAME=VALUE`` name its contacts (for a plant with one contact
``CONTACT=`` and ``CONTACT.`` may be left out), ``--param`` / ``--parameter-scale NAME=VALUE``
its parameters (the SIPC's cart mass ``--parameter-scale M1=1.2``). Options of the SIPC's that
were removed (:data:`RENAMED_OPTIONS`) get one line naming what to write instead.

writes into ``DIR``: ``trajectory.csv``, ``trajectory.npz``, ``metrics.json``,
``trajectory.png`` and ``config.json`` (the resolved configuration with versions and artefact
digests). Everything is written into a temporary folder beside ``DIR`` and renamed into place,
so ``DIR`` is never half-written. Nothing heavy is imported at module level, so ``--help`` is
instant. Bad input gives one line ``sim: error: ...`` on stderr, exit code 2, nothing written.
"""

from __future__ import annotations

import argparse
import sys

from sim.args import Parser as _Parser
from sim.args import (
    UsageError,
    friction_option,
    friction_params_option,
    join_negative_values,
    number,
    numbers,
)
from synth._version import __version__

__all__ = ["PLUGIN_GROUP", "RENAMED_OPTIONS", "UsageError", "find_plugins", "main"]

#: Entry point group of the packages that add ``sim`` subcommands (the paper's, hjb_paper).
PLUGIN_GROUP = "sim.commands"
#: Options that were removed (they named the SIPC's bodies and states, not the plant's), and
#: what to write instead: given one, ``sim`` says so in one line (exit 2). Never read as the
#: new ones.
RENAMED_OPTIONS = {
    "--cart-mass-scale": "--parameter-scale M1=VALUE",
    "--pendulum-mass-scale": "--parameter-scale M2=VALUE",
    "--theta-range": "--range theta=LOW,HIGH",
    "--thetadot-range": "--range thetadot=LOW,HIGH",
}


def _assignments(items: list[str], option: str, positive: bool = False) -> dict:
    """``{name: number}`` of ``NAME=VALUE`` items of ``option``."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"{option}: expected NAME=VALUE, got {item!r}")
        out[name.strip()] = number(value, f"{option} {name.strip()}", positive=positive)
    return out


def find_plugins(extra=()) -> list:
    """Modules adding ``sim`` subcommands: ``extra`` and those installed packages register
    under the entry point group :data:`PLUGIN_GROUP`, each with ``COMMANDS``,
    ``add_commands(subparsers)`` and ``run_command(args)``. An entry point whose package is
    gone (a stale install) is skipped."""
    from importlib.metadata import entry_points

    found = list(extra)
    for point in entry_points(group=PLUGIN_GROUP):
        try:
            module = point.load()
        except ModuleNotFoundError:
            continue
        if module not in found:
            found.append(module)
    return found


def _parser(extra=()) -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sim",
        description="Closed-loop simulation of generated controllers on their plants with "
        "friction.",
    )
    parser.add_argument("--version", action="version", version=f"sim (hjb-synth) {__version__}")
    commands = parser.add_subparsers(dest="command", parser_class=_Parser)
    run = commands.add_parser("run", help="simulate one closed loop and write its outputs")
    run.add_argument("--controller", default="noc3", help="lqr, noc3, noc5, eq19, ... (noc3)")
    run.add_argument(
        "--friction",
        action="append",
        help="none, classic, exponential, lugre, dahl, karnopp (lugre), or per contact "
        "CONTACT=MODEL[,CONTACT=MODEL...], repeatable (contacts not named: none)",
    )
    run.add_argument(
        "--x0",
        help="initial state, the plant's n states (default: its initial_state)",
    )
    run.add_argument("--t-final", default="30", help="end time in s (30)")
    run.add_argument("--q", help="diagonal of Q, n numbers (generated set: 1,1,1,1)")
    run.add_argument("--r", help="diagonal of R, m numbers (generated set: 1)")
    run.add_argument("--sample-time", help="zero-order hold period in s (continuous if absent)")
    run.add_argument("--delay", action="store_true", help="one-sample computation delay")
    run.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="true plant parameter by name (default: the design's); repeatable",
    )
    run.add_argument(
        "--parameter-scale",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="true / design value of a plant parameter (M1=1.2); repeatable",
    )
    run.add_argument("--disturbance", help="pulse:START:END:AMPLITUDE, '+' joins several")
    run.add_argument("--disturbance-input", help="input the disturbance adds to (the first)")
    run.add_argument("--saturation", help="actuator limit, one for all inputs or one each")
    run.add_argument(
        "--friction-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="[CONTACT.]NAME=VALUE: override a friction parameter (Fc, Fs, vs, Fv, sigma0, "
        "sigma1, dv) at a contact (CONTACT. may be left out for a plant with one); repeatable",
    )
    run.add_argument("--smoothing-width", help="replace sign(v) by tanh(v/width) (m/s)")
    run.add_argument(
        "--design",
        default="frictionless",
        help="design model: frictionless or viscous (frictionless)",
    )
    run.add_argument("--rtol", help="solver relative tolerance, 1e-14..1e-2 (1e-8)")
    run.add_argument("--atol", help="solver absolute tolerance, 1e-16..1e-2 (1e-10)")
    run.add_argument("--output-step", default="0.001", help="output grid step in s (0.001)")
    run.add_argument(
        "--engine",
        default="auto",
        help="compiled (C kernel), reference (scipy; c or casadi choose its backend), or auto: "
        "compiled when it can run the configuration and its kernel builds (auto)",
    )
    run.add_argument("--generated", metavar="DIR", help="generated artefacts (generated/)")
    run.add_argument("--out", required=True, metavar="DIR", help="output folder (replaced)")
    for plugin in extra:
        plugin.add_commands(commands)
    from sim.sweep_cli import add_commands as add_batch_commands

    add_batch_commands(commands)  # sim roa; sim sweep CONFIG (Monte Carlo)
    from sim.compensators.cli import add_commands

    add_commands(commands, run)
    return parser


def _options(args) -> dict:
    scales = _assignments(args.parameter_scale, "--parameter-scale", positive=True)
    opts = {
        "t_final": number(args.t_final, "--t-final", positive=True),
        "delay": args.delay,
        "parameters": _assignments(args.param, "--param"),
        "parameter_scales": scales,
        "disturbance": args.disturbance,
        "disturbance_input": args.disturbance_input,
        "friction_params": friction_params_option(args.friction_param),
        "design": args.design,
        "output_step": number(args.output_step, "--output-step", positive=True),
        "engine": args.engine,
        "generated": args.generated,
    }
    if args.x0 is not None:
        opts["x0"] = numbers(args.x0, "--x0")
    if args.q is not None:
        opts["q"] = numbers(args.q, "--q")
    if args.r is not None:
        r = numbers(args.r, "--r", positive=True)
        opts["r"] = r[0] if len(r) == 1 else r
    if args.saturation is not None:
        limits = numbers(args.saturation, "--saturation", positive=True)
        opts["saturation"] = limits[0] if len(limits) == 1 else limits
    for key in ("sample_time", "smoothing_width", "rtol", "atol"):
        text = getattr(args, key)
        if text is not None:
            opts[key] = number(text, "--" + key.replace("_", "-"), positive=True)
    return opts


def _cmd_run(args) -> int:
    from pathlib import Path

    from sim.atomic import check_folder
    from sim.simulate import prepare, run

    out = Path(args.out)
    check_folder(out)  # before computing: a folder hjb-synth did not write is refused
    result = run(prepare(args.controller, friction_option(args.friction), **_options(args)))
    from sim.output import write_outputs

    write_outputs(out, result)
    line = f"sim: {result.status}"
    if result.fall_time is not None:
        line += f" (fell at t = {result.fall_time:.4g} s)"
    print(f"{line}; wrote {out}")
    return 0


#: Bad input raised below the command line, by module (the module is in ``sys.modules``
#: whenever one of its exceptions exists, so nothing is imported to test for them).
_BAD_INPUT = (
    ("sim.artifacts", "ArtifactError"),  # missing or inconsistent generated files
    ("sim.compiled", "CompiledError"),  # no kernel, no C compiler, compilation failed
)  # ScenarioError (a malformed scenario file) is a ValueError


def _is_bad_input(exc: BaseException) -> bool:
    """Is ``exc`` the user's input (one line, exit 2) rather than a defect (a traceback)?"""
    if isinstance(exc, UsageError | ValueError | OSError):
        return True
    for module, name in _BAD_INPUT:
        cls = getattr(sys.modules.get(module), name, None)
        if cls is not None and isinstance(exc, cls):
            return True
    return False


def _refuse_renamed(argv: list[str]) -> None:
    """One :class:`UsageError` naming the replacement of the first removed option in ``argv``
    (:data:`RENAMED_OPTIONS`; ``--flag VALUE`` or ``--flag=VALUE``)."""
    for arg in argv:
        if arg == "--":
            return
        flag = arg.partition("=")[0]
        if flag in RENAMED_OPTIONS:
            raise UsageError(f"{flag} was removed: write {RENAMED_OPTIONS[flag]}")


def _dispatch(args, extra=()) -> int:
    if args.command is None:
        raise UsageError("no command given (try 'sim run --help')")
    from sim import sweep_cli

    if args.command in sweep_cli.COMMANDS:
        return sweep_cli.run_command(args)
    for plugin in extra:
        if args.command in plugin.COMMANDS:
            return plugin.run_command(args)
    if args.command == "compensate":
        from sim.compensators.cli import run_command

        return run_command(args, _options)
    return _cmd_run(args)


def main(argv: list[str] | None = None, plugins=None) -> int:
    """Run the ``sim`` command on ``argv``; return the exit code (2 for bad input).

    ``plugins``: modules adding subcommands (:func:`find_plugins`), besides the installed ones.

    Bad input (:class:`UsageError`, ``ValueError``, ``OSError``, missing artefacts, a failing
    C compiler, a malformed scenario) is one line ``sim: error: ...`` on stderr, never a
    traceback; the commands write their outputs atomically, so nothing is half-written.
    Ctrl-C (SIGINT) is one line ``sim: interrupted`` and exit code 130 (a sweep keeps the
    rows it appended: the same command resumes it).
    """
    argv = join_negative_values(sys.argv[1:] if argv is None else list(argv))
    try:
        _refuse_renamed(argv)
        extra = find_plugins(plugins or ())
        return _dispatch(_parser(extra).parse_args(argv), extra)
    except KeyboardInterrupt:
        print("sim: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if not _is_bad_input(exc):
            raise
        message = " ".join(str(exc).split()) or type(exc).__name__
    print(f"sim: error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
