"""Write a set of specifications into a folder such as ``generated/``: atomically, reproducibly.

For a :class:`~synth.specs.ControllerSpec` called ``NAME``:

- ``NAME.c``, ``NAME.h``: ``void NAME(const double *x, double *u)`` (:mod:`synth.emit.c`);
- ``NAME.casadi``: CasADi Function ``NAME(x) -> u``; ``NAME_value.casadi``: ``(x) -> V``;
- ``NAME.coefficients.json``: the series as data (see :func:`coefficients_document`);
- ``NAME_closed_loop.c``, ``NAME_closed_loop.h``, for every plant the kernel accepts (forces
  affine in the dynamics, at most 8 contacts, a failure predicate of relations): the closed-loop
  simulation kernel (plant, friction per contact, controller, integrators; the fixed C of
  ``synth/kernel/`` amalgamated with the plant part, :mod:`synth.emit.closed_loop`).

For a :class:`~synth.specs.DynamicsSpec` called ``NAME``: ``NAME.c``, ``NAME.h`` and
``NAME.casadi`` with ``(x, u, p) -> xdot``. Every folder also gets ``README.md`` (the laws as
readable polynomials, the conventions), the marker :data:`synth.files.MARKER` (hjb-synth wrote
this folder, and which files) and ``manifest.json`` (the specifications, the facts of
each plant they name (``plants``: spec -> :meth:`synth.Plant.facts`), the versions and the
sha256 of every other file).

The whole folder is built in a sibling temporary directory and swapped into place
(:func:`synth.files.replace_folder`), so a reader never sees a half-written set, and only over a
folder hjb-synth wrote; no file holds a timestamp or a path, so the same inputs and versions
give the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np

from synth import polynomials as poly
from synth.emit.base import float_literal, versions, wrap_polynomial
from synth.files import MARKER as FOLDER_MARKER
from synth.files import (
    FolderError,
    check_folder,
    contact_dynamics_name,
    marker_bytes,
    replace_folder,
)
from synth.specs import MAX_DEGREE, ControllerSpec, DynamicsSpec, check, load_plant
from synth.validity import describe as describe_validity

__all__ = [
    "OutputError",
    "synthesize_spec",
    "coefficients_document",
    "build_files",
    "write_generated",
    "stale_plant_files",
    "MANIFEST",
]

MANIFEST = "manifest.json"


class OutputError(ValueError):
    """The output folder cannot be (re)placed (a file, or a folder hjb-synth did not write), or
    the specifications give clashing file names."""


#: The command a generated folder's marker names.
COMMAND = "synth"


def synthesize_spec(spec: ControllerSpec, precision: str | None = None):
    """The :class:`~synth.controller.Controller` of a checked specification. What is written
    uses ``precision="exact"`` (correctly rounded coefficients, the same bytes on any CPU)
    where :func:`synth.exact.exact_feasible`, else ``"double"`` (recorded in the file), and
    carries its validity radius whatever the plant's size (the file records it; the CLI
    prints its warning, so the :class:`~synth.errors.ValidityWarning` is not raised here)."""
    from synth import synthesize
    from synth.errors import ValidityWarning
    from synth.exact import exact_feasible

    plant = load_plant(spec.plant)
    if precision is None:
        precision = "exact" if exact_feasible(plant.n, spec.degree) else "double"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ValidityWarning)
        return synthesize(
            plant,
            np.array(spec.Q, dtype=float),
            np.array(spec.R, dtype=float),
            spec.degree,
            parameters=dict(spec.parameters) or None,
            method=spec.method,
            precision=precision,
            validity=True,
        )


def _json(data) -> bytes:
    """Sorted keys, two-space indent, each innermost list of numbers on one line."""
    text = json.dumps(data, indent=2, sort_keys=True, allow_nan=False)
    text = re.sub(
        r"\[\n\s*([^\[\]{}]*?)\n\s*\]",
        lambda m: "[" + re.sub(r",\n\s*", ", ", m.group(1)) + "]",
        text,
    )
    return (text + "\n").encode()


def _matrix(M) -> list:
    return [[float(v) for v in row] for row in np.atleast_2d(np.asarray(M, dtype=float))]


def coefficients_document(controller, name: str) -> dict:
    """The controller as JSON data.

    ``feedback[input]`` and ``value`` map ``"e_1,...,e_n"`` (the exponent of each state, in
    ``state_names`` order) to the coefficient; zero coefficients are omitted. Floats are
    written as Python ``repr``, which reads back to the same double. ``precision`` says how
    the coefficients were found (``"exact"``: each the correctly rounded double of the exact
    solution) and ``error_bound`` the largest relative radius of the enclosures they were
    rounded from (None for ``"double"``). ``validity``: the controller's
    :class:`~synth.validity.Validity` (absent if it was not estimated).
    """
    data = controller.coefficients()  # {exponent tuple: coefficient}, zeros omitted

    def keyed(terms: dict) -> dict[str, float]:
        return {",".join(map(str, exps)): c for exps, c in terms.items()}

    feedback = {
        name: keyed(terms)
        for name, terms in zip(controller.input_names, data["feedback"], strict=True)
    }
    value = keyed(data["value"])
    return {
        "name": name,
        "plant": controller.plant_name,
        "state_names": list(controller.state_names),
        "input_names": list(controller.input_names),
        "parameters": {k: float(v) for k, v in controller.parameters.items()},
        "Q": _matrix(controller.Q),
        "R": _matrix(controller.R),
        "K": _matrix(controller.K),
        "P": _matrix(controller.P),
        "degree": int(controller.degree),
        "method": controller.method,
        "precision": controller.precision,
        "error_bound": controller.error_bound,
        "cost": "J = integral of (x'Qx + u'Ru) dt, no 1/2; V(x) = x'Px + v3(x) + ...",
        "feedback": feedback,
        "value": value,
        "versions": versions(),
        **({"validity": controller.validity.as_dict()} if controller.validity else {}),
    }


def _casadi_bytes(function) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "f.casadi")
        function.save(path)
        return Path(path).read_bytes()


def _law_lines(document: dict) -> list[str]:
    """``u = ...`` lines of a coefficients document (used by the README and ``synth show``)."""
    names = document["state_names"]
    n = len(names)
    lines = []
    for input_name, terms in document["feedback"].items():
        by_degree: dict[int, np.ndarray] = {}
        for key, c in terms.items():
            exps = np.array([[int(e) for e in key.split(",")]])
            if exps.shape[1] != n or exps.min() < 0:
                raise ValueError(f"{input_name} term {key!r}: expected {n} exponents >= 0")
            if exps.sum() > MAX_DEGREE:  # a feedback term's degree; also keeps int64 exact
                raise ValueError(
                    f"{input_name} term {key!r}: degree {exps.sum()} exceeds {MAX_DEGREE} "
                    "(MAX_DEGREE)"
                )
            if isinstance(c, bool) or not isinstance(c, int | float) or not math.isfinite(c):
                raise ValueError(f"{input_name} term {key!r}: coefficient {c!r} is not a number")
            k = int(exps.sum())
            dense = by_degree.setdefault(k, np.zeros(poly.count(n, k)))
            dense[int(poly.rank_exponents(exps)[0])] = c
        text = poly.format_polynomial(by_degree, names, digits=6)
        wrapped = wrap_polynomial(text, 96 - len(input_name))
        lines.append(f"{input_name} = {wrapped[0]}")
        lines += [" " * (len(input_name) + 3) + line for line in wrapped[1:]]
    return lines


def _validity_lines(doc: dict) -> list[str]:
    """The README's validity line of a controller, and its warning if any."""
    validity = doc.get("validity")
    if not validity:
        return []
    lines = [f"- {describe_validity(validity, doc['state_names'])}"]
    return lines + ([f"- warning: {validity['warning']}"] if validity["warning"] else [])


