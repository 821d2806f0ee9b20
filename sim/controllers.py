"""State-feedback controllers loaded from generated artefacts: continuous or sampled-data.

A :class:`FeedbackLaw` evaluates ``u = u(x)`` (the generated ``sipc_lqr``, ``furuta_noc3``...),
``n`` states in, ``m`` inputs out (a number for a single-input plant).
A controller turns it into the command seen by the plant:

- :class:`ContinuousController`: ``u(t) = u(x(t))``;
- :class:`SampledController`: zero-order hold at period ``T``. The state is sampled at
  ``t_k = t0 + k T``; ``u = u(x(t_k))`` is held on ``[t_k, t_k+1)``, or with ``delay`` the
  previous sample's value ``u(x(t_k-1))`` (one-sample computation delay; 0 on the first
  period, the actuator at rest). Sample instants are given to the integrator as breakpoints,
  so each segment is integrated with a constant input and the stick-slip mode and the LuGre
  bristle state carry over (:func:`sim.stick_slip.simulate`).

Each run gets a fresh :class:`Command` from :meth:`start`, which holds the sampled values.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from sim.artifacts import ControllerArtifact, load_c_library
from sim.plant import build_backend

__all__ = [
    "Command",
    "ContinuousController",
    "FeedbackLaw",
    "SampledController",
]

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def _sizes(artifact: ControllerArtifact) -> tuple[int, int]:
    """``(n, m)`` of the law: from its coefficients file (states and inputs), else its gain."""
    n = len(artifact.state_names) or len(artifact.K)
    m = len(artifact.input_names) or max(len(artifact.gains), 1)
    return n, m


def _c_law(artifact: ControllerArtifact):
    """``u(x)`` through the generated C (compiled once, cached)."""
    lib = load_c_library([artifact.c_path], artifact.name)
    fn = getattr(lib, artifact.name)
    fn.argtypes = [_DOUBLE_P, _DOUBLE_P]
    fn.restype = None
    n, m = _sizes(artifact)
    xbuf, ubuf = (ctypes.c_double * n)(), (ctypes.c_double * m)()

    def evaluate(x):
        xbuf[:] = x
        fn(xbuf, ubuf)
        return ubuf[0] if m == 1 else np.array(ubuf)

    return evaluate


def _casadi_law(artifact: ControllerArtifact):
    """``u(x)`` through the serialised CasADi Function."""
    import casadi

    f = casadi.Function.load(str(artifact.casadi_path))
    m = _sizes(artifact)[1]

    def evaluate(x):
        out = np.asarray(f.call([np.asarray(x, dtype=float)])[0], dtype=float).ravel()
        return float(out[0]) if m == 1 else out

    return evaluate


class FeedbackLaw:
    """``u = u(x)`` from a generated controller, through its C (ctypes) or its CasADi Function.

    Parameters
    ----------
    artifact : :class:`sim.artifacts.ControllerArtifact`. engine : ``auto``, ``c``, ``casadi``.
    """

    def __init__(self, artifact: ControllerArtifact, engine: str = "auto"):
        self.artifact = artifact
        self.n, self.m = _sizes(artifact)
        self.engine, self._evaluate = build_backend(
            engine, lambda: _c_law(artifact), lambda: _casadi_law(artifact)
        )

    @property
    def name(self) -> str:
        """The artefact's name, e.g. ``sipc_noc3``."""
        return self.artifact.name

    def __call__(self, x):
        """``u(x)``: a float for a single-input law, else an (m,) array."""
        u = self._evaluate(x[: self.n])
        return float(u) if self.m == 1 else np.asarray(u, dtype=float)

    def values(self, x: np.ndarray) -> np.ndarray:
        """``u`` at each row of ``x`` (N, n): (N,) for a single-input law, else (N, m)."""
        return np.array([self._evaluate(row[: self.n]) for row in np.asarray(x, dtype=float)])


class Command:
    """The command of one run: ``command(t, x)`` and, afterwards, ``at(t)`` on a grid."""

    breakpoints: tuple[float, ...] = ()

    def __call__(self, t: float, x) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def at(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        """Command at times ``t`` with states ``x`` (right limits at sample instants)."""
        raise NotImplementedError


class _ContinuousCommand(Command):
    def __init__(self, law: FeedbackLaw):
        self.law = law

    def __call__(self, t, x):
        return self.law(x)

    def at(self, t, x):
        return self.law.values(x)


class _HeldCommand(Command):
    """Zero-order hold, values computed when the integrator first enters each period.

    The integrator evaluates the input first at the segment start with the state there
    (checked below), so ``law(x(t_k))`` is sampled exactly at ``t_k``.
    """

    def __init__(self, law, t0, tf, period, delay):
        n = int(math.floor((tf - t0) / period + 1e-9))
        self.times = t0 + period * np.arange(n + 1)
        self.breakpoints = tuple(float(t) for t in self.times[1:] if t < tf)
        self.law, self.delay, self.period = law, delay, period
        shape = (self.times.size,) if law.m == 1 else (self.times.size, law.m)
        self.samples = np.full(shape, np.nan)
        self.held = np.full(shape, np.nan)
        self._next = 0

    def _index(self, t):
        return int(np.searchsorted(self.times, t, side="right")) - 1

    def __call__(self, t, x):
        k = max(self._index(t), 0)
        if k >= self._next:
            if k != self._next or abs(t - self.times[k]) > 1e-9 * max(1.0, abs(t)):
                raise RuntimeError(
                    f"sampled-data controller: period {k} entered at t = {t!r}, "
                    f"not at its sample instant {self.times[k]!r} (integrator skipped a sample)"
                )
            self.samples[k] = self.law(x)
            self.held[k] = (self.samples[k - 1] if k else 0.0) if self.delay else self.samples[k]
            self._next = k + 1
        return float(self.held[k]) if self.law.m == 1 else self.held[k].copy()

    def at(self, t, x):
        # the end time (and a fall within the last period) belong to the last period entered
        last = max(self._next - 1, 0)
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, last)
        return self.held[k]


class ContinuousController:
    """Continuous-time state feedback ``u(t) = law(x(t))``."""

    sample_time = None
    delay = False

    def __init__(self, law: FeedbackLaw):
        self.law = law

    def start(self, t0: float, tf: float) -> Command:
        """A fresh command for a run on ``[t0, tf]``."""
        return _ContinuousCommand(self.law)


class SampledController:
    """Sampled-data state feedback with zero-order hold at period ``sample_time`` (s).

    Parameters
    ----------
    law : FeedbackLaw. sample_time : hold period (e.g. 1e-3 for 1 kHz).
    delay : apply each sample's command one period late.
    """

    def __init__(self, law: FeedbackLaw, sample_time: float, delay: bool = False):
        sample_time = float(sample_time)
        if not (math.isfinite(sample_time) and sample_time > 0.0):
            raise ValueError(f"sample_time must be finite and > 0, got {sample_time!r}")
        self.law, self.sample_time, self.delay = law, sample_time, bool(delay)

    def start(self, t0: float, tf: float) -> Command:
        """A fresh command (empty hold) for a run on ``[t0, tf]``."""
        return _HeldCommand(self.law, t0, tf, self.sample_time, self.delay)
