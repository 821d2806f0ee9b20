"""Friction between cart and ground: every model of section 2B behind one interface.

Sign convention: ``v`` is the slider's velocity relative to the ground and ``F`` the friction
force *opposing* it, so the net horizontal force on the slider is ``u - F`` (eq. (1)).
Defaults are Table 2 of the paper (N, m, s).

Static models (``is_dynamic = False``, ``n_states = 0``) map velocity to force. Their map is
set-valued at ``v = 0`` (any force within ``±breakaway_force``); :meth:`slip_force` returns
``Fv * 0 + 0 = 0`` there, and true sticking is left to :mod:`sim.stick_slip`, which only needs
``breakaway_force`` and the sliding magnitude ``|F| - Fv |v|`` (:meth:`sliding_magnitude`).
``smoothed(width)`` replaces ``sign(v)`` by ``tanh(v / width)``: an explicit, named option,
never applied silently.

Dynamic models (``is_dynamic = True``, ``n_states = 1``) carry the bristle state ``z``:
``force(v, z)`` and ``state_derivative(v, z)``.

:func:`lugre_figures` reports the pre-sliding mode of a LuGre contact under a given mass and
the passivity condition of the velocity -> force map.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

__all__ = [
    "MODEL_NAMES",
    "Classic",
    "Dahl",
    "Exponential",
    "Karnopp",
    "LuGre",
    "LuGreFigures",
    "NoFriction",
    "from_name",
    "parameter_names",
    "physical_parameter_names",
    "resolve",
    "lugre_figures",
    "stribeck_curve",
]

# Table 2 of the paper.
_FV, _FC, _FS, _VS, _SIGMA0, _SIGMA1 = 3.0, 0.431, 0.844, 0.105, 121.0, 70.0


def stribeck_curve(v, Fc: float, Fs: float, vs: float):
    """Sliding magnitude ``Fc + (Fs - Fc) exp(-(v/vs)^2)``, the bracket of eqs. (3) and (6)."""
    v = np.asarray(v, dtype=float)
    return Fc + (Fs - Fc) * np.exp(-((v / vs) ** 2))


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def _check_finite(model) -> None:
    for f in dataclasses.fields(model):
        value = getattr(model, f.name)
        if value is not None:
            _check(
                math.isfinite(value),
                f"{type(model).__name__}: {f.name} must be finite, got {value!r}",
            )


def _check_nonnegative(model, *names: str) -> None:
    for name in names:
        value = getattr(model, name)
        _check(value >= 0.0, f"{type(model).__name__}: {name} must be >= 0, got {value!r}")


def _check_positive(model, *names: str) -> None:
    for name in names:
        value = getattr(model, name)
        _check(value > 0.0, f"{type(model).__name__}: {name} must be > 0, got {value!r}")


def _check_static_ge_coulomb(model) -> None:
    _check(
        model.Fs >= model.Fc,
        f"{type(model).__name__}: Fs must be >= Fc (static friction at least Coulomb), "
        f"got Fs={model.Fs!r} < Fc={model.Fc!r}",
    )


class _Static:
    """Shared behaviour of the static models (no internal state).

    What the integrator asks of every model (:mod:`sim.stick_slip`): ``sticks`` (true
    stick-slip modes: a set-valued force at rest), ``holds_in_band(v)`` (the force balances
    whatever else acts while ``|v|`` is in a band: Karnopp), ``n_states`` and
    :meth:`continuous_force`.
    """

    is_dynamic: ClassVar[bool] = False
    n_states: ClassVar[int] = 0
    #: Whether the unsmoothed model has a set-valued force at rest (Classic, Exponential).
    can_stick: ClassVar[bool] = False

    @property
    def sticks(self) -> bool:
        """True if the integrator must switch modes (stick, slip forward or backward); a
        contact with no breakaway force (pure viscous: Classic with ``Fc = 0``) is smooth."""
        return self.can_stick and not self.is_smoothed and self.breakaway_force > 0.0

    def holds_in_band(self, v) -> bool:
        """Whether the force at velocity ``v`` is the holding force (clipped): never here."""
        return False

    def continuous_force(self, v, z=None, holding=None):
        """The force of a model that does not switch modes: :meth:`slip_force` (``z`` and the
        ``holding`` force are not used)."""
        return self.slip_force(v)

    @property
    def is_smoothed(self) -> bool:
        """True if ``sign(v)`` is replaced by ``tanh(v / smoothing_width)``."""
        return getattr(self, "smoothing_width", None) is not None

    def _sign(self, v):
        width = getattr(self, "smoothing_width", None)
        return np.sign(v) if width is None else np.tanh(v / width)

    def slip_force(self, v):
        """Friction force while slipping at velocity ``v`` (vectorised); 0 at ``v = 0``."""
        v = np.asarray(v, dtype=float)
        return self.sliding_magnitude(v) * self._sign(v) + self.Fv * v

    def smoothed(self, width: float):
        """The same model with ``sign(v)`` replaced by ``tanh(v / width)`` (no sticking)."""
        return dataclasses.replace(self, smoothing_width=width)


@dataclass(frozen=True)
class NoFriction(_Static):
    """No friction: ``F = 0``."""

    Fv: ClassVar[float] = 0.0
    breakaway_force: ClassVar[float] = 0.0

    def sliding_magnitude(self, v):
        """Zero."""
        return np.zeros_like(np.asarray(v, dtype=float))

    def smoothed(self, width: float):
        """Itself: there is no sign function to smooth."""
        return self


@dataclass(frozen=True)
class Classic(_Static):
    """Coulomb plus viscous friction, eq. (2): ``F = Fc sign(v) + Fv v``.

    Parameters
    ----------
    Fc : Coulomb level (N). Fv : viscous coefficient (N s/m).
    smoothing_width : if set, ``sign(v)`` becomes ``tanh(v / smoothing_width)`` (m/s).
    """

    Fc: float = _FC
    Fv: float = _FV
    smoothing_width: float | None = None
    can_stick: ClassVar[bool] = True

    def __post_init__(self):
        _check_finite(self)
        _check_nonnegative(self, "Fc", "Fv")
        if self.smoothing_width is not None:
            _check_positive(self, "smoothing_width")

    @property
    def breakaway_force(self) -> float:
        """Largest force the contact holds at rest: ``Fc``."""
        return self.Fc

    def sliding_magnitude(self, v):
        """``|F| - Fv |v|`` while slipping: the constant ``Fc``."""
        return np.full_like(np.asarray(v, dtype=float), self.Fc)


@dataclass(frozen=True)
class Exponential(_Static):
    """Stribeck (exponential) friction, eq. (3).

    ``F = (Fc + (Fs - Fc) exp(-(v/vs)^2)) sign(v) + Fv v``.

    Parameters
    ----------
    Fc, Fs : Coulomb and static levels (N), ``Fs >= Fc``. vs : Stribeck velocity (m/s).
    Fv : viscous coefficient (N s/m). smoothing_width : see :class:`Classic`.
    """

    Fc: float = _FC
    Fs: float = _FS
    vs: float = _VS
    Fv: float = _FV
    smoothing_width: float | None = None
    can_stick: ClassVar[bool] = True

    def __post_init__(self):
        _check_finite(self)
        _check_nonnegative(self, "Fc", "Fs", "Fv")
        _check_positive(self, "vs")
        _check_static_ge_coulomb(self)
        if self.smoothing_width is not None:
            _check_positive(self, "smoothing_width")

    @property
    def breakaway_force(self) -> float:
        """Largest force the contact holds at rest: ``Fs``."""
        return self.Fs

    def sliding_magnitude(self, v):
        """``|F| - Fv |v|`` while slipping: the Stribeck curve."""
        return stribeck_curve(v, self.Fc, self.Fs, self.vs)


@dataclass(frozen=True)
class Karnopp(_Static):
    """Karnopp's stick band (Karnopp 1985; Olsson 1996, sec. 2.3).

    Outside the band ``|v| >= dv`` the force is Coulomb plus viscous, ``Fc sign(v) + Fv v``.
    Inside it the force balances whatever else acts on the slider, clipped to ``±Fs``:
    :meth:`band_force`. Inside the band the acceleration is zero while the applied force is
    below ``Fs``, so the velocity is held (not zeroed) there: the known price of the model.

    Parameters
    ----------
    Fc, Fs : Coulomb and static levels (N), ``Fs >= Fc``. Fv : viscous coefficient (N s/m).
    dv : half-width of the stick band (m/s).
    """

    Fc: float = _FC
    Fs: float = _FS
    Fv: float = _FV
    dv: float = 1e-4

    def __post_init__(self):
        _check_finite(self)
        _check_nonnegative(self, "Fc", "Fs", "Fv")
        _check_positive(self, "dv")
        _check_static_ge_coulomb(self)

    @property
    def breakaway_force(self) -> float:
        """Largest force the contact holds inside the band: ``Fs``."""
        return self.Fs

    def sliding_magnitude(self, v):
        """``|F| - Fv |v|`` outside the band: ``Fc``."""
        return np.full_like(np.asarray(v, dtype=float), self.Fc)

    def band_force(self, v, sticking_force):
        """Karnopp force given the force that would hold the slider (``u + a/b``).

        ``clip(sticking_force, -Fs, Fs)`` for ``|v| < dv``, :meth:`slip_force` otherwise.
        """
        v = np.asarray(v, dtype=float)
        inside = np.clip(sticking_force, -self.Fs, self.Fs)
        return np.where(np.abs(v) < self.dv, inside, self.slip_force(v))

    def holds_in_band(self, v) -> bool:
        """``|v| < dv``: inside the band the force is the clipped holding force."""
        return abs(float(v)) < self.dv

    def continuous_force(self, v, z=None, holding=None):
        """:meth:`band_force` given the ``holding`` force (0 if not given)."""
        return self.band_force(v, 0.0 if holding is None else holding)

    def smoothed(self, width: float):
        """Not defined: the band already removes the discontinuity at ``v = 0``."""
        raise ValueError("Karnopp: smoothing is not defined; the stick band plays its role")


class _Dynamic:
    """Shared behaviour of the dynamic (single-state) models."""

    is_dynamic: ClassVar[bool] = True
    n_states: ClassVar[int] = 1
    is_smoothed: ClassVar[bool] = False
    sticks: ClassVar[bool] = False

    def holds_in_band(self, v) -> bool:
        """Never: the bristle state carries the force at rest."""
        return False

    def continuous_force(self, v, z, holding=None):
        """:meth:`force` at the bristle state ``z``."""
        return self.force(v, z)

    def smoothed(self, width: float):
        """Not defined: dynamic models are already continuous at ``v = 0``."""
        raise ValueError(f"{type(self).__name__}: smoothing applies to static models only")


@dataclass(frozen=True)
class LuGre(_Dynamic):
    """LuGre bristle model, eqs. (4)-(6).

    ``F = sigma0 z + sigma1 zdot + Fv v``, ``zdot = v - |v| z / g(v)``,
    ``g(v) = (Fc + (Fs - Fc) exp(-(v/vs)^2)) / sigma0``.

    Parameters
    ----------
    Fc, Fs : Coulomb and static levels (N), ``0 < Fc <= Fs``. vs : Stribeck velocity (m/s).
    sigma0 : bristle stiffness (N/m). sigma1 : bristle damping (N s/m).
    Fv : viscous coefficient (N s/m), ``sigma2`` in the LuGre literature.
    """

    Fc: float = _FC
    Fs: float = _FS
    vs: float = _VS
    sigma0: float = _SIGMA0
    sigma1: float = _SIGMA1
    Fv: float = _FV

    def __post_init__(self):
        _check_finite(self)
        _check_nonnegative(self, "Fs", "sigma1", "Fv")
        _check_positive(self, "Fc", "sigma0", "vs")
        _check_static_ge_coulomb(self)

    @property
    def breakaway_force(self) -> float:
        """Steady-state force at vanishing velocity: ``Fs``."""
        return self.Fs

    def g(self, v):
        """Eq. (6): ``g(v)``, the steady-state bristle deflection at velocity ``v`` (m)."""
        return stribeck_curve(v, self.Fc, self.Fs, self.vs) / self.sigma0

    def state_derivative(self, v, z):
        """Eq. (5): ``zdot = v - |v| z / g(v)``."""
        v = np.asarray(v, dtype=float)
        return v - np.abs(v) * z / self.g(v)

    def force(self, v, z):
        """Eq. (4): ``F = sigma0 z + sigma1 zdot + Fv v``."""
        v = np.asarray(v, dtype=float)
        return self.sigma0 * z + self.sigma1 * self.state_derivative(v, z) + self.Fv * v

    def steady_state_force(self, v):
        """Force at constant velocity (``zdot = 0``): ``sigma0 g(v) sign(v) + Fv v``."""
        v = np.asarray(v, dtype=float)
        return self.sigma0 * self.g(v) * np.sign(v) + self.Fv * v


@dataclass(frozen=True)
class Dahl(_Dynamic):
    """Dahl model (exponent 1): ``F = sigma0 z + Fv v``, ``zdot = v (1 - sigma0 z sign(v) / Fc)``.

    Parameters
    ----------
    Fc : Coulomb level (N), > 0. sigma0 : rest stiffness (N/m). Fv : viscous coefficient.
    """

    Fc: float = _FC
    sigma0: float = _SIGMA0
    Fv: float = _FV

    def __post_init__(self):
        _check_finite(self)
        _check_nonnegative(self, "Fv")
        _check_positive(self, "Fc", "sigma0")

    @property
    def breakaway_force(self) -> float:
        """Steady-state force at vanishing velocity: ``Fc`` (Dahl has no stiction peak)."""
        return self.Fc

    def state_derivative(self, v, z):
        """``zdot = v (1 - sigma0 z sign(v) / Fc)``."""
        v = np.asarray(v, dtype=float)
        return v * (1.0 - self.sigma0 * z * np.sign(v) / self.Fc)

    def force(self, v, z):
        """``F = sigma0 z + Fv v``."""
        return self.sigma0 * z + self.Fv * np.asarray(v, dtype=float)

    def steady_state_force(self, v):
        """Force at constant velocity: ``Fc sign(v) + Fv v``."""
        v = np.asarray(v, dtype=float)
        return self.Fc * np.sign(v) + self.Fv * v


_MODELS = {
    "none": NoFriction,
    "classic": Classic,
    "exponential": Exponential,
    "lugre": LuGre,
    "dahl": Dahl,
    "karnopp": Karnopp,
}

#: Names accepted by :func:`from_name`.
MODEL_NAMES = tuple(_MODELS)


def parameter_names(name: str) -> tuple[str, ...]:
    """The parameter names of the model ``name`` (``("Fc", "Fv", ...)``).

    Raises
    ------
    ValueError
        Unknown name.
    """
    key = str(name).strip().lower()
    if key not in _MODELS:
        raise ValueError(
            f"unknown friction model {name!r}; expected one of: {', '.join(MODEL_NAMES)}"
        )
    return tuple(f.name for f in dataclasses.fields(_MODELS[key]))


#: Numerical widths of a model (the tanh smoothing, Karnopp's stick band), not a contact's
#: physics: their defaults hold at any contact.
_NUMERICAL = frozenset({"smoothing_width", "dv"})


def physical_parameter_names(name: str) -> tuple[str, ...]:
    """The parameters of model ``name`` that describe a contact (forces, coefficients, the
    Stribeck velocity, bristle stiffness): :func:`parameter_names` less the numerical widths.
    Their Table 2 defaults are the paper's cart's, in N; at another plant's contact they must
    come from the contact or the user (:func:`sim.simulate.simulate`)."""
    return tuple(p for p in parameter_names(name) if p not in _NUMERICAL)


def from_name(name: str, **overrides):
    """Friction model by name (``none|classic|exponential|lugre|dahl|karnopp``).

    Parameters not given in ``overrides`` take the Table 2 defaults.

    Raises
    ------
    ValueError
        Unknown name, unknown parameter, or invalid parameter value.
    """
    key = str(name).strip().lower()
    if key not in _MODELS:
        raise ValueError(
            f"unknown friction model {name!r}; expected one of: {', '.join(MODEL_NAMES)}"
        )
    cls = _MODELS[key]
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        allowed = ", ".join(sorted(known)) or "none"
        raise ValueError(
            f"friction model {key!r} has no parameter {', '.join(unknown)}; "
            f"its parameters are: {allowed}"
        )
    return cls(**overrides)


@dataclass(frozen=True)
class LuGreFigures:
    """Pre-sliding and passivity figures of a LuGre contact acting on a mass.

    Attributes
    ----------
    mass : kg.
    natural_frequency : ``sqrt(sigma0 / m)`` (rad/s), the pre-sliding (bristle) mode.
    damping_ratio : ``sigma1 / (2 sqrt(sigma0 m))``, bristle damping only.
    damping_ratio_with_viscous : ``(sigma1 + Fv) / (2 sqrt(sigma0 m))``.
    presliding_eigenvalues : roots of ``m s^2 + (sigma1 + Fv) s + sigma0`` (1/s), fast first.
    fastest_time_constant : ``1 / max |eigenvalue|`` (s).
    stiffness_ratio : ratio of the fast to the slow pre-sliding eigenvalue magnitudes.
    bristle_rate : sliding-regime relaxation rate of ``z``, ``sigma0 |v| / (sigma0 g(v))``,
        at ``reference_velocity`` (1/s); it grows without bound with ``|v|``.
    reference_velocity : m/s.
    passivity_bound : ``Fv Fc / (Fs - Fc)`` (N s/m), ``inf`` when ``Fs == Fc``.
    is_passive : ``sigma1 <= passivity_bound``.
    """

    mass: float
    natural_frequency: float
    damping_ratio: float
    damping_ratio_with_viscous: float
    presliding_eigenvalues: tuple
    fastest_time_constant: float
    stiffness_ratio: float
    bristle_rate: float
    reference_velocity: float
    passivity_bound: float
    is_passive: bool


def resolve(friction, params=None):
    """A friction model given by name (with ``params`` overriding Table 2, see
    :func:`from_name`) or as an instance (then ``params`` must be empty).

    Raises
    ------
    ValueError
        As :func:`from_name`, or parameters given with an instance.
    """
    if isinstance(friction, str):
        return from_name(friction, **dict(params or {}))
    if not isinstance(friction, _Static | _Dynamic):  # None, a number, ...: say what is known
        raise ValueError(
            f"friction must be a model name ({', '.join(MODEL_NAMES)}) or a sim.friction "
            f"model, got {friction!r:.60}"
        )
    if params:
        raise ValueError("friction_params apply to a friction model given by name")
    return friction


def lugre_figures(
    model: LuGre | None = None, *, mass: float, reference_velocity: float = 0.5
) -> LuGreFigures:
    """Stiffness and passivity figures of ``model`` (Table 2 by default) acting on ``mass``.

    Pre-sliding (``|v|`` small, ``z`` small): ``zdot ~ v``, so ``F ~ sigma0 x + (sigma1 + Fv)
    xdot`` and the slider is a mass-spring-damper ``m xdd + (sigma1 + Fv) xd + sigma0 x = 0``.

    Passivity of ``v -> F``: Barabanov & Ortega, "Necessary and sufficient conditions for
    passivity of the LuGre friction model", IEEE TAC 45(4), 2000, give (in the notation here,
    ``sigma2 = Fv``) ``sigma1 <= sigma2 Fc / (Fs - Fc)``, i.e. bristle damping is tolerated
    only up to the viscous damping times ``min g / (max g - min g)``. This is implemented as
    recalled, not copied from the paper; it agrees with the energy balance of a cycle that
    reloads ``z`` to ``Fs / sigma0`` slowly and releases it at speed ``V``: the ``sigma1 zdot``
    term returns ``~ sigma1 V (Fs - Fc) / sigma0`` while viscous friction dissipates ``~ Fv V
    Fc / sigma0`` per unit release length. ``tests/test_friction.py`` simulates such cycles
    and finds energy returned at 1.05 times the bound and none at 0.95 times it: the
    bound's location is checked (necessity); its sufficiency rests on the paper.

    Parameters
    ----------
    model : LuGre, optional (default Table 2). mass : kg, the mass the contact acts on (no
    default: a plant's, e.g. the SIPC's cart ``M1``, :func:`hjb_paper.names.cart_mass`).
    reference_velocity : m/s, where the sliding-regime bristle rate is evaluated.
    """
    model = LuGre() if model is None else model
    _check(mass > 0.0, f"lugre_figures: mass must be > 0, got {mass!r}")
    s0, s1, fv = model.sigma0, model.sigma1, model.Fv
    wn = math.sqrt(s0 / mass)
    scale = 2.0 * math.sqrt(s0 * mass)
    eig = np.roots([mass, s1 + fv, s0])
    eig = tuple(sorted(eig.tolist(), key=lambda e: -abs(e)))
    fast, slow = abs(eig[0]), abs(eig[-1])
    v = abs(reference_velocity)
    rate = float(v / model.g(v)) if v > 0 else 0.0
    gap = model.Fs - model.Fc
    bound = math.inf if gap == 0.0 else fv * model.Fc / gap
    return LuGreFigures(
        mass=mass,
        natural_frequency=wn,
        damping_ratio=s1 / scale,
        damping_ratio_with_viscous=(s1 + fv) / scale,
        presliding_eigenvalues=eig,
        fastest_time_constant=1.0 / fast,
        stiffness_ratio=fast / slow,
        bristle_rate=rate,
        reference_velocity=v,
        passivity_bound=bound,
        is_passive=bool(s1 <= bound),
    )
