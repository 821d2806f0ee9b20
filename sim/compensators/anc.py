"""Adaptive noise cancellation (ANC) of the friction limit cycle, section 4 of the paper.

The noise signal ``N(t)`` is the cart position with friction minus the cart position without
friction from the same initial state (:func:`sim.compensators.experiment.identify`). Its
dominant frequencies come from the Hann-windowed FFT (:func:`pick_frequencies`, built on
:func:`sim.metrics.spectral_peaks`); the amplitudes and phases are estimated online by the
normalized gradient law of eq. (26) on the static parametric model of eqs. (23)-(25):

    Z = N = theta*' psi,   psi = [sin w1 t, cos w1 t, sin w2 t, cos w2 t, ...]      (24)
    theta_hat' = Gamma eps psi,   eps = (Z - theta_hat' psi) / m^2,   m^2 = 1 + psi' psi   (26)

(Ioannou & Fidan, *Adaptive Control Tutorial*, SIAM 2006, sec. 3.6). Eq. (21) of the paper writes
``sin w1`` twice; eq. (24) shows the intended ``sin w1 t, cos w1 t`` pairs, used here.

Convention for eq. (22): the pair ``(a_i, b_i)`` multiplying ``(sin w_i t, cos w_i t)`` is
``a_i sin w_i t + b_i cos w_i t = A_i sin(w_i t + phi_i)`` (eq. (20)) with ``a_i = A_i cos phi_i``,
``b_i = A_i sin phi_i``. The paper's eq. (22) swaps sin and cos (``alpha_1 = A_1 sin phi_1``
multiplies ``sin w_1 t``), which would give ``A cos(w t - phi)``, not eq. (20).

Two ways of applying the estimate (NOTES.md: Fig. 10 is missing), both loop compensators for
:func:`sim.simulate.simulate` (its compensator hook):

- :class:`SignalCanceller` (``anc-signal``): ``SNS = -theta_hat' psi`` is added to the measured
  cart position the controller sees, the paper's "modified position" (Fig. 13).
- :class:`ForceCanceller` (``anc-force``): a force ``-theta_hat' psi`` at the identified
  frequencies is added to the plant input; the adaptation uses the regressor filtered by the
  closed loop's frequency response from force to cart position (filtered-x LMS; Widrow &
  Stearns, *Adaptive Signal Processing*, 1985, ch. 11; Kuo & Morgan 1996).

Both see only measured signals: the cart position ``X`` and the recorded frictionless
reference ``X_ref(t)`` of the identification experiment, never the friction state ``z``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.atomic import SIMULATION
from sim.defaults import MAX_FREQUENCIES
from sim.metrics import spectral_peaks

__all__ = [
    "ForceCanceller",
    "FrequencyPick",
    "NormalizedGradientEstimator",
    "SignalCanceller",
    "amplitudes_phases",
    "closed_loop_response",
    "normalized_gradient_rate",
    "pick_frequencies",
    "regressor",
]

#: Smallest number of fundamental periods the analysed window must hold.
MIN_PERIODS = 4


def regressor(t, frequencies) -> np.ndarray:
    """Eq. (24): ``psi(t) = [sin w1 t, cos w1 t, sin w2 t, cos w2 t, ...]``, ``w = 2 pi f``.

    ``t`` scalar gives ``(2n,)``; an array of times gives ``(len(t), 2n)``.
    """
    w = 2.0 * np.pi * np.asarray(frequencies, dtype=float)
    phase = np.multiply.outer(np.asarray(t, dtype=float), w)
    out = np.stack([np.sin(phase), np.cos(phase)], axis=-1)
    return out.reshape(*phase.shape[:-1], 2 * w.size)


def normalized_gradient_rate(theta, z, psi, gamma) -> np.ndarray:
    """Normalized gradient law, eq. (26): theta_dot = Gamma * eps * psi.

    ``eps = (z - theta' psi) / m^2``, ``m^2 = 1 + psi' psi``; ``gamma`` a scalar or a
    symmetric positive definite matrix.
    """
    theta, psi = np.asarray(theta, dtype=float), np.asarray(psi, dtype=float)
    eps = (z - theta @ psi) / (1.0 + psi @ psi)
    return np.asarray(gamma, dtype=float) @ (eps * psi) if np.ndim(gamma) else gamma * eps * psi


def amplitudes_phases(theta) -> tuple[np.ndarray, np.ndarray]:
    """``(A_i, phi_i)`` of eq. (20) from ``theta = [a1, b1, a2, b2, ...]`` (module docstring).

    Works along the last axis, so a history ``(N, 2n)`` gives ``(N, n)`` arrays.
    """
    theta = np.asarray(theta, dtype=float)
    a, b = theta[..., 0::2], theta[..., 1::2]
    return np.hypot(a, b), np.arctan2(b, a)


@dataclass(frozen=True)
class FrequencyPick:
    """Dominant frequencies of a signal (Hz), strongest first, with how they were found.

    ``resolution`` is the FFT bin spacing ``1 / T_window`` (Hz); ``window`` the analysed
    interval (s); ``amplitudes`` the Hann-corrected peak amplitudes.
    """

    frequencies: tuple[float, ...]
    amplitudes: tuple[float, ...]
    resolution: float
    window: tuple[float, float]

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {
            "frequencies": list(self.frequencies),
            "amplitudes": list(self.amplitudes),
            "resolution": self.resolution,
            "window": list(self.window),
            "method": "Hann window, distinct peaks without leakage neighbours "
            "(sim.metrics.spectral_peaks)",
        }


def pick_frequencies(t, y, count: int = 4, *, start: float | None = None) -> FrequencyPick:
    """The ``count`` strongest distinct spectral peaks of ``y`` after ``start`` (section 4B).

    A periodic limit cycle gives its fundamental and harmonics. Resolution ``1 / (t_end -
    start)``; peaks are refined between bins.

    Raises
    ------
    ValueError
        ``count < 1``, or the window is too short to resolve the spectrum: no peak, or a
        picked one lies fewer than ``MIN_PERIODS`` bins from 0 Hz (fewer than that many of
        its periods in the window).
    """
    if int(count) != count or not 1 <= count <= MAX_FREQUENCIES:
        raise ValueError(
            f"number of frequencies must be an integer from 1 to {MAX_FREQUENCIES} "
            f"(MAX_FREQUENCIES), got {count!r}"
        )
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    start = float(t[0]) if start is None else float(start)
    keep = t >= start
    if keep.sum() < 16:
        raise ValueError(
            f"run too short to resolve the spectrum: {keep.sum()} samples after {start:g} s"
        )
    peaks = spectral_peaks(t[keep], y[keep], int(count))
    window = (float(t[keep][0]), float(t[keep][-1]))
    if not peaks.frequencies or min(peaks.frequencies) / peaks.resolution < MIN_PERIODS:
        raise ValueError(
            f"run too short to resolve the spectrum: a {window[1] - window[0]:.3g} s window "
            f"(resolution {peaks.resolution:.3g} Hz) holds fewer than {MIN_PERIODS} periods "
            "of any peak"
        )
    # 6 significant digits (sim.atomic.SIMULATION): far finer than the window's resolution,
    # and the picked frequencies, which the run then uses and records, no longer carry the
    # last bits of the simulation (another libm path moved them by ~1e-15)
    frequencies = tuple(SIMULATION(f) for f in peaks.frequencies)
    return FrequencyPick(frequencies, peaks.amplitudes, peaks.resolution, window)


class NormalizedGradientEstimator:
    """Online estimator of ``theta*`` in ``Z = theta*' psi(t)`` (eqs. (23)-(26)).

    Its state ``theta_hat`` lives in the simulation (:meth:`rate` is its derivative); for a
    recorded signal :meth:`run` integrates it offline.

    Parameters
    ----------
    frequencies : identified frequencies (Hz). gamma : adaptation gain ``Gamma > 0`` (scalar,
        ``Gamma = gamma I``).
    """

    def __init__(self, frequencies, gamma: float):
        frequencies = tuple(float(f) for f in frequencies)
        if not frequencies:
            raise ValueError("number of frequencies must be >= 1")
        if not all(math.isfinite(f) and f > 0 for f in frequencies):
            raise ValueError(f"frequencies must be finite and > 0, got {frequencies}")
        gamma = float(gamma)
        if not (math.isfinite(gamma) and gamma > 0):
            raise ValueError(f"Gamma must be finite and > 0, got {gamma!r}")
        self.frequencies, self.gamma = frequencies, gamma

    @property
    def n_parameters(self) -> int:
        """``2 n``: a sine and a cosine weight per frequency."""
        return 2 * len(self.frequencies)

    def psi(self, t) -> np.ndarray:
        """Regressor of eq. (24)."""
        return regressor(t, self.frequencies)

    def estimate(self, t, theta) -> float:
        """``Z_hat = theta_hat' psi(t)``, eq. (25)."""
        return float(np.asarray(theta) @ self.psi(t))

    def rate(self, t, z, theta) -> np.ndarray:
        """Normalized gradient law, eq. (26): theta_dot = Gamma * eps * psi."""
        return normalized_gradient_rate(theta, z, self.psi(t), self.gamma)

    def run(self, t, z, theta0=None, *, rtol=1e-9, atol=1e-12) -> np.ndarray:
        """``theta_hat`` at times ``t`` driven by the samples ``z`` (linear interpolation)."""
        from scipy.integrate import solve_ivp

        t, z = np.asarray(t, dtype=float), np.asarray(z, dtype=float)
        theta0 = np.zeros(self.n_parameters) if theta0 is None else np.asarray(theta0, float)
        sol = solve_ivp(
            lambda s, th: self.rate(s, np.interp(s, t, z), th),
            (t[0], t[-1]),
            theta0,
            t_eval=t,
            rtol=rtol,
            atol=atol,
            max_step=float(np.min(np.diff(t))) * 4 if t.size > 1 else np.inf,
        )
        return sol.y.T


class _Reference:
    """The recorded frictionless response ``X_ref(t)`` of the identification experiment."""

    def __init__(self, t, x):
        self.t, self.x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)

    def __call__(self, t: float) -> float:
        return float(np.interp(t, self.t, self.x, right=self.x[-1]))


