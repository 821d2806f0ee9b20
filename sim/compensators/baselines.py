"""Model-based friction compensators and a model-free disturbance observer (section 5).

Each is a loop compensator for the hook of :mod:`sim.simulate` (``n_states``,
``initial_state``, ``measurement``, ``force``, ``derivative``); each sees the measured state
``x = [X, theta, Xdot, thetadot]`` only, never the plant's friction state ``z``.

- :class:`CoulombViscousFeedforward`: ``F_hat = Fc_hat sign(v) + Fv_hat v`` added to the input.
  ``sign`` is ``tanh(v / width)`` (width 1e-3 m/s by default): a discontinuous input cannot be
  integrated by LSODA, and a real drive has a finite slew rate.
- :class:`LuGreObserver`: Canudas de Wit, Olsson, Astrom & Lischinsky, "A new model for control
  of systems with friction", IEEE TAC 40(3), 1995, sec. V: an observer copy of the bristle
  dynamics driven by the measured velocity, ``z_hat' = v - |v| z_hat / g_hat(v)``, and the
  compensating force ``F_hat = sigma0_hat z_hat + sigma1_hat z_hat' + Fv_hat v``. (The paper's
  observer adds ``-k e`` with the tracking error for its Lyapunov proof; with ``k = 0`` it is
  the open-loop copy, exact with exact parameters and ``z_hat(0) = z(0)``.)
- :class:`DisturbanceObserver`: no friction model. The cart acceleration of the nominal plant
  (the generated dynamics with the design parameters) is ``a(x) + b(x) (u + d)``; the
  nonlinear disturbance observer of Chen, Ballance, Gawthrop & O'Reilly (IEEE TIE 47(4), 2000),
  ``d_hat = xi + L v``, ``xi' = -L (a(x) + b(x) (u_total + d_hat))``, gives
  ``d_hat' = L b(x) (d - d_hat)``: the total unknown force (friction, mass mismatch) tracked with
  bandwidth ``L b(x)`` rad/s. The force ``-d_hat`` cancels it; then ``xi' = -L (a + b u)`` with
  ``u`` the controller's command.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from sim.friction import LuGre
from sim.plant import Plant

__all__ = [
    "FF_WIDTH",
    "MAX_BANDWIDTH",
    "CoulombViscousFeedforward",
    "DisturbanceObserver",
    "LuGreObserver",
    "scaled_lugre",
]

#: ``tanh`` width of the feed-forward's ``sign(v)`` (m/s).
FF_WIDTH = 1e-3
#: Largest DOB bandwidth (rad/s): at 1e5 a 10 s run takes 11 s on the reference engine; from
#: 1e6 the observer's pole makes the run diverge numerically, and 1e300 never finishes.
MAX_BANDWIDTH = 1e5


def believed_factor(error: float) -> float:
    """``1 + error``: the factor a compensator's believed parameters carry (finite, > 0)."""
    k = 1.0 + float(error)
    if not (math.isfinite(k) and k > 0):
        raise ValueError(f"parameter error must be finite and > -1, got {error!r}")
    return k


def scaled_lugre(model: LuGre, error: float) -> LuGre:
    """The LuGre parameters a compensator believes: levels and gains times ``1 + error``.

    ``Fc, Fs, sigma0, sigma1, Fv`` are scaled together; the Stribeck velocity is kept.
    """
    k = believed_factor(error)
    return replace(
        model,
        Fc=model.Fc * k,
        Fs=model.Fs * k,
        sigma0=model.sigma0 * k,
        sigma1=model.sigma1 * k,
        Fv=model.Fv * k,
    )


class _Channels:
    """The plant channels a compensator works on, by index (:func:`sim.compensators.channels`
    resolves the plant's names): ``measure``, the state it measures (a contact's velocity),
    ``input``, the input its force acts on; both required, no plant's index is a default."""

    measure: int
    input: int

    def _channels(self, measure, input) -> None:
        self.measure, self.input = int(measure), int(input)


class _Stateless(_Channels):
    n_states = 0

    def initial_state(self) -> np.ndarray:
        """No states."""
        return np.zeros(0)

    def measurement(self, t, x, w):
        """The controller sees the true state."""
        return x

    def derivative(self, t, x, w, u) -> np.ndarray:
        """No states."""
        return np.zeros(0)


