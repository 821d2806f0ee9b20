"""The synthesised controller: LQR terms and the Al'brekht series, as plain data.

Convention (eq. (7) of the paper, no 1/2): cost ``J = ∫ (x'Qx + u'Ru) dt``,
``V(x) = x'Px + v3(x) + v4(x) + ...`` and ``u(x) = Kx + K2(x) + K3(x) + ...``. ``degree`` is
the feedback degree ``d``; the value is known to degree ``d + 1``. Coefficients are stored in
the monomial basis of :mod:`synth.polynomials` (``value_terms[k]``: ``(N_k,)``,
``feedback_terms[k]``: ``(m, N_k)``); :meth:`Controller.coefficients` gives them keyed by
exponent tuples and :func:`synth.polynomials.to_kronecker` converts to Kronecker form.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from synth import polynomials as poly
from synth.validity import Validity

__all__ = ["Controller"]


@dataclass(frozen=True)
class Controller:
    """Result of :func:`synth.synthesize`.

    Attributes
    ----------
    plant_name, state_names, input_names : identification of the plant.
    parameters : dict name -> value used for the design.
    Q, R : weights. K : (m, n) LQR gain, u = Kx. P : (n, n) Riccati solution, V2 = x'Px.
    degree : feedback degree d. method : "albrekht" or "paper-eq19".
    value_terms : {k: (N_k,)} for k = 2..d+1. feedback_terms : {k: (m, N_k)} for k = 1..d.
    precision : "double" (floating point) or "exact" (each coefficient of K, P and the
    series the correctly rounded double of the exact solution). error_bound : for "exact",
    the largest relative radius of the enclosures the roundings were decided from (a
    decimal string such as "3.2e-365": below the range of doubles).
    validity : :class:`synth.validity.Validity`, where the series can be trusted (the HJB
    residual along rays), estimated by :func:`synth.synthesize` unless skipped
    (``validity=False``, or the scan beyond :data:`synth.validity.MAX_SCAN` by default); None
    then, and for :meth:`truncated` series (the estimate is of the series it was made for).
    """

    plant_name: str
    state_names: tuple
    input_names: tuple
    parameters: dict
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    P: np.ndarray
    degree: int
    method: str
    value_terms: dict = field(repr=False)
    feedback_terms: dict = field(repr=False)
    precision: str = "double"
    error_bound: str | None = None
    validity: Validity | None = field(default=None, repr=False)

    @property
    def n(self) -> int:
        return len(self.state_names)

    @property
    def m(self) -> int:
        return len(self.input_names)

    def feedback(self, x) -> np.ndarray:
        """``u(x)``: shape (m,) for one state, (N, m) for a batch (N, n)."""
        X = np.asarray(x, dtype=float)
        single = X.ndim == 1
        U = poly.evaluate(self.feedback_terms, np.atleast_2d(X))
        return U[0] if single else U

    def value(self, x) -> np.ndarray | float:
        """``V(x)`` to degree d + 1: a float for one state, (N,) for a batch."""
        X = np.asarray(x, dtype=float)
        single = X.ndim == 1
        v = poly.evaluate(self.value_terms, np.atleast_2d(X))
        return float(v[0]) if single else v

    def value_gradient(self, x) -> np.ndarray:
        """``dV/dx``: (n,) for one state, (N, n) for a batch."""
        X = np.asarray(x, dtype=float)
        single = X.ndim == 1
        g = poly.evaluate_gradient(self.value_terms, np.atleast_2d(X), self.n)
        return g[0] if single else g

    def truncated(self, degree: int) -> Controller:
        """The same series cut at feedback degree ``degree`` (value to ``degree + 1``)."""
        return Controller(
            **{
                **self.__dict__,
                "degree": degree,
                "validity": None,  # estimated for the full series, not this one
                "value_terms": {k: c for k, c in self.value_terms.items() if k <= degree + 1},
                "feedback_terms": {k: c for k, c in self.feedback_terms.items() if k <= degree},
            }
        )

    def to_iosystem(self, name: str | None = None):
        """The law ``u(x)`` as a static ``control.NonlinearIOSystem`` (python-control): inputs
        the states, outputs ``u`` (:func:`synth.interop.controller_iosystem`)."""
        from synth.interop import controller_iosystem

        return controller_iosystem(self, name)

    def coefficients(self) -> dict:
        """Plain-data form: {"value": {exps: c}, "feedback": [{exps: c} per input]}."""

        def terms(c, k):
            c = np.asarray(c)
            nonzero = np.flatnonzero(c)
            return {
                tuple(int(e) for e in row): float(v)
                for row, v in zip(poly.exponent_rows(self.n, k, nonzero), c[nonzero], strict=True)
            }

        value = {}
        for k, c in sorted(self.value_terms.items()):
            value.update(terms(c, k))
        feedback = []
        for j in range(self.m):
            fj = {}
            for k, c in sorted(self.feedback_terms.items()):
                fj.update(terms(c[j], k))
            feedback.append(fj)
        return {"value": value, "feedback": feedback}