class SignalCanceller:
    """``anc-signal``: ``SNS = -theta_hat' psi`` added to the cart position the controller sees.

    Compensator (see :mod:`sim.simulate`): states ``theta_hat``; the estimator's target is
    ``Z = N = X - X_ref(t)`` with the physical, measured ``X``. The controller sees the
    modified position ``X + SNS``; nothing is added to the plant input.

    Parameters
    ----------
    estimator : :class:`NormalizedGradientEstimator`. reference : ``(t, X_ref)`` of the
        frictionless run. feed_controller : if False, the modified position is only formed
        and reported (the controller sees ``X``): the purely signal-level reading.
    measure : index of the measured position (:func:`sim.compensators.experiment.channels`).
    input : index of the plant input its force acts on (it has none: for the hook's record).
    """

    def __init__(self, estimator: NormalizedGradientEstimator, reference, *, feed_controller=True,
                 measure: int, input: int):  # fmt: skip
        self.estimator = estimator
        self.reference = _Reference(*reference)
        self.feed_controller = bool(feed_controller)
        self.n_states = estimator.n_parameters
        self.measure, self.input = int(measure), int(input)

    def initial_state(self) -> np.ndarray:
        """``theta_hat(0) = 0``."""
        return np.zeros(self.n_states)

    def sns(self, t, w) -> float:
        """Spurious noise signal ``SNS = -theta_hat' psi(t)``."""
        return -self.estimator.estimate(t, w)

    def measurement(self, t, x, w):
        """The state the controller sees: cart position replaced by the modified position."""
        if not self.feed_controller:
            return x
        seen = np.array(x, dtype=float)
        seen[self.measure] += self.sns(t, w)
        return seen

    def force(self, t, x, w) -> float:
        """No force: this reading acts on the signal only."""
        return 0.0

    def derivative(self, t, x, w, u) -> np.ndarray:
        """Eq. (26) on ``Z = X - X_ref(t)``."""
        return self.estimator.rate(t, x[self.measure] - self.reference(t), w)

    def describe(self) -> dict:
        """JSON-ready configuration."""
        return {
            "method": "anc-signal",
            "frequencies": list(self.estimator.frequencies),
            "gamma": self.estimator.gamma,
            "feed_controller": self.feed_controller,
        }