class CoulombViscousFeedforward(_Stateless):
    """Static feed-forward ``Fc_hat tanh(v / width) + Fv_hat v`` (module docstring)."""

    def __init__(self, Fc: float, Fv: float, width: float = FF_WIDTH, *,
                 measure: int, input: int):  # fmt: skip
        self.Fc, self.Fv, self.width = float(Fc), float(Fv), float(width)
        self._channels(measure, input)

    def force(self, t, x, w) -> float:
        """Estimated friction at the measured velocity, added to the input."""
        v = x[self.measure]
        return self.Fc * math.tanh(v / self.width) + self.Fv * v

    def describe(self) -> dict:
        """JSON-ready configuration."""
        return {"method": "coulomb-ff", "Fc": self.Fc, "Fv": self.Fv, "width": self.width}


class LuGreObserver(_Channels):
    """Observer-based LuGre compensation, Canudas de Wit et al. 1995 (module docstring).

    Parameters
    ----------
    model : the LuGre parameters the compensator believes (:func:`scaled_lugre`).
    z0 : initial observer state. measure, input : the velocity and input (:class:`_Channels`).
    """

    n_states = 1

    def __init__(self, model: LuGre, z0: float = 0.0, *, measure: int, input: int):
        self.model, self.z0 = model, float(z0)
        self._channels(measure, input)

    def initial_state(self) -> np.ndarray:
        """``z_hat(0)``."""
        return np.array([self.z0])

    def measurement(self, t, x, w):
        """The controller sees the true state."""
        return x

    def force(self, t, x, w) -> float:
        """``sigma0 z_hat + sigma1 z_hat' + Fv v``, eq. (4) on the observer state."""
        return float(self.model.force(x[self.measure], w[0]))

    def derivative(self, t, x, w, u) -> np.ndarray:
        """Eq. (5) driven by the measured velocity."""
        return np.array([float(self.model.state_derivative(x[self.measure], w[0]))])

    def describe(self) -> dict:
        """JSON-ready configuration."""
        return {"method": "lugre-observer", **self.model.__dict__, "z0": self.z0}


class DisturbanceObserver(_Channels):
    """Nonlinear disturbance observer on the nominal plant (module docstring).

    Parameters
    ----------
    nominal : :class:`sim.plant.Plant` with the design parameters (no friction).
    bandwidth : ``L b(0)`` (rad/s), the estimation bandwidth at the upright origin.
    measure, input : the velocity whose disturbance it estimates and the input its force
        acts on (:class:`_Channels`).
    """

    n_states = 1

    def __init__(self, nominal: Plant, bandwidth: float = 100.0, *,
                 measure: int, input: int):  # fmt: skip
        self._channels(measure, input)
        bandwidth = float(bandwidth)
        if not (math.isfinite(bandwidth) and 0 < bandwidth <= MAX_BANDWIDTH):
            raise ValueError(
                f"DOB bandwidth must be in (0, {MAX_BANDWIDTH:g}] rad/s (MAX_BANDWIDTH), "
                f"got {bandwidth!r}"
            )
        self.nominal, self.bandwidth = nominal, bandwidth
        zero, unit = np.zeros(nominal.facts.n), np.zeros(nominal.facts.m)
        unit[self.input] = 1.0
        b0 = (
            nominal.rhs(0.0, zero, unit)[self.measure]
            - nominal.rhs(0.0, zero, 0.0 * unit)[self.measure]
        )
        self.gain = bandwidth / b0

    @classmethod
    def from_setup(cls, setup, bandwidth: float = 100.0, **channels) -> DisturbanceObserver:
        """The observer on the design parameters of ``setup`` (:func:`sim.simulate.prepare`)."""
        params = setup.config["plant"]["design_parameters"]
        nominal = setup.plant.with_parameters(params)
        return cls(nominal, bandwidth, **channels)

    def initial_state(self) -> np.ndarray:
        """``xi(0) = -L v(0)``, so ``d_hat(0) = 0`` (set by :meth:`start`)."""
        return np.array([self._xi0])

    def start(self, x0) -> DisturbanceObserver:
        """Initialise for the initial state ``x0``; returns self."""
        self._xi0 = -self.gain * float(x0[self.measure])
        return self

    _xi0 = 0.0

    def estimate(self, x, w) -> float:
        """``d_hat = xi + L v``: the unknown force on the cart (N)."""
        return float(w[0] + self.gain * x[self.measure])

    def measurement(self, t, x, w):
        """The controller sees the true state."""
        return x

    def force(self, t, x, w) -> float:
        """``-d_hat``: cancels the estimated unknown force."""
        return -self.estimate(x, w)

    def derivative(self, t, x, w, u) -> np.ndarray:
        """``xi' = -L (a(x) + b(x) u)`` (the cancellation folded in)."""
        return np.array([-self.gain * self.nominal.rhs(t, x, u)[self.measure]])

    def describe(self) -> dict:
        """JSON-ready configuration."""
        return {"method": "dob", "bandwidth": self.bandwidth, "L": self.gain}