def _readme(entries: list[tuple], files: list[str], no_kernel: dict | None = None) -> bytes:
    """The folder's README; ``no_kernel``: controller name -> why it has no closed-loop kernel."""
    no_kernel = no_kernel or {}
    out = [
        "# Generated controllers and plant models",
        "",
        "Written by `synth generate` (`make synth`) or `synth sipc`; do not edit by hand.",
        "`manifest.json` records the specifications, the versions and the sha256 of each file;",
        "`tests/test_generated.py` regenerates the default set and fails if this folder differs.",
        "",
        "## Conventions",
        "",
        "- Cost `J = ∫ (x'Qx + u'Ru) dt` (eq. (7), no 1/2); value `V(x) = x'Px + v3(x) + ...`;",
        "  feedback `u(x) = Kx + u2(x) + u3(x) + ...` (degree d: terms up to d, V up to d + 1).",
        "- The paper gives no weights: the default set uses `Q = I4`, `R = 1`.",
        "- Monomials are ordered graded-colexicographically (`synth/polynomials.py`); in",
        '  `NAME.coefficients.json` a key `"e1,...,en"` lists the exponent of each state in the',
        "  order of `state_names`; each coefficient is the correctly rounded double of the exact",
        '  solution (`"precision": "exact"`, written as Python `repr`), exact zeros omitted.',
        "- C: `void NAME(const double *x, double *u)`; dynamics",
        "  `void NAME(const double *x, const double *u, const double *p, double *xdot)` with `p`",
        "  the plant parameters in the order listed below. CasADi: `casadi.Function.load(path)`;",
        "  `NAME.casadi` is `(x) -> u`, `NAME_value.casadi` is `(x) -> V`, dynamics",
        "  `(x, u, p) -> xdot`.",
        "- With friction (what `sim` integrates): `NAME_contacts.c` has",
        "  `void NAME_contacts(x, u, p, F, xdot)`, `xdot = f(x, u, p, F)` with `F` the contact",
        "  forces in the order of the manifest's `contacts`, and `double NAME_contacts_failure(x)`,",
        "  the failure margin (>= 0: the plant has failed); `NAME_contacts.casadi` is",
        "  `(x, u, p, F) -> (xdot, g)`.",
        "",
    ]
    for kind, name, payload in entries:
        if kind == "dynamics":
            plant = payload
            out += [f"## {name}: dynamics of plant `{plant.name}`", ""]
            unit = {str(k): v for k, v in plant.units.items()}

            def with_unit(s, unit=unit):
                return f"{s} [{unit[s]}]" if s in unit else s

            out.append("- x = [" + ", ".join(with_unit(s) for s in plant.state_names) + "]")
            out.append("- u = [" + ", ".join(with_unit(s) for s in plant.input_names) + "]")
            params = ", ".join(
                f"{with_unit(str(s))} = {float_literal(v)}" for s, v in plant.parameters.items()
            )
            out += [f"- p = [{', '.join(plant.parameter_names)}], defaults: {params}"]
            forces = ", ".join(f"{c.name}: {c.force}" for c in plant.contacts)
            out += [f"- F = [{forces or 'no contacts'}]", ""]
            continue
        doc = payload
        params = ", ".join(f"{k} = {float_literal(v)}" for k, v in doc["parameters"].items())
        q = "; ".join(", ".join(float_literal(v) for v in row) for row in doc["Q"])
        r = "; ".join(", ".join(float_literal(v) for v in row) for row in doc["R"])
        out += [
            f"## {name}: degree {doc['degree']}, method `{doc['method']}`, plant `{doc['plant']}`",
            "",
            f"- x = [{', '.join(doc['state_names'])}], u = [{', '.join(doc['input_names'])}]",
            f"- Q = [{q}], R = [{r}]",
            f"- parameters: {params or 'none'}",
            *_no_kernel_note(name, no_kernel.get(name)),
            *_validity_lines(doc),
            "",
            "```text",
            *_law_lines(doc),
            "```",
            "",
        ]
    out += ["## Files", ""]
    out += [f"- `{f}`" for f in files]
    out += ["", "## Versions", ""]
    out += [f"- {k} {v}" for k, v in versions().items()]
    return ("\n".join(out) + "\n").encode()


