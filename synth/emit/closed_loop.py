"""C99 closed-loop kernel: the plant part emitted, the fixed part amalgamated, one file.

The fixed part of every kernel (integrators, event location, the stick-slip automaton per
contact, the friction models, output, the init/step/simulate/linearize interface) is real C in
``synth/kernel/`` (:data:`KERNEL_SOURCES`): ``kernel.h``, ``kernel.c``, ``friction.h``,
``integrators.h``. Only the plant part is generated here (:func:`plant_part`):

- ``kernel_dims.h``: the dimensions (states, inputs, parameters, contacts, a failure predicate)
  and ``kernel_constants_t``, the parameter-only subexpressions of the plant functions
  (:class:`synth.emit.c.ParameterConstants`);
- ``kernel_plant.c``: ``plant_constants`` (those subexpressions from ``p``, once per run), the
  dynamics ``f(x, u, p, F)`` from the plant's ``full_rhs`` (the contact forces as arguments;
  one that acts where an input does enters as their difference, :func:`_net_inputs`) and its
  Jacobians, the feedback law and its gradient, the failure predicate as an event function
  ``g(x)``, and the tables of names and contacts.

For a controller ``NAME``, :func:`closed_loop_c` amalgamates both into one self-contained
translation unit ``NAME_closed_loop.c`` / ``.h`` (it includes only ``<math.h>``,
``<stddef.h>``, ``<string.h>`` and its own header), every public ``kernel_...`` and
``KERNEL_...`` renamed ``NAME_closed_loop_...`` and ``NAME_CLOSED_LOOP_...``. The fixed sources
also compile as they are against a plant part written beside them (``tests/test_kernel_sources.py``).
Its bytes depend only on the controller, the plant and the versions.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import sympy as sp
from sympy.printing.c import C99CodePrinter

from synth import polynomials as poly
from synth.emit.base import c_identifiers, float_literal
from synth.emit.c import (
    ParameterConstants,
    _arguments,
    _comment,
    _plant_function,
    _provenance_lines,
    _version_line,
    controller_c,
    dynamics_c,
    dynamics_jacobian_c,
    polynomial_map_body,
)

__all__ = [
    "KERNEL_DIR",
    "KERNEL_SOURCES",
    "MAX_CONTACTS",
    "KernelError",
    "closed_loop_c",
    "closed_loop_name",
    "failure_c",
    "kernel_refusal",
    "plant_part",
    "simulated_plant",
]

#: The fixed C of the kernel (package data).
KERNEL_DIR = Path(__file__).resolve().parents[1] / "kernel"
#: Its files, in the order they are amalgamated (kernel.c includes the other two).
KERNEL_SOURCES = ("kernel.h", "kernel.c", "friction.h", "compensators.h", "integrators.h")
#: Most contacts of a kernel: the holding forces of the stuck contacts are a dense k x k solve
#: in every right-hand side.
MAX_CONTACTS = 8


class KernelError(ValueError):
    """A plant the kernel cannot simulate (one line saying why)."""


def closed_loop_name(controller_name: str) -> str:
    """File stem and C prefix of a controller's kernel: ``NAME_closed_loop``."""
    return f"{controller_name}_closed_loop"


def simulated_plant(plant):
    """The plant the kernel simulates for controllers designed on ``plant``.

    Friction modelled in the design (a plant parameter named like a friction parameter of its
    contact, e.g. ``Fv`` of ``sipc_viscous``) is supplied in simulation by the friction model
    through the contact force, so it is set to 0 here and dropped from the parameters.
    """
    from synth.plant import Plant

    friction = {k for c in plant.contacts for k in c.parameters}
    modelled = [s for s in plant.parameters if str(s) in friction]
    if not modelled:
        return plant
    return Plant(
        plant.states,
        plant.inputs,
        plant.full_rhs.subs({s: 0 for s in modelled}),
        parameters={s: v for s, v in plant.parameters.items() if s not in modelled},
        name=plant.name,
        units={k: v for k, v in plant.units.items() if k not in modelled},
        contacts=plant.contacts,
        failure=plant.failure,
        initial_state=plant.initial_state,
    )


