"""A plant declared once as data: ``xdot = f(x, u, p)`` as a sympy Matrix, with its facts.

A plant carries everything downstream needs to know about it, so that no emitter or
simulator keys anything by plant name: state and input names, parameters with defaults and
units, its friction sites (:class:`Contact`), an optional failure predicate and an optional
default initial state. :meth:`Plant.facts` is that declaration as JSON-able data.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

__all__ = [
    "Contact",
    "Plant",
    "PlantError",
    "check_assumptions",
    "failure_margin",
    "parse_failure",
    "require_expressions",
]


class PlantError(ValueError):
    """A plant declaration that cannot be used (shapes, unknown symbols, no equilibrium)."""


def _is_c_identifier(name) -> bool:
    return isinstance(name, str) and name.isidentifier() and name.isascii()


#: a Symbol, or a sympy.physics.mechanics dynamicsymbol ``q(t)`` or its derivative (mapped to
#: plain Symbols by :meth:`Plant.from_mechanics`; a Plant's contacts hold plain Symbols)
_SYMBOL_LIKE = (sp.Symbol, sp.core.function.AppliedUndef, sp.Derivative)


@dataclass(frozen=True)
class Contact:
    """A friction site of a plant: where a friction force or torque enters its dynamics.

    Parameters
    ----------
    name : str
        A C identifier, distinct among the plant's contacts (``"cart"``, ``"arm"``).
    velocity : sympy Symbol
        The state that is the sliding velocity at the contact (``Xdot`` for a cart).
    force : sympy Symbol
        The symbol of the plant's ``rhs`` where the friction force/torque enters (``u - F``
        on the cart of eq. (1)). It is neither a state, an input nor a parameter: the design
        model is the plant with every contact force set to 0.
    parameters : mapping str -> float, optional
        Default friction parameters at this contact (``{"Fc": 0.431, ...}``), in the units of
        the force and the velocity.
    """

    name: str
    velocity: sp.Symbol
    force: sp.Symbol
    parameters: dict = field(default_factory=dict)

    def __init__(self, name: str, velocity, force, parameters: Mapping | None = None):
        if not _is_c_identifier(name):
            raise PlantError(f"contact name {name!r} is not a C identifier")
        if not all(isinstance(s, _SYMBOL_LIKE) for s in (velocity, force)):
            raise PlantError(
                f"contact {name}: velocity and force must be sympy Symbols (or dynamicsymbols)"
            )
        if velocity == force:
            raise PlantError(f"contact {name}: velocity and force must be different symbols")
        values = {}
        for key, value in dict(parameters or {}).items():
            if not _is_c_identifier(str(key)):
                raise PlantError(f"contact {name}: parameter name {key!r} is not an identifier")
            values[str(key)] = _finite(value, f"contact {name}: parameter {key}")
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "velocity", velocity)
        object.__setattr__(self, "force", force)
        object.__setattr__(self, "parameters", values)


def _finite(value, what: str) -> float:
    if isinstance(value, bool):
        raise PlantError(f"{what} must be a number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise PlantError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise PlantError(f"{what} must be finite, got {value!r}")
    return out


def require_expressions(value, what: str) -> None:
    """PlantError unless ``value`` (nested sequences allowed) holds only sympy objects and
    numbers: checked before anything reaches ``sympify``, which evaluates a string as Python
    code (``"__import__('os').system(...)"``)."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, sp.Basic | int | float) and not isinstance(item, bool):
            continue
        if isinstance(item, sp.MatrixBase):
            stack.extend(item)
            continue
        if isinstance(item, str | bytes):
            raise PlantError(f"{what} must be sympy expressions, not strings (got {item!r:.60})")
        if isinstance(item, list | tuple):
            stack.extend(item)
            continue
        raise PlantError(f"{what} must be sympy expressions, got {type(item).__name__}")