def closed_loop_response(setup, frequencies, *, measure: int, input: int,
                         step: float = 1e-6) -> np.ndarray:  # fmt: skip
    """``G(j w_i)``: force at the plant input ``input`` to the state ``measure`` (indices),
    nominal closed loop at 0.

    The closed loop is linearised by central differences of the generated plant (design
    parameters, no friction) under the controller's feedback law: ``A_cl = d/dx f(x, u(x))``,
    ``B = d/du_input f``, ``G(s) = e_measure' (s I - A_cl)^-1 B``. No friction model is used.
    """
    params = setup.config["plant"]["design_parameters"]
    nominal = setup.plant.with_parameters(params)
    law = setup.controller.law
    n = len(setup.x0)
    a = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = step
        a[:, j] = (nominal.rhs(0.0, e, law(e)) - nominal.rhs(0.0, -e, law(-e))) / (2 * step)
    du = np.zeros(nominal.facts.m)
    du[input] = step
    b = (nominal.rhs(0.0, np.zeros(n), du) - nominal.rhs(0.0, np.zeros(n), -du)) / (2 * step)
    out = []
    for f in frequencies:
        s = 2j * np.pi * float(f)
        out.append(np.linalg.solve(s * np.eye(n) - a, b)[measure])
    return np.asarray(out)