# ------------------------------------------------------------------------ failure predicate


def _event_expression(condition):
    """``g`` with ``g >= 0`` exactly where ``condition`` holds (up to its boundary): ``a > b``
    and ``a >= b`` give ``a - b``, ``a < b`` and ``a <= b`` give ``b - a``; ``Or`` the max and
    ``And`` the min of their parts."""
    if isinstance(condition, sp.Or):
        return sp.Max(*(_event_expression(a) for a in condition.args))
    if isinstance(condition, sp.And):
        return sp.Min(*(_event_expression(a) for a in condition.args))
    if isinstance(condition, sp.StrictGreaterThan | sp.GreaterThan):
        return condition.lhs - condition.rhs
    if isinstance(condition, sp.StrictLessThan | sp.LessThan):
        return condition.rhs - condition.lhs
    raise KernelError(
        f"failure predicate {condition}: the kernel takes <, <=, >, >= and their And / Or"
    )


def failure_c(plant) -> str:
    """``static double failure_value(const double *x)``: the plant's failure predicate as an
    event function (:func:`_event_expression`), or an empty string without one."""
    if plant.failure is None:
        return ""
    g = _event_expression(plant.failure)
    idents = dict(zip(plant.states, c_identifiers(plant.state_names), strict=True))
    plain = {s: sp.Symbol(idents[s]) for s in plant.states}
    expr = g.xreplace(plain)
    used = [s for s in plant.states if plain[s] in expr.free_symbols]
    lines = [
        f"/* failure_value: g(x) >= 0 where the failure predicate {_comment(str(plant.failure))}",
        " * holds (the event function the kernel locates). */",
        "static double failure_value(const double *x)",
        "{",
        *(f"    const double {idents[s]} = x[{plant.states.index(s)}];" for s in used),
        f"    return {C99CodePrinter().doprint(expr)};",
        "}",
    ]
    if not used:
        lines.insert(4, "    (void)x;")
    return "\n".join(lines)


# ------------------------------------------------------------------------------ plant part


def _kernel_plant(plant):
    """``plant`` with its contact forces as extra inputs: ``f(x, [u, F], p)`` is ``full_rhs``,
    so :func:`synth.emit.c.dynamics_c` prints it with ``uf = [u, F]``."""
    from synth.plant import Plant

    forces = list(plant.contact_forces)
    return Plant(
        plant.states,
        list(plant.inputs) + forces,
        plant.full_rhs,
        parameters=plant.parameters,
        name=plant.name,
        units=plant.units,
    )


def _check_affine(plant) -> None:
    """KernelError unless ``full_rhs`` is affine in the contact forces (``f(x, u, F) =
    f(x, u, 0) + C F``, checked at a few random points: the expressions need not simplify)."""
    k = len(plant.contact_forces)
    if not k:
        return
    f, n_symbols = _numeric_rhs(plant)
    rng = np.random.default_rng(0)
    for _ in range(3):
        point = list(rng.uniform(0.2, 0.9, n_symbols))
        u = list(rng.uniform(0.2, 0.9, len(plant.inputs)))
        F = rng.uniform(-1.0, 1.0, k)
        f0 = np.array(f(point, u, [0.0] * k), dtype=float)
        linear = f0.copy()
        for j in range(k):
            unit = [0.0] * k
            unit[j] = 1.0
            linear += F[j] * (np.array(f(point, u, unit), dtype=float) - f0)
        if not np.allclose(np.array(f(point, u, list(F)), dtype=float), linear, 1e-9, 1e-12):
            raise KernelError(f"plant {plant.name}: the contact forces do not enter affinely")


#: _numeric_rhs's functions by plant object (the plant kept, so its id is not reused).
_NUMERIC_RHS: dict[int, tuple] = {}


