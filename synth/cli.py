"""The ``synth`` command: synthesise controllers and write them to a folder of generated files.

    synth design --plant SPEC --degree 3 --q 1,1 --r 1 --out DIR [--param NAME=VALUE]
    synth sipc --degree 3 --q 1,1,1,1 --r 1 --out DIR [--name NAME] [--plant sipc_viscous]
    synth generate [--out generated]          # the default set (``make synth``)
    synth --config FILE.toml                  # one controller described as data
    synth show generated/sipc_noc3            # the law stored in a coefficients file
    synth verify [--plant SPEC] ...           # checks (synth.verify)

``SPEC`` is a built-in plant name (``synth.plants.BUILTIN``), ``path/to/file.py:function`` or
``package.module:function``, the function returning a ``synth.Plant`` (:func:`synth.specs.load_plant`).

Nothing heavy is imported at module level, so ``synth --help`` is instant. Bad input gives one
line ``synth: error: ...`` on stderr, exit code 2, and nothing written.

Configuration file (TOML, data only; every key optional except ``out``)::

    plant = "sipc"            # a built-in plant, "plants/mine.py:pendulum" (relative to this
                              # file's folder) or "package.module:function"
    degree = 3
    q = [1, 1, 1, 1]          # diagonal, or a full matrix as a list of rows
    r = 1                     # number, diagonal or matrix
    method = "albrekht"       # or "paper-eq19"
    name = "sipc_noc3"
    out = "build/controllers" # relative to the configuration file's folder
    [parameters]              # overrides of the plant's defaults
    M2 = 0.25
"""

from __future__ import annotations

import argparse
import sys

from synth._version import __version__

__all__ = ["main"]

#: Design models of ``synth sipc --plant`` (NOTES.md: frictionless, or with the viscous term).
SIPC_PLANTS = ("sipc", "sipc_viscous")

CONFIG_KEYS = ("plant", "degree", "q", "r", "method", "name", "out", "parameters")