def check_assumptions(symbol: sp.Symbol, value: float) -> None:
    """PlantError if ``value`` contradicts what ``symbol`` was declared to be (positive,
    nonnegative, nonzero, negative, nonpositive), e.g. a mass declared positive set to -0.21."""
    for assumption, holds, word in (
        ("is_positive", value > 0, "positive (> 0)"),
        ("is_nonnegative", value >= 0, "nonnegative (>= 0)"),
        ("is_negative", value < 0, "negative (< 0)"),
        ("is_nonpositive", value <= 0, "nonpositive (<= 0)"),
        ("is_nonzero", value != 0, "nonzero"),
    ):
        if getattr(symbol, assumption) and not holds:
            raise PlantError(f"parameter {symbol} is declared {word}, got {value!r}")


@dataclass(frozen=True)
class Plant:
    """Smooth plant ``xdot = f(x, u, p, F)`` with its equilibrium at ``x = 0, u = 0, F = 0``.

    Parameters
    ----------
    states, inputs : sequences of sympy Symbols
        ``x`` (length n) and ``u`` (length m), in the order used everywhere downstream.
    rhs : sympy Matrix (n x 1) or sequence of n expressions
        ``f(x, u, p, F)``, ``F`` the contact forces. Stored as two attributes: ``full_rhs``
        (as given) and ``rhs``, the design model ``f(x, u, p, 0)`` that synthesis, the
        emitters and the verifier use.
    parameters : mapping Symbol -> default value, optional
        Every other free symbol of ``rhs`` must appear here (or be a contact force).
    name : str, optional
        Used for generated file names.
    units : mapping Symbol -> str, optional
        Units of states, inputs and parameters, for documentation and provenance.
    contacts : sequence of :class:`Contact`, optional
        Friction sites; their forces are 0 in the design model (:attr:`design_rhs`).
    failure : sympy Boolean in the states, optional
        True where the plant has failed (``Abs(theta) > pi/2``: the pendulum has fallen).
    initial_state : sequence of n numbers, optional
        A default initial state for simulations.
    typical : mapping Symbol -> float, optional
        Typical magnitude of a state (default 1 in its units): a design whose series is
        trusted over much less than that is warned about (:mod:`synth.validity`).
    """

    # rhs and full_rhs have no class-level default: for a mass-matrix plant they are built on
    # first use, by __getattr__
    states: tuple
    inputs: tuple
    rhs: sp.Matrix
    full_rhs: sp.Matrix
    parameters: dict = field(default_factory=dict)
    name: str = "plant"
    units: dict = field(default_factory=dict)
    contacts: tuple = ()
    failure: object = None
    initial_state: tuple | None = None
    typical: dict = field(default_factory=dict)
    kinematics: tuple | None = None
    mass_matrix: sp.Matrix | None = None
    forcing: sp.Matrix | None = None

    def __init__(
        self,
        states: Sequence[sp.Symbol],
        inputs: Sequence[sp.Symbol],
        rhs,
        parameters: Mapping[sp.Symbol, float] | None = None,
        name: str | None = None,
        units: Mapping[sp.Symbol, str] | None = None,
        contacts: Sequence[Contact] = (),
        failure=None,
        initial_state: Sequence[float] | None = None,
        typical: Mapping[sp.Symbol, float] | None = None,
    ):
        require_expressions(rhs, "rhs")  # before sp.Matrix, which sympifies strings
        rhs = _column(rhs, "rhs")
        if rhs.shape[0] != len(tuple(states)):
            raise PlantError(f"rhs has {rhs.shape[0]} rows for {len(tuple(states))} states")
        self._setup(
            states, inputs, rhs, parameters, name, units, contacts, failure, initial_state, typical
        )
        forces = self.contact_forces
        full = sp.ImmutableMatrix(rhs)
        object.__setattr__(self, "full_rhs", full)
        object.__setattr__(self, "rhs", full.subs({F: 0 for F in forces}) if forces else full)

    @classmethod
    def from_mass_matrix(
        cls,
        coordinates: Sequence[sp.Symbol],
        speeds: Sequence[sp.Symbol],
        mass_matrix,
        forcing,
        inputs: Sequence[sp.Symbol],
        parameters: Mapping[sp.Symbol, float] | None = None,
        name: str | None = None,
        units: Mapping[sp.Symbol, str] | None = None,
        contacts: Sequence[Contact] = (),
        failure=None,
        initial_state: Sequence[float] | None = None,
        kinematics=None,
        typical: Mapping | None = None,
    ) -> Plant:
        """The plant ``q' = kinematics``, ``M(q) speeds' = forcing(q, speeds, u, F)``.

        State ``x = [coordinates, speeds]``; ``kinematics`` defaults to ``q' = speeds`` (then
        the speeds are ``q'``, as for Lagrange's equations). ``M`` is never inverted
        symbolically for synthesis: :meth:`taylor_terms` solves ``M a = forcing`` in
        power-series arithmetic (:func:`synth.taylor.mass_matrix_taylor_terms`). The explicit
        ``rhs``, which the emitters print, is built on first use by sympy's LU solve without
        simplification (common-subexpression elimination then shares the elimination steps:
        in effect a fixed-size symbolic LU in the generated C). dynamicsymbols are accepted
        and mapped to plain Symbols as in :meth:`from_mechanics`. A mass matrix singular at
        ``x = 0`` (default parameters) is a :class:`PlantError`.
        """
        from synth.mechanics import plant_from_mass_matrix

        return plant_from_mass_matrix(
            cls, coordinates, speeds, mass_matrix, forcing, inputs, parameters, name, units,
            contacts, failure, initial_state, kinematics, typical,
        )  # fmt: skip

    @classmethod
    def from_mechanics(
        cls,
        method,
        inputs: Sequence,
        parameters: Mapping[sp.Symbol, float] | None = None,
        name: str | None = None,
        contacts: Sequence[Contact] = (),
        units: Mapping | None = None,
        failure=None,
        initial_state: Sequence[float] | None = None,
        typical: Mapping | None = None,
    ) -> Plant:
        """The plant of a sympy.physics.mechanics ``LagrangesMethod`` or ``KanesMethod`` whose
        equations are formed: state ``q`` then ``q'`` (Lagrange) or ``q`` then ``u`` (Kane).

        dynamicsymbols (coordinates, speeds, ``q'``, inputs, contact velocities and forces) are
        mapped to plain real Symbols: ``q(t) -> q``, ``q'(t) -> qdot``, ``u(t) -> u``; ``units``,
        ``failure`` and ``typical`` may use either. See :func:`synth.mechanics.plant_from_mechanics`.
        """
        from synth.mechanics import plant_from_mechanics

        return plant_from_mechanics(
            cls, method, inputs, parameters, name, contacts, units, failure, initial_state, typical
        )

    def _setup(
        self, states, inputs, rows, parameters, name, units, contacts, failure, x0, typical=None
    ):
        """Validate and store everything but the right-hand side; ``rows`` (a column) holds
        every expression of the plant, for the symbol checks."""
        states = tuple(states)
        inputs = tuple(inputs)
        parameters = dict(parameters or {})
        if not states or not inputs:
            raise PlantError("a plant needs at least one state and one input")
        symbols = states + inputs + tuple(parameters)
        if not all(isinstance(s, sp.Symbol) for s in symbols):
            raise PlantError("states, inputs and parameters must be sympy Symbols")
        if len(set(symbols)) != len(symbols):
            raise PlantError("states, inputs and parameters must be distinct symbols")
        names = [str(s) for s in symbols]
        if len(set(names)) != len(names):
            raise PlantError("states, inputs and parameters must have distinct names")
        contacts = tuple(contacts)
        forces = _check_contacts(contacts, states, symbols, rows)
        unknown = rows.free_symbols - set(symbols) - set(forces)
        if unknown:
            names = ", ".join(sorted(str(s) for s in unknown))
            raise PlantError(
                f"rhs uses symbols that are neither states, inputs nor parameters: {names}"
            )
        for sym, value in parameters.items():
            if isinstance(value, bool) or not (
                isinstance(value, int | float) or getattr(value, "is_number", False)
            ):
                raise PlantError("parameter defaults must be numbers")
            check_assumptions(sym, float(value))
        failure = _check_failure(failure, states)
        if x0 is not None:
            x0 = tuple(_finite(v, "initial_state entry") for v in x0)
            if len(x0) != len(states):
                raise PlantError(f"initial_state has {len(x0)} entries for {len(states)} states")
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(self, "parameters", {s: float(v) for s, v in parameters.items()})
        object.__setattr__(self, "name", name or "plant")
        object.__setattr__(self, "units", dict(units or {}))
        object.__setattr__(self, "contacts", contacts)
        object.__setattr__(self, "failure", failure)
        object.__setattr__(self, "initial_state", x0)
        typical = dict(typical or {})
        for sym, value in typical.items():
            if sym not in states or isinstance(value, bool) or not isinstance(value, int | float):
                raise PlantError("typical maps states to numbers")
            if not (math.isfinite(value) and value > 0):
                raise PlantError(f"typical magnitude of {sym} must be finite and > 0")
        object.__setattr__(self, "typical", {s: float(v) for s, v in typical.items()})
        object.__setattr__(self, "kinematics", None)
        object.__setattr__(self, "mass_matrix", None)
        object.__setattr__(self, "forcing", None)

    def __getattr__(self, attribute):
        # rhs and full_rhs of a mass-matrix plant: solved on first use (see from_mass_matrix)
        if attribute in ("rhs", "full_rhs") and self.__dict__.get("mass_matrix") is not None:
            kinematics = self.kinematics
            full = sp.ImmutableMatrix(
                list(kinematics) + list(sp.Matrix(self.mass_matrix).LUsolve(self.forcing))
            )
            forces = {F: 0 for F in self.contact_forces}
            object.__setattr__(self, "full_rhs", full)
            object.__setattr__(self, "rhs", full.subs(forces) if forces else full)
            return self.__dict__[attribute]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {attribute!r}")

    @classmethod
    def from_polynomial(
        cls, drift, input_map, name=None, state_names=None, input_names=None
    ) -> Plant:
        """Plant ``xdot = f(x) + g(x) u`` from Kronecker-form (QQR/PPR) or monomial-basis
        coefficients, no sympy: see :func:`synth.polynomial_plant.from_polynomial`."""
        from synth.polynomial_plant import from_polynomial

        return from_polynomial(drift, input_map, name, state_names, input_names)

    @property
    def n(self) -> int:
        return len(self.states)

    @property
    def m(self) -> int:
        return len(self.inputs)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(str(s) for s in self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(str(s) for s in self.inputs)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(str(s) for s in self.parameters)

    @property
    def contact_forces(self) -> tuple[sp.Symbol, ...]:
        return tuple(c.force for c in self.contacts)

    @property
    def design_rhs(self) -> sp.ImmutableMatrix:
        """``f(x, u, p)``: the design model, every contact force set to 0 (= ``rhs``)."""
        return self.rhs

    def resolve_parameters(self, overrides: Mapping | None = None) -> dict:
        """Defaults updated by ``overrides`` (keys: Symbols or their names) → {Symbol: float}."""
        values = dict(self.parameters)
        by_name = {str(s): s for s in self.parameters}
        for key, value in (overrides or {}).items():
            sym = by_name.get(str(key))
            if sym is None:
                raise PlantError(f"unknown parameter {key!r} for plant {self.name}")
            if isinstance(value, bool) or not (
                isinstance(value, int | float | np.number) or getattr(value, "is_number", False)
            ):
                raise PlantError(f"parameter {sym} must be a number, got {value!r:.60}")
            value = float(value)
            if not np.isfinite(value):
                raise PlantError(f"parameter {sym} must be finite, got {value!r}")
            check_assumptions(sym, value)
            values[sym] = value
        return values

    def numeric_rhs(self, overrides: Mapping | None = None) -> sp.ImmutableMatrix:
        """``f(x, u)`` of the design model (contact forces 0), parameter values substituted."""
        return self.design_rhs.subs(self.resolve_parameters(overrides))

    def taylor_terms(self, degree: int, values: Mapping | None = None, scalars=None) -> dict:
        """Taylor terms ``{k: (n, N_k(n + m))}`` of the design model about ``x = 0, u = 0``
        (:func:`synth.taylor.taylor_terms`; for a mass-matrix plant
        :func:`synth.taylor.mass_matrix_taylor_terms`), parameters from ``values``
        ({Symbol: float}, default the plant's), numbers from ``scalars``
        (:mod:`synth.scalars`; doubles by default)."""
        from synth.scalars import DOUBLES
        from synth.taylor import mass_matrix_taylor_terms, taylor_terms

        values = self.resolve_parameters() if values is None else values
        variables = self.states + self.inputs
        scalars = scalars or DOUBLES
        if self.mass_matrix is None:
            return taylor_terms(self.design_rhs, variables, degree, values, scalars)
        zero = {F: 0 for F in self.contact_forces}
        kinematics = [e.subs(zero) for e in self.kinematics]
        mass, forcing = self.mass_matrix.subs(zero), self.forcing.subs(zero)
        return mass_matrix_taylor_terms(
            kinematics, mass, forcing, variables, degree, values, scalars
        )

    def to_iosystem(self, parameters: Mapping | None = None):
        """The plant as a ``control.NonlinearIOSystem`` (python-control): states and outputs
        ``x``, inputs ``u`` then the contact forces (:func:`synth.interop.plant_iosystem`)."""
        from synth.interop import plant_iosystem

        return plant_iosystem(self, parameters)

    def facts(self) -> dict:
        """The plant's declaration as JSON-able data (for ``manifest.json``).

        ``failure`` is ``str(sympy expression)``; :func:`parse_failure` reads it back without
        ``eval``.
        """
        unit = {str(k): v for k, v in self.units.items()}
        return {
            "name": self.name,
            "states": [{"name": s, "unit": unit.get(s)} for s in self.state_names],
            "inputs": [{"name": s, "unit": unit.get(s)} for s in self.input_names],
            "parameters": [
                {"name": str(s), "default": v, "unit": unit.get(str(s))}
                for s, v in self.parameters.items()
            ],
            "contacts": [
                {
                    "name": c.name,
                    "velocity": str(c.velocity),
                    "force": str(c.force),
                    "unit": unit.get(str(c.force)),
                    "parameters": dict(c.parameters),
                }
                for c in self.contacts
            ],
            "failure": None if self.failure is None else str(self.failure),
            "initial_state": None if self.initial_state is None else list(self.initial_state),
        }


def _column(value, what: str) -> sp.Matrix:
    try:
        column = sp.Matrix(value)
    except (TypeError, ValueError, sp.SympifyError):
        raise PlantError(f"{what} must be a sympy Matrix or a sequence of expressions") from None
    return column.reshape(len(column), 1)


def _check_contacts(contacts, states, symbols, rhs) -> tuple:
    names, forces = set(), []
    free = rhs.free_symbols
    for c in contacts:
        if not isinstance(c, Contact):
            raise PlantError(f"contacts must be synth.Contact, got {type(c).__name__}")
        if c.name in names:
            raise PlantError(f"two contacts are named {c.name!r}")
        names.add(c.name)
        if c.velocity not in states:
            raise PlantError(f"contact {c.name}: velocity {c.velocity} is not a state")
        if c.force in symbols:
            raise PlantError(
                f"contact {c.name}: force {c.force} is a state, input or parameter; "
                "it must be a symbol of its own"
            )
        if c.force not in free:
            raise PlantError(f"contact {c.name}: force {c.force} does not appear in rhs")
        if c.force in forces:
            raise PlantError(f"contacts share the force symbol {c.force}")
        forces.append(c.force)
    return tuple(forces)


def _check_failure(failure, states):
    if failure is None:
        return None
    if isinstance(failure, str):
        return parse_failure(failure, states)
    if not isinstance(failure, sp.logic.boolalg.Boolean) or failure in (sp.true, sp.false):
        raise PlantError(f"failure must be a sympy Boolean in the states, got {failure!r}")
    extra = failure.free_symbols - set(states)
    if extra:
        names = ", ".join(sorted(str(s) for s in extra))
        raise PlantError(f"failure uses symbols that are not states: {names}")
    return failure


_FUNCTIONS = {
    name: getattr(sp, name)
    for name in ("Abs", "sin", "cos", "tan", "exp", "log", "sqrt", "atan", "atan2", "Max", "Min")
}
_CONSTANTS = {"pi": sp.pi, "E": sp.E}
_BINARY = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
    ast.BitAnd: sp.And,
    ast.BitOr: sp.Or,
}
_COMPARE = {ast.Gt: sp.Gt, ast.GtE: sp.Ge, ast.Lt: sp.Lt, ast.LtE: sp.Le}