def _numeric_rhs(plant):
    """``plant.full_rhs`` lambdified as ``f(symbols, inputs, forces)`` (the other free symbols
    sorted by name: states, parameters) and the number of those symbols; made once per plant
    object for :func:`_check_affine` and :func:`_net_inputs`."""
    kept = _NUMERIC_RHS.get(id(plant))
    if kept is None:  # (the plant is kept with it: its id cannot be reused meanwhile)
        forces, inputs = list(plant.contact_forces), list(plant.inputs)
        symbols = sorted(plant.full_rhs.free_symbols - set(forces) - set(inputs), key=str)
        f = sp.lambdify([symbols, inputs, forces], list(plant.full_rhs))
        if len(_NUMERIC_RHS) >= 8:
            _NUMERIC_RHS.clear()
        kept = _NUMERIC_RHS[id(plant)] = (plant, f, len(symbols))
    return kept[1], kept[2]


def _net_inputs(plant) -> list[tuple]:
    """Pairs ``(u_j, F_c)`` of an input and a contact force that act alike: ``full_rhs``
    depends on them only through ``u_j - F_c`` (the SIPC's cart friction opposing the force
    on the cart), checked at a few random points like :func:`_check_affine`. The plant part
    then forms ``u_j - F_c`` once (:func:`synth.emit.c._plant_body`). Each input pairs with
    at most one force."""
    forces = list(plant.contact_forces)
    inputs = list(plant.inputs)
    if not forces:
        return []
    f, n_symbols = _numeric_rhs(plant)
    rng = np.random.default_rng(1)
    points = [(list(rng.uniform(0.2, 0.9, n_symbols)), rng.uniform(-1.0, 1.0, len(inputs)),
               rng.uniform(-1.0, 1.0, len(forces))) for _ in range(3)]  # fmt: skip
    pairs, paired = [], set()
    for c, force in enumerate(forces):
        for j, u in enumerate(inputs):
            if j in paired:
                continue
            same = True
            for point, uu, FF in points:
                moved_u, moved_F = uu.copy(), FF.copy()
                moved_u[j] -= FF[c]
                moved_F[c] = 0.0
                a = np.array(f(point, list(uu), list(FF)), dtype=float)
                b = np.array(f(point, list(moved_u), list(moved_F)), dtype=float)
                same = same and bool(np.allclose(a, b, 1e-12, 1e-14))
            if same:
                pairs.append((u, force))
                paired.add(j)
                break
    return pairs


def kernel_refusal(plant) -> str | None:
    """Why no closed-loop kernel can be emitted for controllers on ``plant``, or None."""
    try:
        _check_plant(simulated_plant(plant))
    except KernelError as exc:
        return str(exc)
    return None


def _check_plant(plant) -> None:
    if len(plant.contacts) > MAX_CONTACTS:
        raise KernelError(
            f"plant {plant.name}: {len(plant.contacts)} contacts, the kernel takes at most "
            f"{MAX_CONTACTS}"
        )
    _check_affine(plant)
    if plant.failure is not None:
        _event_expression(plant.failure)


def _static_body(source: str, name: str, new_name: str) -> str:
    """A generated C file as a static function ``new_name``: includes dropped."""
    out = [line for line in source.splitlines() if not line.startswith("#include")]
    text = "\n".join(out).strip("\n")
    text = text.replace(f"\nvoid {name}(", f"\nstatic void {new_name}(")
    text = text.replace(f"/* {name}:", f"/* {new_name}, as generated for {name}:", 1)
    # One blank line between the comment block and the function.
    return re.sub(r"\n{3,}", "\n\n", text) + "\n"


