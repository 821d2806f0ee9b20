"""Plants from mechanics: ``M(q) q'' = F(q, q', u)`` given directly or by sympy.physics.mechanics.

The mass matrix is kept as it is: synthesis expands ``M^-1 F`` in power-series arithmetic
(:func:`synth.taylor.mass_matrix_taylor_terms`), so no symbolic inverse is ever formed for the
Taylor terms (the inverse of a 4 x 4 trigonometric mass matrix is what makes ``LM.rhs()`` slow).
dynamicsymbols are mapped to plain real Symbols: ``q(t) -> q``, ``q'(t) -> qdot``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import sympy as sp

from synth.plant import Contact, Plant, PlantError, _column, require_expressions

__all__ = ["plant_from_mass_matrix", "plant_from_mechanics", "plain_symbols"]


def _time():
    from sympy.physics.mechanics import dynamicsymbols

    return dynamicsymbols._t


def _is_dynamic(s) -> bool:
    return isinstance(s, sp.core.function.AppliedUndef) and len(s.args) == 1


def plain_symbols(objects) -> dict:
    """``{dynamicsymbol or its first derivative: plain real Symbol}`` for ``objects``:
    ``q(t) -> q``, ``Derivative(q(t), t) -> qdot``; plain Symbols map to themselves."""
    out = {}
    for s in objects:
        if isinstance(s, sp.Symbol):
            out[s] = s
        elif _is_dynamic(s):
            out[s] = sp.Symbol(s.func.__name__, real=True)
        elif isinstance(s, sp.Derivative) and _is_dynamic(s.expr) and s.derivative_count == 1:
            out[s] = sp.Symbol(s.expr.func.__name__ + "dot", real=True)
        else:
            raise PlantError(f"{s} is neither a Symbol, a dynamicsymbol nor its derivative")
    return out


def _replace(expr, mapping: dict):
    out = sp.sympify(expr).xreplace(mapping)
    left = {a for a in sp.preorder_traversal(out) if _is_dynamic(a) or isinstance(a, sp.Derivative)}
    if left:
        names = ", ".join(sorted(str(a) for a in left))
        raise PlantError(
            f"dynamicsymbols {names} are neither coordinates, speeds, inputs nor contact forces"
        )
    return out


def _map_contacts(contacts, mapping: dict) -> tuple:
    out = []
    for c in contacts:
        if not isinstance(c, Contact):
            raise PlantError(f"contacts must be synth.Contact, got {type(c).__name__}")
        extra = plain_symbols([c.velocity, c.force])
        velocity = mapping.get(c.velocity, extra[c.velocity])
        force = mapping.get(c.force, extra[c.force])
        out.append(Contact(c.name, velocity=velocity, force=force, parameters=c.parameters))
    return tuple(out)


def plant_from_mass_matrix(
    cls,
    coordinates: Sequence,
    speeds: Sequence,
    mass_matrix,
    forcing,
    inputs: Sequence,
    parameters: Mapping | None = None,
    name: str | None = None,
    units: Mapping | None = None,
    contacts: Sequence[Contact] = (),
    failure=None,
    initial_state: Sequence[float] | None = None,
    kinematics=None,
    typical: Mapping | None = None,
) -> Plant:
    """:meth:`synth.Plant.from_mass_matrix` (its documentation)."""
    coordinates, speeds, inputs = tuple(coordinates), tuple(speeds), tuple(inputs)
    contacts = tuple(contacts)
    forces = [c.force for c in contacts if isinstance(c, Contact)]
    mapping = plain_symbols(coordinates + speeds + inputs + tuple(forces))
    for value, what in ((mass_matrix, "the mass matrix"), (forcing, "forcing")):
        require_expressions(value, what)  # before sp.Matrix, which sympifies strings
    if kinematics is not None:
        require_expressions(kinematics, "kinematics")
    try:
        mass = sp.Matrix(mass_matrix)
    except (TypeError, ValueError, sp.SympifyError):
        raise PlantError("the mass matrix must be a sympy Matrix") from None
    forcing = _column(forcing, "forcing")
    r = len(speeds)
    if mass.shape != (r, r):
        raise PlantError(f"the mass matrix is {mass.shape[0]} x {mass.shape[1]} for {r} speeds")
    if forcing.shape[0] != r:
        raise PlantError(f"forcing has {forcing.shape[0]} rows for {r} speeds")
    if kinematics is None:
        if len(coordinates) != r:
            raise PlantError(
                f"{len(coordinates)} coordinates and {r} speeds: give the kinematics q' = k(x)"
            )
        kinematics = speeds
    kinematics = _column(kinematics, "kinematics")
    if kinematics.shape[0] != len(coordinates):
        raise PlantError(f"kinematics has {kinematics.shape[0]} rows for {len(coordinates)} q")
    mass = sp.ImmutableMatrix(mass.applyfunc(lambda e: _replace(e, mapping)))
    forcing = sp.ImmutableMatrix(forcing.applyfunc(lambda e: _replace(e, mapping)))
    kinematics = tuple(_replace(e, mapping) for e in kinematics)
    states = tuple(mapping[s] for s in coordinates + speeds)
    plant = cls.__new__(cls)
    rows = sp.Matrix(list(kinematics) + list(mass) + list(forcing))
    plant._setup(
        states,
        tuple(mapping[s] for s in inputs),
        rows,
        parameters,
        name,
        _map_keys(units, mapping),
        _map_contacts(contacts, mapping),
        failure if failure is None or isinstance(failure, str) else _replace(failure, mapping),
        initial_state,
        _map_keys(typical, mapping),
    )
    for F in plant.contact_forces:
        if not (forcing.has(F) or any(e.has(F) for e in kinematics)):
            raise PlantError(f"contact force {F} does not appear in the forcing")
    _check_mass_matrix_at_zero(mass, plant)
    object.__setattr__(plant, "kinematics", kinematics)
    object.__setattr__(plant, "mass_matrix", mass)
    object.__setattr__(plant, "forcing", forcing)
    return plant


def _map_keys(units, mapping):
    """``units`` or ``typical`` with dynamicsymbol (or name) keys on the plant's Symbols."""
    if not units:
        return units
    by_name = {str(v): v for v in mapping.values()}
    out = {}
    for key, value in units.items():
        if isinstance(key, str):
            out[by_name.get(key, sp.Symbol(key))] = value
        else:
            out[mapping.get(key, plain_symbols([key])[key])] = value
    return out