def _no_kernel_note(name: str, reason: str | None) -> list[str]:
    """README lines for a controller written without its closed-loop kernel (not an error:
    :mod:`synth.emit.closed_loop` emits kernels only for the plants it supports)."""
    import textwrap

    from synth.emit.closed_loop import closed_loop_name

    if reason is None:
        return []
    reason = reason.removeprefix("closed-loop kernel: ")
    text = f"no closed-loop kernel (`{closed_loop_name(name)}.c`): {reason}"
    lines = textwrap.wrap(text, 94)
    return [f"- {lines[0]}", *(f"  {line}" for line in lines[1:])]


def build_files(specs) -> dict[str, bytes]:
    """File name -> bytes of the whole output folder for ``specs`` (nothing is written)."""
    from synth.emit.c import contact_dynamics_c, controller_c, dynamics_c
    from synth.emit.casadi import (
        contact_dynamics_function,
        controller_function,
        dynamics_function,
        value_function,
    )
    from synth.emit.closed_loop import (
        closed_loop_c,
        closed_loop_name,
        kernel_refusal,
        plant_sources,
        simulated_plant,
    )

    specs = list(specs)
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise OutputError("specification names must be distinct")
    for spec in specs:
        check(spec)
    files: dict[str, bytes] = {}

    def put(fname: str, data: bytes) -> None:
        if fname in files or fname in ("README.md", MANIFEST, FOLDER_MARKER):
            raise OutputError("specification names give clashing file names")
        files[fname] = data

    entries = []
    no_kernel: dict[str, str] = {}  # controller name -> why no closed-loop kernel
    loop_plants: dict[
        str, tuple[str, str, str, str, str]
    ] = {}  # plant name -> plant_sources: once a build
    for spec in specs:
        name = spec.name
        if isinstance(spec, DynamicsSpec):
            plant = load_plant(spec.plant)
            c, h = dynamics_c(plant, name)
            put(f"{name}.casadi", _casadi_bytes(dynamics_function(plant, name)))
            full = contact_dynamics_name(name)
            full_c, full_h = contact_dynamics_c(plant, full)
            put(f"{full}.c", full_c.encode())
            put(f"{full}.h", full_h.encode())
            put(f"{full}.casadi", _casadi_bytes(contact_dynamics_function(plant, full)))
            entries.append(("dynamics", name, plant))
        else:
            controller = synthesize_spec(spec)
            c, h = controller_c(controller, name)
            doc = coefficients_document(controller, name)
            put(f"{name}.casadi", _casadi_bytes(controller_function(controller, name)))
            put(f"{name}_value.casadi", _casadi_bytes(value_function(controller, f"{name}_value")))
            put(f"{name}.coefficients.json", _json(doc))
            entries.append(("controller", name, doc))
            design = load_plant(spec.plant)
            refusal = kernel_refusal(design)
            if refusal is None:
                plant = simulated_plant(design)
                if plant.name not in loop_plants:
                    loop_plants[plant.name] = plant_sources(plant)
                loop_c, loop_h = closed_loop_c(
                    controller, plant, name, law_c=c, plant_c=loop_plants[plant.name]
                )
                put(f"{closed_loop_name(name)}.c", loop_c.encode())
                put(f"{closed_loop_name(name)}.h", loop_h.encode())
            else:
                no_kernel[name] = refusal
        put(f"{name}.c", c.encode())
        put(f"{name}.h", h.encode())
    names = [*sorted(files), "README.md", FOLDER_MARKER, MANIFEST]
    files["README.md"] = _readme(entries, names, no_kernel)
    files[FOLDER_MARKER] = marker_bytes(COMMAND, names)
    files[MANIFEST] = _json(
        {
            "generator": "hjb-synth",
            "versions": versions(),
            "plants": {s.plant: load_plant(s.plant).facts() for s in specs},
            "specs": [_spec_record(s) for s in specs],
            "files": {f: hashlib.sha256(b).hexdigest() for f, b in sorted(files.items())},
        }
    )
    return dict(sorted(files.items()))