def _law_gradient_c(controller) -> str:
    """``static void feedback_gradient(x, G)``, ``G[j n + i] = du_j/dx_i``: the gradient of
    the law, each degree differentiated term by term (:func:`synth.polynomials.gradient`) and
    printed as the law is (:func:`synth.emit.c.polynomial_map_body`)."""
    n, m = controller.n, controller.m
    terms = {}
    for k, c in controller.feedback_terms.items():
        if k >= 1:
            g = poly.gradient(np.asarray(c, dtype=float).reshape(m, -1), n, k)
            terms[k - 1] = g.reshape(m * n, -1)
    names = [f"d{u}/d{x}" for u in controller.input_names for x in controller.state_names]
    lines = [
        "/* feedback_gradient: G[j n + i] = du_j/dx_i of feedback_law, its terms differentiated",
        f" * one by one (degree {controller.degree - 1}). */",
        "static void feedback_gradient(const double *x, double *G)",
        "{",
        *polynomial_map_body(controller.state_names, names, terms, array="G"),
        "}",
    ]
    return "\n".join(lines)


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _string_table(name: str, size: str, values) -> str:
    items = ", ".join(_c_string(v) for v in values) or '""'
    return f"const char *const {name}[{size}] = {{{items}}};"


def _sign(symbol) -> int:
    """1 if the parameter is declared positive, 2 if nonnegative, 0 otherwise."""
    if symbol.is_positive:
        return 1
    if symbol.is_nonnegative:
        return 2
    return 0


def _position_index(plant, velocity) -> int:
    """The state whose rate is the contact's velocity (a slider's position), or -1."""
    rows = [i for i, e in enumerate(plant.rhs) if e == velocity]
    return rows[0] if len(rows) == 1 else -1


def _tables_c(plant) -> str:
    params = list(plant.parameters)
    lines = [
        "/* The plant's facts: names in its order, parameter defaults and signs, contacts. */",
        _string_table("kernel_state_names", "KERNEL_NX", plant.state_names),
        _string_table("kernel_input_names", "KERNEL_NU", plant.input_names),
        _string_table("kernel_parameter_names", "KERNEL_NP_ARRAY", plant.parameter_names),
        "const double kernel_parameter_defaults[KERNEL_NP_ARRAY] = {"
        + (", ".join(float_literal(plant.parameters[s]) for s in params) or "0.0")
        + "};",
        "/* 1: the parameter must be > 0, 2: >= 0, 0: any finite value (its sympy assumptions) */",
        "static const int PARAMETER_SIGN[KERNEL_NP_ARRAY] = {"
        + (", ".join(str(_sign(s)) for s in params) or "0")
        + "};",
        "const kernel_contact_t kernel_contacts[KERNEL_NK_ARRAY] = {",
    ]
    for c in plant.contacts:
        declared = " ".join(f"{k}={float_literal(v)}" for k, v in c.parameters.items())
        iv = plant.states.index(c.velocity)
        ix = _position_index(plant, c.velocity)
        lines.append(f"    {{{_c_string(c.name)}, {iv}, {ix}, {_c_string(declared)}}},")
    if not plant.contacts:
        lines.append('    {"", -1, -1, ""},')
    lines.append("};")
    return "\n".join(lines)