def failure_margin(failure) -> sp.Expr:
    """A function ``g(x)`` that is ``>= 0`` exactly where the Boolean ``failure`` holds (up to
    the boundary): the event function a simulator locates (``Abs(theta) > pi/2`` gives
    ``Abs(theta) - pi/2``).

    ``a > b`` and ``a >= b`` give ``a - b``, ``a < b`` and ``a <= b`` give ``b - a``; ``And``
    is the ``Min`` of its parts, ``Or`` the ``Max``, ``Not`` the negation.
    """
    if isinstance(failure, sp.Gt | sp.Ge):
        return failure.lhs - failure.rhs
    if isinstance(failure, sp.Lt | sp.Le):
        return failure.rhs - failure.lhs
    if isinstance(failure, sp.And):
        return sp.Min(*(failure_margin(a) for a in failure.args))
    if isinstance(failure, sp.Or):
        return sp.Max(*(failure_margin(a) for a in failure.args))
    if isinstance(failure, sp.Not):
        return -failure_margin(failure.args[0])
    raise PlantError(f"failure {failure} is not built from comparisons, &, | and ~")


def parse_failure(text: str, states: Sequence[sp.Symbol]):
    """The failure predicate ``text`` (as :meth:`Plant.facts` writes it) as a sympy Boolean.

    Reads Python syntax through :mod:`ast` without evaluating it: numbers, the state names,
    ``pi``, ``E``, ``+ - * / **``, comparisons, ``&``, ``|``, ``~`` and the functions
    ``Abs sin cos tan exp log sqrt atan atan2 Max Min``; anything else is a PlantError.
    """
    names = {str(s): s for s in states}

    def build(node):
        if isinstance(node, ast.Expression):
            return build(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            if isinstance(node.value, bool):
                raise PlantError(f"failure {text!r}: booleans are not allowed")
            return sp.sympify(node.value)
        if isinstance(node, ast.Name):
            if node.id in names:
                return names[node.id]
            if node.id in _CONSTANTS:
                return _CONSTANTS[node.id]
            raise PlantError(f"failure {text!r}: unknown name {node.id!r}")
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return _BINARY[type(node.op)](build(node.left), build(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            value = build(node.operand)
            return -value if isinstance(node.op, ast.USub) else value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Invert):
            return sp.Not(build(node.operand))
        if isinstance(node, ast.Compare) and all(type(op) in _COMPARE for op in node.ops):
            parts, left = [], build(node.left)
            for op, right_node in zip(node.ops, node.comparators, strict=True):
                right = build(right_node)
                parts.append(_COMPARE[type(op)](left, right))
                left = right
            return sp.And(*parts)
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in _FUNCTIONS
            and not node.keywords
        ):
            return _FUNCTIONS[node.func.id](*(build(a) for a in node.args))
        raise PlantError(f"failure {text!r}: unsupported syntax ({type(node).__name__})")

    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError:
        raise PlantError(f"failure {text!r} is not an expression") from None
    result = build(tree)
    if not isinstance(result, sp.logic.boolalg.Boolean) or result in (sp.true, sp.false):
        raise PlantError(f"failure {text!r} is not a condition on the states")
    return result