def _spec_record(spec) -> dict:
    """``spec.to_dict()`` as the manifest records it; a plant file or module adds
    ``plant_sha256``, the sha256 of the file defining the plant function (it shows when the
    folder is stale: :func:`synth.specs.plant_source` of the recorded spec differs)."""
    from synth.specs import plant_source

    record = spec.to_dict()
    source = plant_source(spec.plant)
    if source is not None and source.sha256 is not None:
        record["plant_sha256"] = source.sha256
    return record


def stale_plant_files(folder) -> list[str]:
    """One line per plant file (or module) recorded in ``folder/manifest.json`` whose sha256
    is not the recorded ``plant_sha256`` any more, or which is gone: the folder is stale. A
    relative path is taken, as when it was written, from the current folder."""
    from synth.specs import SpecError, plant_source

    try:
        specs = json.loads((Path(folder) / MANIFEST).read_text())["specs"]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    stale, seen = [], set()
    for spec in specs:
        recorded = spec.get("plant_sha256") if isinstance(spec, dict) else None
        if recorded is None or spec.get("plant") in seen:  # once per plant (its dynamics too)
            continue
        seen.add(spec.get("plant"))
        try:
            source = plant_source(spec["plant"])
            current = None if source is None else source.sha256
        except SpecError as exc:
            stale.append(f"{spec.get('name')}: {exc}")
            continue
        if current != recorded:
            stale.append(f"{spec.get('name')}: plant {spec['plant']} changed since it was written")
    return stale


def write_generated(out_dir, specs) -> dict[str, bytes]:
    """Build ``specs`` and replace ``out_dir`` with the result, atomically; return the files.

    ``out_dir`` must be absent, empty, or a folder hjb-synth wrote (its marker says so and it
    holds nothing else, :func:`synth.files.check_folder`): it is replaced as a whole. The folder
    is checked, then everything is built, then written, so a refused folder or an invalid
    specification leaves ``out_dir`` untouched.
    """
    try:
        out = check_folder(out_dir)
        files = build_files(specs)
        with replace_folder(out, COMMAND) as tmp:
            for fname, data in files.items():
                (tmp / fname).write_bytes(data)
    except FolderError as exc:
        raise OutputError(str(exc)) from None
    return files