class ForceCanceller:
    """``anc-force``: a cancelling force ``-theta_hat' psi`` at the identified frequencies.

    Filtered-x normalized gradient: with ``G_i = |G_i| e^{j phi_i}`` the loop's response from
    force to cart position (:func:`closed_loop_response`), the regressor seen at the cart is
    ``psi_f = [|G_i| sin(w_i t + phi_i), |G_i| cos(w_i t + phi_i), ...]``, and eq. (26) becomes
    ``theta_dot = Gamma eps psi_f``, ``eps = (Z - theta_hat' psi_f) / (1 + psi_f' psi_f)`` with
    ``Z = N = X - X_ref(t)`` measured *with* the cancelling force acting. In the linear
    approximation ``X - X_ref = N_0 - theta_hat' psi_f`` (``N_0`` the uncompensated noise), so
    ``theta_hat' psi_f -> N_0`` and the force drives the physical oscillation at ``w_i`` to 0.

    Parameters
    ----------
    estimator : frequencies and ``Gamma``. reference : ``(t, X_ref)``. response : ``G(j w_i)``.
    measure : index of the measured position. input : index of the plant input the force acts
    on (:func:`sim.compensators.experiment.channels` resolves both from the plant's names).
    """

    def __init__(self, estimator: NormalizedGradientEstimator, reference, response, *,
                 measure: int, input: int):  # fmt: skip
        self.measure, self.input = int(measure), int(input)
        self.estimator = estimator
        self.reference = _Reference(*reference)
        self.response = np.asarray(response, dtype=complex)
        if self.response.size != len(estimator.frequencies):
            raise ValueError("one frequency response value per frequency")
        self.n_states = estimator.n_parameters
        self._w = 2.0 * np.pi * np.asarray(estimator.frequencies)
        self._gain, self._phase = np.abs(self.response), np.angle(self.response)

    def initial_state(self) -> np.ndarray:
        """``theta_hat(0) = 0``."""
        return np.zeros(self.n_states)

    def filtered_psi(self, t) -> np.ndarray:
        """``psi`` through the loop: each pair scaled by ``|G_i|`` and shifted by ``arg G_i``."""
        ph = self._w * t + self._phase
        return np.stack([self._gain * np.sin(ph), self._gain * np.cos(ph)], axis=-1).ravel()

    def cancelling_force(self, t, w) -> float:
        """``-theta_hat' psi(t)`` (N)."""
        return -self.estimator.estimate(t, w)

    def measurement(self, t, x, w):
        """The controller sees the true state."""
        return x

    def force(self, t, x, w) -> float:
        """Added at the plant input: the cancelling force."""
        return self.cancelling_force(t, w)

    def derivative(self, t, x, w, u) -> np.ndarray:
        """Filtered-x eq. (26): the estimate of ``N_0`` is ``theta_hat' psi_f``."""
        psi_f = self.filtered_psi(t)
        z = x[self.measure] - self.reference(t) + np.asarray(w) @ psi_f
        return normalized_gradient_rate(w, z, psi_f, self.estimator.gamma)

    def describe(self) -> dict:
        """JSON-ready configuration."""
        return {
            "method": "anc-force",
            "frequencies": list(self.estimator.frequencies),
            "gamma": self.estimator.gamma,
            "response_gain": self._gain.tolist(),
            "response_phase": self._phase.tolist(),
        }