class UsageError(Exception):
    """Bad input: reported as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def _numbers(text: str, option: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{option}: expected comma-separated numbers, got {text!r}") from None


def _default_name(plant: str, degree: int) -> str:
    return f"{plant}_lqr" if degree == 1 else f"{plant}_noc{degree}"


def _controller_spec(plant, degree, q, r, parameters, method, name):
    """The checked-to-be-sized spec; ``q``, ``r`` None: identity. Default name: the plant's own
    name (``Plant.name``) and the degree, ``furuta_noc3``."""
    from synth.specs import ControllerSpec, load_plant, weight_matrix

    model = load_plant(plant)
    q = [1.0] * model.n if q is None else q
    r = [1.0] * model.m if r is None else r
    return ControllerSpec(
        name=name or _default_name(model.name, degree),
        plant=plant,
        degree=degree,
        Q=weight_matrix(q, model.n, "Q"),
        R=weight_matrix(r, model.m, "R"),
        parameters=tuple(sorted(parameters.items())),
        method=method,
    )


def _with_dynamics(spec) -> list:
    """``[spec, its plant's dynamics]``: a designed controller's folder holds the plant it was
    designed on (``PLANT_dynamics``, with its contact forces), so that ``sim`` can run it."""
    from synth.specs import DynamicsSpec, load_plant

    return [spec, DynamicsSpec(f"{load_plant(spec.plant).name}_dynamics", spec.plant)]


def _write(out, specs) -> int:
    from synth.generate import write_generated

    files = write_generated(out, specs)
    print(f"synth: wrote {len(files)} files to {out}")
    _print_validity(files)
    return 0


def _print_validity(files: dict) -> None:
    """Each written controller's validity line (stdout) and warning (stderr)."""
    import json

    from synth.validity import describe

    for fname, data in files.items():
        if fname.endswith(".coefficients.json"):
            document = json.loads(data)
            validity = document.get("validity")
            if validity:
                name = fname[: -len(".coefficients.json")]
                print(f"synth: {name}: {describe(validity, document['state_names'])}")
                if validity.get("warning"):
                    print(f"synth: warning: {name}: {validity['warning']}", file=sys.stderr)


def _cmd_design(args) -> int:
    """``synth design`` and its shortcut ``synth sipc``: one controller into ``--out``."""
    from synth.specs import parameter_assignments

    spec = _controller_spec(
        args.plant,
        args.degree,
        None if args.q is None else _numbers(args.q, "--q"),
        None if args.r is None else _numbers(args.r, "--r"),
        parameter_assignments(args.param),
        args.method,
        args.name,
    )
    return _write(args.out, _with_dynamics(spec))


def _cmd_generate(args) -> int:
    from synth.specs import DEFAULT_SPECS

    return _write(args.out, DEFAULT_SPECS)


def _cmd_config(path: str) -> int:
    import tomllib
    from pathlib import Path

    from synth.datafile import toml_load

    try:
        with open(path, "rb") as fh:
            data = toml_load(fh, path)
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{path} is not valid TOML: {exc}") from None
    unknown = sorted(set(data) - set(CONFIG_KEYS))
    if unknown:
        raise UsageError(
            f"{path}: unknown key(s) {', '.join(unknown)} (allowed: {', '.join(CONFIG_KEYS)})"
        )
    if "out" not in data or not isinstance(data["out"], str):
        raise UsageError(f"{path}: 'out' (a folder, as a string) is required")
    plant = data.get("plant", "sipc")
    degree = data.get("degree", 3)
    method = data.get("method", "albrekht")
    name = data.get("name")
    parameters = data.get("parameters", {})
    for key, kind in (("plant", str), ("degree", int), ("method", str), ("name", str)):
        value = data.get(key)
        if value is not None and (not isinstance(value, kind) or isinstance(value, bool)):
            raise UsageError(f"{path}: '{key}' must be a {kind.__name__}, got {value!r}")
    if not isinstance(parameters, dict):
        raise UsageError(f"{path}: 'parameters' must be a table of NAME = number")
    from synth.specs import rebase_plant_spec

    plant = rebase_plant_spec(plant, Path(path).parent)
    spec = _controller_spec(plant, degree, data.get("q"), data.get("r"), parameters, method, name)
    out = Path(path).parent / data["out"]
    return _write(out, _with_dynamics(spec))


def _cmd_show(args) -> int:
    from pathlib import Path

    from synth.datafile import NestingError, json_loads

    path = Path(args.path)
    if not path.name.endswith(".json"):
        path = path.with_name(path.name + ".coefficients.json")
    try:
        document = json_loads(path.read_text(), str(path))
        from synth.generate import _law_lines

        lines = _law_lines(document)
        header = (
            f"{document['name']}: plant {document['plant']}, degree {document['degree']}, "
            f"method {document['method']}, x = [{', '.join(document['state_names'])}]"
        )
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror}") from None
    except NestingError:
        raise
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise UsageError(f"{path} is not a coefficients file ({exc})") from None
    print(header)
    print("\n".join(lines))
    validity = document.get("validity")
    if isinstance(validity, dict):
        from synth.validity import describe

        try:
            print(describe(validity, document["state_names"]))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise UsageError(f"{path}: malformed validity field ({exc})") from None
        if validity.get("warning"):
            print(f"synth: warning: {validity['warning']}", file=sys.stderr)
    from synth.generate import stale_plant_files

    for line in stale_plant_files(path.parent):
        print(f"synth: note: {line}", file=sys.stderr)
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="synth",
        description="Nonlinear optimal controllers (Al'brekht HJB series) as C and CasADi code.",
    )
    parser.add_argument("--version", action="version", version=f"synth (hjb-synth) {__version__}")
    parser.add_argument(
        "--config", metavar="FILE.toml", help="synthesise the controller described in FILE"
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    design = commands.add_parser("design", help="synthesise a controller for any plant")
    design.add_argument(
        "--plant",
        required=True,
        metavar="SPEC",
        help="a built-in plant name, path/to/file.py:function or package.module:function "
        "(the function returns a synth.Plant)",
    )
    _design_options(design, q_help="diagonal of Q, n numbers (all 1)", q_default=None)
    design.add_argument("--name", help="file and C function name (PLANT_lqr / PLANT_nocD)")
    design.add_argument("--out", required=True, metavar="DIR", help="output folder (replaced)")
    design.set_defaults(run=_cmd_design)

    sipc = commands.add_parser("sipc", help="synthesise an inverted-pendulum controller")
    sipc.add_argument(
        "--plant",
        default="sipc",
        choices=SIPC_PLANTS,
        help="design model: sipc (frictionless, eq. (1)) or sipc_viscous (cart force "
        "u - Fv*Xdot, Fv = 3) (sipc)",
    )
    _design_options(sipc, q_help="diagonal of Q, 4 numbers (1,1,1,1)", q_default="1,1,1,1")
    sipc.add_argument("--name", help="file and C function name (sipc_lqr / sipc_nocD)")
    sipc.add_argument("--out", required=True, metavar="DIR", help="output folder (replaced)")
    sipc.set_defaults(run=_cmd_design)

    generate = commands.add_parser("generate", help="write the default set (make synth)")
    generate.add_argument("--out", default="generated", metavar="DIR", help="(generated)")
    generate.set_defaults(run=_cmd_generate)

    show = commands.add_parser("show", help="print the law stored in DIR/NAME.coefficients.json")
    show.add_argument("path", metavar="DIR/NAME")
    show.set_defaults(run=_cmd_show)

    # listed for --help only: main() hands `verify ...` to synth.verify.main before parsing
    commands.add_parser(
        "verify", help="HJB residual orders and IPOPT reference, any plant (synth verify -h)"
    )
    return parser


def _design_options(parser, q_help: str, q_default) -> None:
    """Options shared by ``synth design`` and ``synth sipc``."""
    parser.add_argument("--degree", type=int, default=3, help="feedback degree, 1..12 (3)")
    parser.add_argument("--q", default=q_default, help=q_help)
    r_help = "diagonal of R, m numbers (all 1)" if q_default is None else "R (1)"
    parser.add_argument("--r", default=None if q_default is None else "1", help=r_help)
    parser.add_argument("--method", default="albrekht", help="albrekht (default) or paper-eq19")
    add_param_option(parser)


def add_param_option(parser) -> None:
    """``--param NAME=VALUE`` (repeatable), read by :func:`synth.specs.parameter_assignments`;
    shared by ``synth design``, ``synth sipc`` and ``synth verify``."""
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a plant parameter (its default); repeatable",
    )


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def join_negative_values(argv: list[str]) -> list[str]:
    """``--q -1,2`` → ``--q=-1,2``: argparse would take ``-1,2`` for an option."""
    out: list[str] = []
    for arg in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and _looks_negative(arg):
            out[-1] = f"{out[-1]}={arg}"
        else:
            out.append(arg)
    return out


def _looks_negative(arg: str) -> bool:
    return len(arg) > 1 and arg[0] == "-" and (arg[1].isdigit() or arg[1] == ".")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (0, or 2 for bad input)."""
    argv = join_negative_values(sys.argv[1:] if argv is None else list(argv))
    try:
        if argv and argv[0] == "verify":  # its own parser: argparse.REMAINDER drops options
            from synth.verify import main as verify_main

            return int(verify_main(argv[1:]) or 0)
        args = _parser().parse_args(argv)
        if args.config is not None:
            if args.command is not None:
                raise UsageError("--config takes no command")
            return _cmd_config(args.config)
        if args.command is None:
            raise UsageError("no command given (try 'synth --help')")
        return args.run(args)
    except UsageError as exc:
        message = str(exc)
    except (ValueError, OSError) as exc:  # SynthesisError, SpecError, PlantError, OutputError
        message = str(exc) or type(exc).__name__
    print(f"synth: error: {_one_line(message)}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