def plant_part(controller, plant, controller_name: str, *, law_c: str | None = None,
               plant_c=None) -> tuple[str, str]:  # fmt: skip
    """``(kernel_dims.h, kernel_plant.c)``: the generated part of the kernel of ``controller``
    on ``plant`` (the simulated plant, :func:`simulated_plant`). ``law_c``: the controller's C
    (``controller_c(controller, controller_name)[0]``) and ``plant_c``: :func:`plant_sources`
    of ``plant``, if the caller has them already.

    Raises
    ------
    KernelError
        A plant the kernel cannot simulate (:func:`kernel_refusal`), or a controller designed
        for other states or inputs.
    """
    _check_plant(plant)
    if controller.state_names != plant.state_names or controller.input_names != plant.input_names:
        raise KernelError(
            f"controller {controller_name} is not designed for the states and inputs of "
            f"plant {plant.name}"
        )
    dyn_src, jac_src, col_src, constants_h, constants_c = (
        plant_sources(plant) if plant_c is None else plant_c
    )
    law_src = controller_c(controller, controller_name)[0] if law_c is None else law_c
    names = lambda items: ", ".join(items) or "none"  # noqa: E731
    dims = "\n".join(
        [
            f"/* kernel_dims.h: the dimensions of plant {plant.name} and the struct of its"
            " parameter-only subexpressions (generated). */",
            f"#define KERNEL_NX {plant.n} /* states: {names(plant.state_names)} */",
            f"#define KERNEL_NU {plant.m} /* inputs: {names(plant.input_names)} */",
            f"#define KERNEL_NP {len(plant.parameters)} /* parameters: "
            f"{names(plant.parameter_names)} */",
            f"#define KERNEL_NK {len(plant.contacts)} /* contacts: "
            f"{names([c.name for c in plant.contacts])} */",
            f"#define KERNEL_HAS_FAILURE {int(plant.failure is not None)} /* failure predicate: "
            f"{_comment(str(plant.failure))} */",
            "",
            constants_h,
            "",
        ]
    )
    dynamics, jacobian = f"{plant.name}_dynamics", f"{plant.name}_dynamics_jacobian"
    parts = [
        f"/* kernel_plant.c: the plant part of the kernel of {controller_name} on {plant.name}"
        " (generated):",
        " * uf = [u, F]: the inputs, then the contact forces "
        + "["
        + ", ".join(str(f) for f in plant.contact_forces)
        + "]. */",
        "",
        constants_c,
        "",
        _static_body(dyn_src, dynamics, "plant_dynamics").rstrip("\n"),
        "",
        _static_body(jac_src, jacobian, "plant_jacobian").rstrip("\n"),
        "",
        _static_body(col_src, f"{plant.name}_dynamics_columns", "plant_columns").rstrip("\n"),
        "",
        _static_body(law_src, controller_name, "feedback_law").rstrip("\n"),
        "",
        _law_gradient_c(controller),
        "",
    ]
    failure = failure_c(plant)
    if failure:
        parts += [failure, ""]
    parts += [_tables_c(plant), ""]
    return dims, "\n".join(parts)


def _columns_c(kernel_plant, forces, name: str, *, net_inputs=(), constants) -> str:
    """C of ``void <name>(x, uf, p, xdot, C)``: ``xdot = f(x, uf, p)`` and the contact columns
    ``C = df/dF`` (``n x k``, ``C[i k + c] = df_i/dF_c``) in one function (one set of common
    subexpressions: the mass matrix and its trigonometry once). ``f`` is affine in ``F``, so
    the holding forces of the stuck contacts take this one call instead of ``1 + |S|``
    evaluations of ``f``."""
    prototype = (
        f"void {name}(const double *x, const double *u, {_arguments(constants)}, double *xdot, "
        "double *C)"
    )
    k = len(forces)
    if k == 0:  # never called (no contact is ever held): the dynamics, C unused
        return "\n".join([
            f"/* {name}: no contacts, the dynamics alone. */",
            prototype,
            "{",
            "    (void)C;",
            "    plant_dynamics(x, u, p, k, xdot);",
            "}",
            "",
        ])  # fmt: skip
    f = sp.Matrix(kernel_plant.rhs)
    C = f.jacobian(sp.Matrix(list(forces)))
    outputs = [(f"xdot[{i}]", e, f"d{kernel_plant.state_names[i]}/dt") for i, e in enumerate(f)]
    outputs += [(f"C[{i * k + c}]", C[i, c], None) for i in range(f.rows) for c in range(k)]
    return _plant_function(
        kernel_plant, name, prototype, outputs,
        "plant dynamics xdot = f(x, u, p) and its contact columns C = df/dF",
        "_plant_function (synth.emit.closed_loop._columns_c)", f"{name}: dynamics and columns.",
        net_inputs=net_inputs, constants=constants,
    )[0]  # fmt: skip


