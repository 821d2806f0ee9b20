"""Compensated closed-loop runs: identification experiment, compensator set-up, figures.

    from sim.compensators.experiment import compensate
    run = compensate("anc-signal", "lqr", x0=(0, 0.3488, 0, 0), t_final=120, q=(100, 1, 1, 1), r=1)
    run.physical_amplitude, run.signal_amplitude, run.result.x, run.signals

The ANC methods start with the paper's "one simple experiment" (:func:`identify`): the same
closed loop from the same initial state with and without friction; ``N = X_friction -
X_frictionless`` and its dominant frequencies after the transient. ``anc-force`` then checks
whether the remaining oscillation has moved to another frequency and, if so, re-identifies:
the frequencies of the residual are added and the run repeated (``max_reidentifications``).

Amplitudes: ``physical_amplitude`` is half the peak-to-peak of the true cart position ``X`` over
the part after ``transient`` (default half the run); ``signal_amplitude`` the same of the
modified position ``X + SNS`` the controller sees (``anc-signal`` only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from sim.compensators import METHODS, anc, baselines

__all__ = [
    "CompensationRun",
    "DEFAULT_GAMMA",
    "Identification",
    "METHODS",
    "build",
    "channels",
    "compensate",
    "half_peak_to_peak",
    "identify",
]

#: Adaptation gains: anc-signal tracks N with time constant 2 m^2 / Gamma = 0.2 s (n = 4);
#: anc-force adapts slowly against the loop (|G| ~ 0.1 m/N): with LQR Gamma = 200 fell, 5 and 20 did not.
DEFAULT_GAMMA = {"anc-signal": 50.0, "anc-force": 5.0}


def half_peak_to_peak(t, y, start: float) -> float:
    """``(max y - min y) / 2`` over ``t >= start``."""
    t, y = np.asarray(t), np.asarray(y)
    seg = y[t >= start]
    return float(0.5 * (seg.max() - seg.min())) if seg.size else math.nan


@dataclass(frozen=True)
class Identification:
    """The identification experiment: noise signal and its dominant frequencies (Fig. 11)."""

    t: np.ndarray
    noise: np.ndarray
    reference: np.ndarray
    with_friction: object
    pick: anc.FrequencyPick
    uncompensated_amplitude: float


def _transient(t_final: float, transient: float | None) -> float:
    transient = 0.5 * t_final if transient is None else float(transient)
    if not 0 <= transient < t_final:
        raise ValueError(f"transient must be in [0, t_final) = [0, {t_final:g}), got {transient}")
    return transient


#: Compensators that measure a position (the others a contact's velocity).
POSITION_METHODS = ("anc-signal", "anc-force")


def channels(method, setup, measure=None, input=None) -> tuple[int, int]:
    """``(measured state, input)`` indices of ``method``'s compensator on the loop ``setup``,
    from the plant's names: ``measure`` a state, default the first contact's velocity (for
    the ANC methods its position, the state whose rate it is); ``input`` an input, default the
    first. The SIPC's defaults are ``X`` (ANC) or ``Xdot``, and ``F``.

    Raises
    ------
    ValueError
        An unknown state or input, or no default (a plant with no contact, a contact velocity
        that is no position's rate): name it.
    """
    facts = setup.facts
    u = 0 if input is None else facts.input_index(str(input))
    if measure is not None:
        return facts.state_index(str(measure)), u
    if not facts.contacts:
        raise ValueError(f"{method}: plant {facts.name} has no contact; name the measured state")
    v = facts.contacts[0].velocity_index
    if method not in POSITION_METHODS:
        return v, u
    position = _contact_position(setup)
    if position is None:
        raise ValueError(
            f"{method}: no state of plant {facts.name} has the rate {facts.state_names[v]}; "
            "name the measured position"
        )
    return position, u


def _contact_position(setup) -> int | None:
    """The state whose rate is the first contact's velocity (:func:`sim.simulate.kinematic_rows`;
    the SIPC's ``X``), None for a plant with no contact or no such state."""
    from sim.simulate import kinematic_rows

    if not setup.facts.contacts:
        return None
    v = setup.facts.contacts[0].velocity_index
    return next((i for i, j in kinematic_rows(setup.plant).items() if j == v), None)


def _contact_model(setup, measure: int):
    """The friction model of the contact whose velocity is the state ``measure``."""
    for contact, model in zip(setup.facts.contacts, setup.frictions, strict=True):
        if contact.velocity_index == measure:
            return model
    raise ValueError(
        f"the measured state {setup.facts.state_names[measure]} is no contact's velocity "
        f"(contacts: {', '.join(c.velocity for c in setup.facts.contacts) or 'none'})"
    )


def _position(setup, method, measure, input) -> int:
    """The state whose amplitude a run reports: the ANC's measured position, else the first
    contact's position (:func:`_contact_position`; the SIPC's ``X``), else (a plant with no
    contact, or no position whose rate is its velocity) the state the compensator measures."""
    position = None if method in POSITION_METHODS else _contact_position(setup)
    return channels(method, setup, measure, input)[0] if position is None else position


def identify(controller, friction, x0, t_final, *, count=4, transient=None, measure=None,
             **options):  # fmt: skip
    """Run the loop with and without friction from ``x0``; ``N``, its frequencies (Fig. 11),
    on the state ``measure`` (an index or a name; default the first contact's position, the
    ANC's, :func:`channels`: the SIPC's cart position ``X``)."""
    from sim.simulate import prepare, simulate

    transient = _transient(float(t_final), transient)
    if int(count) != count or count < 1:
        raise ValueError(f"number of frequencies must be an integer >= 1, got {count!r}")
    if measure is None or isinstance(measure, str):
        setup = prepare(controller, friction, x0, t_final, **options)
        measure = channels("anc-signal", setup, measure, None)[0]
    rough = simulate(controller, friction, x0, t_final, **options)
    clean_friction = {c: "none" for c in friction} if isinstance(friction, dict) else "none"
    clean = simulate(controller, clean_friction, x0, t_final, **options)
    n = min(rough.t.size, clean.t.size)
    if rough.status != "ok" or clean.status != "ok":
        raise ValueError(
            f"identification experiment did not run to the end: with friction {rough.status}, "
            f"without {clean.status}"
        )
    t = rough.t[:n]
    noise = rough.x[:n, measure] - clean.x[:n, measure]
    from sim.metrics import limit_cycle

    period = limit_cycle(t, noise, transient).period
    window = t[-1] - transient
    if not (math.isfinite(period) and window >= anc.MIN_PERIODS * period):
        raise ValueError(
            f"run too short to resolve the spectrum: the {window:.3g} s window after the "
            f"transient holds fewer than {anc.MIN_PERIODS} periods of the noise signal "
            f"(period {'not measurable' if not math.isfinite(period) else f'{period:.3g} s'})"
        )
    pick = anc.pick_frequencies(t, noise, count, start=transient)
    amp = half_peak_to_peak(t, rough.x[:n, measure], transient)
    return Identification(t, noise, clean.x[:n, measure], rough, pick, amp)


def build(
    method,
    setup,
    *,
    identification=None,
    frequencies=None,
    gamma=None,
    error=0.0,
    bandwidth=100.0,
    feed_controller=True,
    measure=None,
    input=None,
):
    """The compensator object of ``method`` for the loop ``setup`` (:func:`sim.simulate.prepare`)
    on the state ``measure`` and the input ``input`` (names, :func:`channels`)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    if method == "none":
        return None
    at, u = channels(method, setup, measure, input)
    where = dict(measure=at, input=u)
    if method in ("anc-signal", "anc-force"):
        gamma = DEFAULT_GAMMA[method] if gamma is None else gamma
        freqs = identification.pick.frequencies if frequencies is None else frequencies
        est = anc.NormalizedGradientEstimator(freqs, gamma)
        ref = (identification.t, identification.reference)
        if method == "anc-signal":
            return anc.SignalCanceller(est, ref, feed_controller=feed_controller, **where)
        response = anc.closed_loop_response(setup, est.frequencies, **where)
        return anc.ForceCanceller(est, ref, response, **where)
    if method == "dob":
        return baselines.DisturbanceObserver.from_setup(setup, bandwidth, **where).start(setup.x0)
    model = _contact_model(setup, at)
    if method == "coulomb-ff":
        # needs only Fc and Fv: any model that has them (classic, exponential, LuGre)
        if not (hasattr(model, "Fc") and hasattr(model, "Fv")):
            raise ValueError(
                f"coulomb-ff needs the Coulomb and viscous levels Fc, Fv; friction is "
                f"{type(model).__name__}"
            )
        k = baselines.believed_factor(error)
        return baselines.CoulombViscousFeedforward(model.Fc * k, model.Fv * k, **where)
    from sim.friction import LuGre

    if not isinstance(model, LuGre):  # Dahl has sigma0 but no Fs, vs or sigma1
        raise ValueError(f"{method} needs the LuGre parameters; friction is {type(model).__name__}")
    return baselines.LuGreObserver(baselines.scaled_lugre(model, error), z0=setup.z0, **where)


@dataclass(frozen=True)
class CompensationRun:
    """One compensated run and the figures of section 4/5."""

    method: str
    controller: str
    result: object
    physical_amplitude: float
    signal_amplitude: float | None
    transient: float
    #: the state whose amplitude is reported (index): the ANC's measured position, else the
    #: first contact's position (the SIPC's X)
    position: int
    identification: Identification | None = None
    signals: dict = field(default_factory=dict)
    history: list = field(default_factory=list)
    options: dict = field(default_factory=dict)

    def metrics(self) -> dict:
        """``result.metrics`` plus the compensation figures (JSON-ready)."""
        out = dict(self.result.metrics)
        out.update(
            method=self.method,
            physical_amplitude=self.physical_amplitude,
            amplitude_window=[self.transient, float(self.result.t[-1])],
        )
        if self.signal_amplitude is not None:
            out["signal_amplitude"] = self.signal_amplitude
        if self.identification is not None:
            out["identification"] = {
                **self.identification.pick.to_dict(),
                "uncompensated_amplitude": self.identification.uncompensated_amplitude,
                "noise_amplitude": half_peak_to_peak(
                    self.identification.t, self.identification.noise, self.transient
                ),
            }
        if "residual" in self.signals:
            out["cancellation_residual"] = half_peak_to_peak(
                self.result.t, self.signals["residual"], self.transient
            )
        if self.history:
            out["reidentification"] = self.history
        out["compensator"] = self.options
        return out


def _signals(method, comp, result, ident):
    """Time series for the figures: N, SNS, modified position, theta_hat."""
    t = result.t
    out = {}
    if result.compensator is not None:
        out["compensator_force"] = result.compensator["force"]
    if method in ("anc-signal", "anc-force"):
        theta = result.compensator["states"]
        psi = comp.estimator.psi(t)
        est = np.einsum("ij,ij->i", theta, psi)
        ref = np.interp(t, ident.t, ident.reference)
        out["theta"] = theta
        out["noise"] = result.x[:, comp.measure] - ref
        if method == "anc-signal":
            out["sns"] = -est
            out["residual"] = out["noise"] + out["sns"]
            out["modified_position"] = result.x[:, comp.measure] + out["sns"]
    return out


def compensate(
    method,
    controller="lqr",
    friction="lugre",
    x0=None,
    t_final=120.0,
    *,
    count=4,
    gamma=None,
    error=0.0,
    bandwidth=100.0,
    transient=None,
    feed_controller=True,
    max_reidentifications=2,
    identification=None,
    measure=None,
    input=None,
    **options,
) -> CompensationRun:
    """Simulate ``controller`` on the plant with ``friction`` and the compensator ``method``.

    Parameters
    ----------
    method : one of :data:`METHODS`. count : number of ANC frequencies (>= 1).
    gamma : ANC adaptation gain ``Gamma > 0`` (default :data:`DEFAULT_GAMMA`).
    error : relative error of the believed friction parameters (coulomb-ff, lugre-observer).
    bandwidth : DOB bandwidth (rad/s). transient : start of the amplitude window (s).
    feed_controller : anc-signal, whether the controller sees the modified position.
    x0 : initial state (default the plant manifest's ``initial_state``, as ``sim run``).
    identification : reuse an :class:`Identification` (same loop and ``x0``).
    measure, input : the compensator's measured state and input by name (:func:`channels`;
    default the first contact's velocity, or its position for the ANC methods, and the
    first input). The amplitudes are those of the measured state (ANC) or of the first
    contact's position.
    options : as :func:`sim.simulate.simulate` (q, r, friction_params, ...).
    """
    from sim.simulate import prepare, run

    if method not in METHODS:
        raise ValueError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    if int(count) != count or count < 1:
        raise ValueError(f"number of frequencies must be an integer >= 1, got {count!r}")
    if gamma is not None and not (math.isfinite(float(gamma)) and float(gamma) > 0):
        raise ValueError(f"Gamma must be finite and > 0, got {gamma!r}")
    t_final = float(t_final)
    transient = _transient(t_final, transient)
    setup = prepare(controller, friction, x0, t_final, **options)
    position = _position(setup, method, measure, input)
    ident = identification
    if method in POSITION_METHODS and ident is None:
        ident = identify(controller, friction, x0, t_final, count=count, transient=transient,
                         measure=position, **options)  # fmt: skip
    kw = dict(
        identification=ident,
        gamma=gamma,
        error=error,
        bandwidth=bandwidth,
        feed_controller=feed_controller,
        measure=measure,
        input=input,
    )
    freqs = None if ident is None else ident.pick.frequencies
    history = []
    while True:
        comp = build(method, setup, frequencies=freqs, **kw)
        result = run(setup if comp is None else replace(setup, compensator=comp))
        if method != "anc-force" or result.status != "ok":
            break
        residual = result.x[:, position] - np.interp(result.t, ident.t, ident.reference)
        amp = half_peak_to_peak(result.t, residual, transient)
        step = {"frequencies": list(freqs), "physical_amplitude": amp}
        try:
            new = anc.pick_frequencies(result.t, residual, count, start=transient)
        except ValueError:
            new = None
        moved = (
            new is not None
            and amp > 1e-4
            and min(abs(new.frequencies[0] - f) for f in freqs) > 1.5 * new.resolution
        )
        step["residual_peak"] = None if new is None else new.frequencies[0]
        step["moved"] = bool(moved)
        history.append(step)
        if not moved or len(history) > max_reidentifications:
            break
        freqs = tuple(freqs) + tuple(
            f for f in new.frequencies if min(abs(f - g) for g in freqs) > 1.5 * new.resolution
        )
    x = result.x[:, position]
    signals = _signals(method, comp, result, ident)
    signal_amp = None
    if method == "anc-signal":
        signal_amp = half_peak_to_peak(result.t, signals["modified_position"], transient)
    describe = getattr(comp, "describe", None)
    opts = describe() if callable(describe) else {"method": method}
    if method in ("coulomb-ff", "lugre-observer"):
        opts["parameter_error"] = float(error)
    return CompensationRun(
        method=method,
        controller=str(controller),
        result=result,
        physical_amplitude=half_peak_to_peak(result.t, x, transient),
        signal_amplitude=signal_amp,
        transient=transient,
        position=position,
        identification=ident,
        signals=signals,
        history=history,
        options=opts,
    )
