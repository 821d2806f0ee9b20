"""The simulated plant: generated dynamics with contact forces, true parameters, inputs.

The plant is ``xdot = f(x, u, p, F)`` as ``synth`` generated it (``NAME_contacts``, see
:mod:`sim.artifacts`): ``x`` its states, ``u`` its inputs, ``p`` its parameters and ``F`` the
forces at its contacts (:mod:`sim.facts`), all in the order of the manifest. The inputs the
plant receives are

    u = sat(command) + d(t),

``command`` the controller's (plus any compensator's), ``sat`` an optional actuator limit
(one symmetric limit for every input, or one per input) and ``d`` an additive disturbance on
one named input (default the first). The true parameters may differ from the design ones:
given by name, or scaled by name (the SIPC robustness case of section 3C scales ``M1`` by 1.2
and ``M2`` by 1.1).

Engines: ``"c"`` calls the generated C through ctypes (compiled once into the cache), about
2.4 us per evaluation; ``"casadi"`` calls the serialized CasADi Function, about 30 us
(measured on the development machine). ``"auto"`` picks C when a compiler is available.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numpy as np

from sim.artifacts import ArtifactError, DynamicsArtifact, find_compiler, load_c_library

__all__ = [
    "Disturbance",
    "Plant",
    "Pulse",
    "resolve_engine",
    "true_parameters",
]

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def resolve_engine(engine: str) -> str:
    """``"c"`` or ``"casadi"``: ``"auto"`` means C if there is a compiler (:func:`find_compiler`)."""
    if engine == "auto":
        return "c" if find_compiler() else "casadi"
    if engine not in ("c", "casadi"):
        raise ValueError(f"unknown engine {engine!r}; expected auto, c or casadi")
    return engine


def build_backend(engine: str, make_c, make_casadi):
    """``(backend, object)``: the C backend if chosen and it builds, else CasADi.

    ``"auto"`` falls back to CasADi when the generated C does not compile (a broken ``$CC``);
    an explicit ``"c"`` reports the failure.
    """
    backend = resolve_engine(engine)
    if backend == "c":
        try:
            return "c", make_c()
        except ArtifactError:
            if engine != "auto":
                raise
    return "casadi", make_casadi()


def _positive(name: str, value) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return value


def true_parameters(facts, design=None, parameters=None, scales=None) -> dict[str, float]:
    """The simulated plant's parameters by name: ``design`` (the controller's design values,
    default the plant's defaults), replaced by ``parameters`` and multiplied by ``scales``,
    each a mapping from parameter names (``{"M1": 1.2}``).

    Raises
    ------
    ValueError
        A name the plant does not have (the message lists its parameters), or a value or
        scale that is not finite (a scale must also be > 0).
    """
    known = facts.parameter_names
    values = dict(facts.parameter_defaults)
    for name, value in dict(design or {}).items():
        if name in values:  # the viscous design's Fv is friction, not a plant parameter
            values[name] = float(value)
    for what, mapping in (("parameter", parameters), ("parameter scale", scales)):
        for name, value in dict(mapping or {}).items():
            if name not in values:
                raise ValueError(
                    f"unknown {what} {name!r} for plant {facts.name} "
                    f"(parameters: {', '.join(known) or 'none'})"
                )
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{what} {name} must be a number, got {value!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"{what} {name} must be finite, got {value!r}")
            if what == "parameter":
                values[name] = value
            else:
                values[name] = values[name] * _positive(f"parameter scale {name}", value)
    return values


@dataclass(frozen=True)
class Pulse:
    """An input ``amplitude`` (in the disturbed input's unit: N on the SIPC's cart) for
    ``start <= t < end`` (s)."""

    start: float
    end: float
    amplitude: float

    def __post_init__(self):
        values = (self.start, self.end, self.amplitude)
        if not all(math.isfinite(float(v)) for v in values):
            raise ValueError(f"pulse: values must be finite, got {values}")
        if not (self.start >= 0.0 and self.end > self.start):
            raise ValueError(
                f"pulse: need 0 <= start < end, got start={self.start}, end={self.end}"
            )


@dataclass(frozen=True)
class Disturbance:
    """Additive signal on the disturbed input, a sum of pulses (e.g. the paper's 1 N on the
    SIPC's cart from 4 s to 6 s)."""

    pulses: tuple[Pulse, ...] = ()

    @classmethod
    def parse(cls, text: str | None) -> Disturbance:
        """``"pulse:START:END:AMPLITUDE"``, several joined by ``+``; ``None``/``""``: none.

        Raises
        ------
        ValueError
            Malformed text.
        """
        if text is None or not str(text).strip():
            return cls()
        pulses = []
        for part in str(text).split("+"):
            fields = part.strip().split(":")
            if len(fields) != 4 or fields[0].strip().lower() != "pulse":
                raise ValueError(
                    f"disturbance: expected pulse:START:END:AMPLITUDE, got {part.strip()!r}"
                )
            try:
                start, end, amplitude = (float(f) for f in fields[1:])
            except ValueError:
                raise ValueError(
                    f"disturbance: START, END and AMPLITUDE must be numbers, got {part.strip()!r}"
                ) from None
            pulses.append(Pulse(start, end, amplitude))
        return cls(tuple(pulses))

    def __str__(self) -> str:
        return "+".join(f"pulse:{p.start!r}:{p.end!r}:{p.amplitude!r}" for p in self.pulses)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times where the force jumps: the integrator restarts there."""
        return tuple(sorted({t for p in self.pulses for t in (p.start, p.end)}))

    def __call__(self, t: float) -> float:
        return sum(p.amplitude for p in self.pulses if p.start <= t < p.end)

    def values(self, t) -> np.ndarray:
        """Vectorised :meth:`__call__`."""
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        for p in self.pulses:
            out += np.where((t >= p.start) & (t < p.end), p.amplitude, 0.0)
        return out


class _CDynamics:
    """``xdot = f(x, u, p, F)`` and ``g(x)`` through the generated C (ctypes)."""

    def __init__(self, artifact: DynamicsArtifact, p: np.ndarray):
        facts = artifact.facts
        lib = load_c_library([artifact.c_path], artifact.name)
        fn = getattr(lib, artifact.name)
        fn.argtypes = [_DOUBLE_P] * 5
        fn.restype = None
        failure = getattr(lib, artifact.failure_symbol)
        failure.argtypes = [_DOUBLE_P]
        failure.restype = ctypes.c_double
        self._fn, self._failure = fn, failure
        self._x = (ctypes.c_double * facts.n)()
        self._u = (ctypes.c_double * max(facts.m, 1))()
        self._p = (ctypes.c_double * max(p.size, 1))(*p)
        self._F = (ctypes.c_double * max(facts.k, 1))()
        self._out = (ctypes.c_double * facts.n)()
        self._k = facts.k

    def __call__(self, x, u, F) -> np.ndarray:
        self._x[:] = x
        self._u[: len(u)] = u
        if self._k:
            self._F[: self._k] = F
        self._fn(self._x, self._u, self._p, self._F, self._out)
        return np.array(self._out)

    def failure(self, x) -> float:
        self._x[:] = x
        return float(self._failure(self._x))


class _CasadiDynamics:
    """``xdot = f(x, u, p, F)`` and ``g(x)`` through the serialized CasADi Function."""

    def __init__(self, artifact: DynamicsArtifact, p: np.ndarray):
        import casadi

        self._f = casadi.Function.load(str(artifact.casadi_path))
        self._p = p
        self._m, self._k = artifact.facts.m, artifact.facts.k

    def __call__(self, x, u, F) -> np.ndarray:
        out = self._f.call([np.asarray(x, dtype=float), np.asarray(u, dtype=float), self._p, F])
        return np.asarray(out[0]).ravel()

    def failure(self, x) -> float:
        zeros_u, zeros_f = np.zeros(self._m), np.zeros(self._k)
        return float(self._f.call([np.asarray(x, dtype=float), zeros_u, self._p, zeros_f])[1])


def _limits(saturation, m: int):
    """Per-input actuator limits (None: no limit) from one number, a sequence of m, or None."""
    if saturation is None:
        return None
    if isinstance(saturation, int | float | np.number):
        return np.full(m, _positive("saturation", saturation))
    values = [_positive("saturation", v) for v in saturation]
    if len(values) != m:
        raise ValueError(
            f"saturation: expected one limit or {m} (one per input), got {len(values)}"
        )
    return np.array(values)


class Plant:
    """The generated plant with its true parameters, disturbance and actuator limits.

    Parameters
    ----------
    artifact : the generated dynamics (:func:`sim.artifacts.load_dynamics`), with its facts.
    parameters : true plant parameters by name (:func:`true_parameters`); missing names take
        the plant's defaults.
    disturbance : additive signal on the input ``disturbance_input`` (name, default the first).
    saturation : actuator limit, one for all inputs or one per input, or None.
    engine : ``"auto"``, ``"c"`` or ``"casadi"``.
    """

    def __init__(
        self,
        artifact: DynamicsArtifact,
        parameters: dict | None = None,
        *,
        disturbance: Disturbance | None = None,
        disturbance_input: str | None = None,
        saturation=None,
        engine: str = "auto",
    ):
        self.artifact = artifact
        self.facts = facts = artifact.facts
        self.parameters = true_parameters(facts, parameters)
        self.disturbance = disturbance or Disturbance()
        self.disturbance_input = (
            facts.input_names[0] if disturbance_input is None else (disturbance_input)
        )
        self._d_index = facts.input_index(self.disturbance_input) if facts.m else 0
        self._limits = _limits(saturation, facts.m)
        self.saturation = saturation
        p = np.array([self.parameters[n] for n in facts.parameter_names], dtype=float)
        self.engine, self._f = build_backend(
            engine, lambda: _CDynamics(artifact, p), lambda: _CasadiDynamics(artifact, p)
        )
        self._no_force = np.zeros(facts.k)

    def with_parameters(self, parameters: dict) -> Plant:
        """The same plant (backend, no disturbance or limit) with other true parameters."""
        return Plant(self.artifact, parameters, engine=self.engine)

    def rhs(self, t: float, x, u, F=None) -> np.ndarray:
        """``xdot = f(x, u, p, F)``: inputs ``u`` (a number for a single-input plant), contact
        forces ``F`` (default none)."""
        return self._f(x, np.atleast_1d(u), self._no_force if F is None else F)

    def failure_margin(self, x) -> float:
        """The generated failure margin ``g(x)`` (``>= 0``: the plant has failed)."""
        return self._f.failure(x)

    def actuator(self, u):
        """What the actuators deliver for the command ``u``: clipped to the limits."""
        u = np.atleast_1d(np.asarray(u, dtype=float))
        if self._limits is None:
            return u
        return np.clip(u, -self._limits, self._limits)

    def disturbance_vector(self, t: float) -> np.ndarray:
        """``d(t)`` on the disturbed input, zeros elsewhere."""
        d = np.zeros(self.facts.m)
        if self.disturbance.pulses:
            d[self._d_index] = self.disturbance(t)
        return d

    def input_force(self, t: float, u) -> np.ndarray:
        """The plant's inputs before friction: ``sat(u) + d(t)``."""
        return self.actuator(u) + self.disturbance_vector(t)