def plant_sources(plant) -> tuple[str, str, str, str, str]:
    """C of ``plant``'s dynamics ``f(x, [u, F], p)``, its Jacobians and the dynamics with the
    contact columns (:func:`_columns_c`) as a closed-loop kernel embeds them, then the struct
    of their parameter-only subexpressions (:class:`synth.emit.c.ParameterConstants`, for
    kernel_dims.h) and ``plant_constants`` that fills it (the same for every controller on
    ``plant``: emit once per build, pass to :func:`closed_loop_c`). A contact force that acts
    where an input does (:func:`_net_inputs`) enters as ``u - F``, formed once."""
    kernel_plant = _kernel_plant(plant)
    constants = ParameterConstants("kernel_constants_t")
    options = {"net_inputs": _net_inputs(plant), "constants": constants}
    constants.group = "plant_dynamics"
    dynamics = dynamics_c(kernel_plant, f"{plant.name}_dynamics", **options)[0]
    constants.group = "plant_jacobian"
    jacobian = dynamics_jacobian_c(kernel_plant, f"{plant.name}_dynamics_jacobian", **options)[0]
    constants.group = "plant_columns"
    columns = _columns_c(kernel_plant, plant.contact_forces, f"{plant.name}_dynamics_columns",
                         **options)  # fmt: skip
    return dynamics, jacobian, columns, constants.struct_c(), constants.init_c("plant_constants")


# ---------------------------------------------------------------------------- amalgamation


def _fixed(name: str) -> str:
    return (KERNEL_DIR / name).read_text()


def _inline(text: str, files: dict[str, str]) -> str:
    """``text`` with each ``#include "F"`` of ``files`` replaced by ``files[F]``, recursively
    (an include named with None is dropped)."""

    def include(match):
        name = match.group(1)
        if name not in files:
            return match.group(0)
        body = files[name]
        return "" if body is None else _inline(body, files).rstrip("\n")

    return re.sub(r'^#include "([^"]+)"$', include, text, flags=re.MULTILINE)


def _rename(text: str, name: str) -> str:
    """The public ``kernel_...`` / ``KERNEL_...`` names as ``NAME_...`` / ``UPPER_...`` (file
    names in comments kept)."""
    text = re.sub(r"\bkernel_(?!dims\.h|plant\.c)", f"{name}_", text)
    return re.sub(r"\bKERNEL_", f"{name.upper()}_", text)


def closed_loop_c(
    controller, plant, controller_name: str, *, law_c: str | None = None, plant_c=None
) -> tuple[str, str]:
    """C source and header of the amalgamated closed-loop kernel of ``controller`` on
    ``plant`` (:func:`plant_part` and the fixed sources, :data:`KERNEL_SOURCES`)."""
    dims, plant_c_text = plant_part(controller, plant, controller_name, law_c=law_c,
                                    plant_c=plant_c)  # fmt: skip
    name = closed_loop_name(controller_name)
    params = ", ".join(f"{k} = {v!r}" for k, v in controller.parameters.items())
    contacts = ", ".join(
        f"{c.name} (v = {c.velocity}, force {c.force})" for c in plant.contacts
    )  # fmt: skip
    provenance = [
        ("generator", "synth.emit.closed_loop.closed_loop_c (fixed part: synth/kernel/)"),
        ("versions", _version_line()),
        ("controller", f"{controller_name} (degree {controller.degree}, {controller.method})"),
        ("design plant", f"{controller.plant_name} ({params})"),
        ("plant", f"{plant.name}: xdot = f(x, u, p, F) (its full_rhs)"),
        ("states", "y = [" + ", ".join(plant.state_names) + "], then z per contact"),
        ("contacts", contacts or "none"),
        ("failure", str(plant.failure) if plant.failure is not None else "none"),
    ]
    banner = "\n".join(
        [
            f"/* {name}: closed-loop simulation kernel of controller {_comment(controller_name)}.",
            " * Generated by hjb-synth (amalgamated from synth/kernel/ and the plant part); do",
            " * not edit.",
            " *",
            *_provenance_lines(provenance),
            " */",
            "",
        ]
    )
    files = {
        "kernel_dims.h": dims,
        "kernel_plant.c": plant_c_text,
        "friction.h": _fixed("friction.h"),
        "compensators.h": _fixed("compensators.h"),
        "integrators.h": _fixed("integrators.h"),
    }
    header = banner + _inline(_fixed("kernel.h"), files)
    source = _fixed("kernel.c").replace('#include "kernel.h"', f'#include "{name}.h"')
    source = banner + _inline(source, files)
    return _rename(source, name), _rename(header, name)