def _check_mass_matrix_at_zero(mass, plant) -> None:
    from synth.errors import SynthesisError
    from synth.taylor import check_mass_matrix

    at_zero = {s: 0 for s in plant.states + plant.inputs + plant.contact_forces}
    at_zero.update(plant.parameters)
    try:
        M0 = np.array(mass.subs(at_zero).evalf(), dtype=float)
    except (TypeError, ValueError):
        raise PlantError("the mass matrix has no finite value at x = 0") from None
    try:
        check_mass_matrix(M0)
    except SynthesisError as exc:
        raise PlantError(f"plant {plant.name}: {exc}") from None


def plant_from_mechanics(
    cls,
    method,
    inputs: Sequence,
    parameters: Mapping | None = None,
    name: str | None = None,
    contacts: Sequence[Contact] = (),
    units: Mapping | None = None,
    failure=None,
    initial_state: Sequence[float] | None = None,
    typical: Mapping | None = None,
) -> Plant:
    """:meth:`synth.Plant.from_mechanics` (its documentation)."""
    from sympy.physics.mechanics import KanesMethod, LagrangesMethod

    if isinstance(method, LagrangesMethod):
        if getattr(method, "eom", None) is None:
            raise PlantError("form the equations first: LagrangesMethod.form_lagranges_equations()")
        if len(method.coneqs):
            raise PlantError("LagrangesMethod with constraints is not supported")
        q = list(method.q)
        speeds = [qi.diff(_time()) for qi in q]
        kinematics = None
    elif isinstance(method, KanesMethod):
        if getattr(method, "_fr", None) is None:
            raise PlantError("form the equations first: KanesMethod.kanes_equations(bodies, loads)")
        if len(method._udep) or len(method._qdep):
            raise PlantError("KanesMethod with dependent coordinates or speeds is not supported")
        q, speeds = list(method.q), list(method.u)
        kd = method.kindiffdict()
        qdots = [qi.diff(_time()) for qi in q]
        kinematics = [kd[qd] for qd in qdots]
    else:
        raise PlantError(
            f"expected a sympy.physics.mechanics LagrangesMethod or KanesMethod, got "
            f"{type(method).__name__}"
        )
    return plant_from_mass_matrix(
        cls, q, speeds, method.mass_matrix, method.forcing, inputs, parameters, name, units,
        contacts, failure, initial_state, kinematics, typical,
    )  # fmt: skip
