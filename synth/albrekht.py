"""Al'brekht's power-series solution of the HJB equation, to any degree.

HJB (cost ``∫ x'Qx + u'Ru``, no 1/2):  ``min_u H(x, u) = 0``,
``H = ∇V(x) f(x, u) + x'Qx + u'Ru``, stationarity ``∇V f_u(x, u) + 2 u'R = 0``.

With ``V = x'Px + Σ_{k>=3} v_k``, ``u = Kx + Σ_{k>=2} u_k`` and ``A_cl = A + BK``, the degree-
``k`` part of ``H(x, u(x)) = 0`` reads

    L v_k = -r_k,   L v = ∇v · A_cl x,                                                (eq. 17)
    r_k = [ Σ_{j=2}^{k-1} ∇v_j · f(x, u_{<=k-2}(x)) + u_{<=k-2}' R u_{<=k-2} ]_k

(``u_{k-1}`` drops out because ``2x'PB + 2(Kx)'R = 0``), and the degree-``k-1`` part of the
stationarity condition gives

    u_{k-1} = -1/2 R^{-1} [ f_u(x, u_{<=k-2}(x))' ∇V_{<=k}(x)' ]_{k-1}.                (eq. 16)

The paper's eq. (19) replaces ``L^{-1}`` by ``-identity`` (``v_k = -r_k``); it is kept only as
``method="paper-eq19"`` to show its failure.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping

import numpy as np

from synth import polynomials as poly
from synth.controller import Controller
from synth.errors import SynthesisError, ValidityWarning
from synth.hjb_operator import SOLVERS, solve_operator
from synth.plant import Plant
from synth.riccati import check_weights, lqr
from synth.specs import MAX_DEGREE, METHODS  # written once, beside the specs that use them

__all__ = [
    "synthesize",
    "albrekht_series",
    "METHODS",
    "MAX_TERMS",
    "MAX_POLYNOMIAL_TERMS",
    "PRECISIONS",
    "check_degree",
    "compose_inputs",
]


def _mul_upto(p: dict, q: dict, n: int, top: int) -> dict:
    """Product of scalar polynomials ``{k: (N_k,)}`` truncated at degree ``top``."""
    out: dict = {}
    for a, pa in p.items():
        for b, qb in q.items():
            if a + b <= top:
                term = poly.multiply(pa, a, qb, b, n)
                out[a + b] = out.get(a + b, 0) + term
    return out


def compose_inputs(
    G: Mapping[int, np.ndarray], u: Mapping[int, np.ndarray], n: int, m: int, top: int
) -> dict:
    """``G(x, u(x))`` to degree ``top`` for joint ``G {k: (r, N_k(n+m))}``, ``u {k: (m, N_k(n))}``.

    Uses the prefix property of the basis: the first ``N_k(n)`` joint monomials are pure ``x``.
    """
    nv = n + m
    first = next(iter(G.values()))
    rows, dtype = first.shape[0], first.dtype
    out = {k: np.zeros((rows, poly.count(n, k)), dtype=dtype) for k in range(top + 1)}
    u_scalar = [{k: c[j] for k, c in u.items()} for j in range(m)]
    powers: dict = {(0,) * m: {0: np.ones(1, dtype=dtype)}}

    def u_power(beta: tuple) -> dict:
        if beta not in powers:
            j = next(i for i, e in enumerate(beta) if e)
            lower = tuple(e - (i == j) for i, e in enumerate(beta))
            powers[beta] = _mul_upto(u_power(lower), u_scalar[j], n, top)
        return powers[beta]

    for k, coeffs in G.items():
        exps = poly.exponents(nv, k)
        nx = poly.count(n, k)
        if k <= top:
            out[k] = out[k] + coeffs[:, :nx]
        if k == 0 or nx == exps.shape[0]:
            continue
        mixed = exps[nx:]
        alpha, beta = mixed[:, :n], mixed[:, n:]
        for key in sorted({tuple(r) for r in beta.tolist()}):
            sel = np.nonzero((beta == key).all(axis=1))[0]
            a = k - sum(key)
            if a + sum(key) > top:
                continue
            cx = np.zeros((rows, poly.count(n, a)), dtype=dtype)
            idx = poly.rank_exponents(alpha[sel]) if a else np.zeros(sel.size, dtype=np.int64)
            np.add.at(cx.T, idx, coeffs[:, nx + sel].T)
            for b, ub in u_power(key).items():
                if a + b <= top:
                    out[a + b] = out[a + b] + poly.multiply(cx, a, ub, b, n)
    return out


#: coefficients smaller than this fraction of the largest of their degree are rounding noise
CHOP_RELATIVE = 64 * np.finfo(float).eps


def _state_scales(P: np.ndarray) -> np.ndarray:
    """``s_i = 1 / sqrt(P_ii)``: the extent of the level set ``x'Px = 1`` along ``x_i``, a
    length in the units of ``x_i`` (1 where ``P_ii = 0``)."""
    d = np.diag(P)
    return np.where(d > 0.0, 1.0 / np.sqrt(np.where(d > 0.0, d, 1.0)), 1.0)


def _chop(c: np.ndarray, k: int, scales: np.ndarray) -> np.ndarray:
    """Set rounding noise (e.g. 1e-17 where the exact coefficient is 0) to exactly zero.

    The solves are accurate to a few ulp of the largest term of each homogeneous degree
    ``k`` on the states' own scales: ``c_a s^a`` (``s`` from :func:`_state_scales`), so a
    coefficient is noise when ``|c_a| s^a <= CHOP_RELATIVE max_b |c_b| s^b`` (each row, i.e.
    each input, on its own). Noise digits would make the generated laws (and their bytes)
    depend on the BLAS kernel that produced them; the test does not depend on the units of
    the states or inputs (``x = S z`` rescales ``c_a`` and ``s^a`` inversely). Shared by
    the coefficient-plant path (:mod:`synth.polynomial_albrekht`).
    """
    # the weight s^a from the colex blocks: no N_k x n exponent table, no N_k x k index
    # table (a plant given by polynomial coefficients has N_k in the millions)
    weight = poly.index_products(np.asarray(scales, dtype=float), k)
    size = np.abs(np.atleast_2d(c)) * weight
    keep = size > CHOP_RELATIVE * size.max(axis=1, initial=0.0)[:, None]
    return np.where(keep.reshape(c.shape), c, 0.0)


def _joint_input_derivatives(F: Mapping[int, np.ndarray], nv: int, n: int, m: int) -> dict:
    """``∂f/∂u_j`` as joint polynomials ``{k: (n*m, N_k)}`` (row ``i*m + j`` = ∂f_i/∂u_j)."""
    out = {}
    for k, c in F.items():
        if k == 0:
            continue
        g = poly.gradient(c, nv, k)  # (n, nv, N_{k-1})
        out[k - 1] = g[:, n:, :].reshape(n * m, -1)
    return out


def albrekht_series(F: Mapping[int, np.ndarray], K, P, R, Rinv, degree: int, method: str,
                    solve, project=None) -> tuple[dict, dict]:  # fmt: skip
    """The value terms ``{k: (N_k,)}`` (``k = 2..degree+1``) and feedback terms
    ``{k: (m, N_k)}`` (``k = 1..degree``) of eqs. (16)-(17) from the Taylor terms ``F``
    (``k >= 1``, joint basis), the LQR solution ``K, P`` and ``R, R^{-1}``.

    ``solve(b, k)`` solves ``L v = b`` at degree ``k``; ``project(kind, k, c)`` (optional)
    returns a term with the entries known to vanish set to zero (kind ``"value"`` or
    ``"feedback"``). Arrays may hold floats or exact/ball numbers (object arrays): the
    recursion is written once for both.
    """
    n, m = K.shape[1], K.shape[0]
    nv = n + m
    if project is None:

        def project(kind, k, c):
            return c

    V: dict = {2: project("value", 2, poly.from_kronecker(P.ravel(), n, 2))}
    U: dict = {1: project("feedback", 1, K.copy())}
    grads: dict = {2: poly.gradient(V[2], n, 2)}
    Fu = _joint_input_derivatives(F, nv, n, m)
    dtype = V[2].dtype
    for k in range(3, degree + 2):
        u_known = {j: c for j, c in U.items() if j <= k - 2}
        f_cl = compose_inputs(F, u_known, n, m, k - 1)
        r = np.zeros(poly.count(n, k), dtype=dtype)
        for j in range(2, k):
            r = r + poly.dot(grads[j], j - 1, f_cl[k - j + 1], k - j + 1, n)
        for a in range(1, k - 1):
            b = k - a
            if a in u_known and b in u_known:
                r = r + poly.dot(u_known[a], a, R @ u_known[b], b, n)
        V[k] = project("value", k, -r if method == "paper-eq19" else solve(-r, k))
        grads[k] = poly.gradient(V[k], n, k)
        fu_cl = compose_inputs(Fu, u_known, n, m, k - 2)  # (n*m, N_j)
        g = np.zeros((m, poly.count(n, k - 1)), dtype=dtype)
        for j in range(2, k + 1):
            fu = fu_cl[k - j].reshape(n, m, -1)
            for col in range(m):
                g[col] = g[col] + poly.dot(grads[j], j - 1, fu[:, col, :], k - j, n)
        U[k - 1] = project("feedback", k - 1, -(Rinv @ g) / 2)
    return V, U


#: Precisions of :func:`synthesize`: ``"double"`` (fast, exploration and sweeps) and
#: ``"exact"`` (every coefficient the correctly rounded double of the exact solution).
PRECISIONS = ("double", "exact")


#: Largest number of value coefficients of the top degree ``d + 1`` (``N_{d+1}(n)``): the
#: operator of eq. (18) is solved on that many unknowns (the 64-state Burgers plant of
#: tests/test_polynomial_plant.py at d = 2 has 45 760; at d = 3 it would have 766 480).
MAX_TERMS = 200_000


#: the same for plants given by polynomial coefficients, whose solver's memory is
#: proportional to the unknowns (:mod:`synth.kronecker_solver`; issue 14's n = 512 at
#: degree 2 has 22.5 M): a vector of this many doubles is 320 MB
MAX_POLYNOMIAL_TERMS = 40_000_000


def check_degree(degree, n: int, max_terms: int = MAX_TERMS) -> None:
    """SynthesisError unless ``degree`` is an integer from 1 to ``MAX_DEGREE`` whose top value
    degree has at most ``max_terms`` coefficients on ``n`` states."""
    if not isinstance(degree, int | np.integer) or isinstance(degree, bool):
        raise SynthesisError(f"degree must be an integer, got {degree!r}")
    if not 1 <= degree <= MAX_DEGREE:
        raise SynthesisError(f"degree must be an integer from 1 to {MAX_DEGREE}, got {degree}")
    terms = poly.count(n, int(degree) + 1)
    if terms > max_terms:
        name = "MAX_TERMS" if max_terms == MAX_TERMS else "MAX_POLYNOMIAL_TERMS"
        raise SynthesisError(
            f"degree {degree} on {n} states needs {terms} value coefficients of degree "
            f"{degree + 1}, more than the limit {max_terms} ({name})"
        )


def synthesize(
    plant: Plant,
    Q,
    R,
    degree: int,
    parameters: Mapping | None = None,
    method: str = "albrekht",
    solver: str = "auto",
    precision: str = "double",
    validity: bool | None = None,
) -> Controller:
    """Nonlinear optimal feedback of degree ``degree`` (value to ``degree + 1``).

    Parameters
    ----------
    plant : Plant
    Q, R : array_like
        Weights of ``∫ (x'Qx + u'Ru) dt``; Q ⪰ 0, R ≻ 0.
    degree : int
        Feedback degree ``d >= 1`` (``d = 1`` is the LQR).
    parameters : mapping, optional
        Overrides of the plant's parameter defaults (by Symbol or name).
    method : {"albrekht", "paper-eq19"}
        ``"paper-eq19"`` reproduces the paper's (wrong) shortcut ``v_k = -r_k``.
    solver : {"auto", "lu", "schur", "modal"}
        Solver for the operator of eq. (18), see :mod:`synth.hjb_operator`.
    precision : {"double", "exact"}
        ``"double"``: floating point, rounding noise below ``CHOP_RELATIVE`` set to zero.
        ``"exact"``: every coefficient of ``K``, ``P`` and the series is the correctly
        rounded double of the exact solution for the plant, ``Q`` and ``R`` as given (their
        doubles taken as exact rationals), found by ball arithmetic (:mod:`synth.exact`);
        exact zeros are 0. What ``synth`` writes uses ``"exact"``.
    validity : bool, optional
        Estimate where the series can be trusted (:func:`synth.validity.estimate`, stored as
        ``ctrl.validity``; a :class:`~synth.errors.ValidityWarning` when it is below
        :data:`synth.validity.WARN_FRACTION` of the plant's typical magnitude of a state).
        Default (None): estimated unless the scan exceeds :data:`synth.validity.MAX_SCAN`
        monomial values (PDE-sized plants, where it would cost more than the synthesis):
        every controller of a plant of robot size carries its radius, for 0.02-0.07 s.
        ``False`` skips it (weight sweeps, benchmarks); ``True`` estimates it at any size.
    """
    if solver not in SOLVERS:
        raise SynthesisError(f"unknown solver {solver!r} (choose from {', '.join(SOLVERS)})")
    if method not in METHODS:
        raise SynthesisError(f"unknown method {method!r} (choose from {', '.join(METHODS)})")
    if precision not in PRECISIONS:
        raise SynthesisError(
            f"unknown precision {precision!r} (choose from {', '.join(PRECISIONS)})"
        )
    if not isinstance(plant, Plant):
        raise SynthesisError(f"plant must be a synth.Plant, got {type(plant).__name__}")
    polynomial = getattr(plant, "taylor", None) is not None  # coefficients given, no sympy
    check_degree(degree, plant.n, MAX_POLYNOMIAL_TERMS if polynomial else MAX_TERMS)
    if validity is not None and not isinstance(validity, bool):
        raise SynthesisError(f"validity must be None, True or False, got {validity!r}")
    if polynomial and precision == "double":
        from synth.polynomial_albrekht import synthesize_polynomial

        ctrl = synthesize_polynomial(plant, Q, R, degree, method, solver, precision, parameters)
    else:
        ctrl = _synthesize(plant, Q, R, degree, parameters, method, solver, precision)
    return with_validity(ctrl, plant, validity)


def with_validity(ctrl: Controller, plant: Plant, validity: bool | None = None) -> Controller:
    """``ctrl`` with its :class:`~synth.validity.Validity` (``synthesize``'s ``validity``
    argument says when), warning (:class:`~synth.errors.ValidityWarning`) when it is small."""
    from synth import validity as trust

    if validity is False or (
        validity is None and trust.scan_size(ctrl.n, ctrl.degree) > trust.MAX_SCAN
    ):
        return ctrl
    estimate = trust.estimate(ctrl, plant)
    if estimate.warning:
        warnings.warn(f"{ctrl.plant_name}: {estimate.warning}", ValidityWarning, stacklevel=3)
    return dataclasses.replace(ctrl, validity=estimate)


def _synthesize(plant, Q, R, degree, parameters, method, solver, precision) -> Controller:
    """:func:`synthesize` of a sympy plant, or of a coefficient plant in exact precision."""
    polynomial = getattr(plant, "taylor", None) is not None
    n, m = plant.n, plant.m
    Q, R = check_weights(Q, R, n, m)
    values = plant.resolve_parameters(parameters)
    F = plant.taylor.joint_terms(degree) if polynomial else plant.taylor_terms(degree, values)
    if np.abs(F[0]).max() > 1e-12:
        raise SynthesisError("x = 0, u = 0 is not an equilibrium of the plant (f(0, 0) != 0)")
    F = {k: c for k, c in F.items() if k >= 1}
    A, B = F[1][:, :n], F[1][:, n:]
    design = lqr(A, B, Q, R)
    K, P, A_cl = design.K, design.P, design.closed_loop
    extra = {}
    if precision == "exact":
        from synth.exact import MAX_UNKNOWNS, exact_feasible, exact_series

        if not exact_feasible(n, degree):
            raise SynthesisError(
                f"exact coefficients for {n} states at degree {degree} need dense ball systems "
                f"beyond {MAX_UNKNOWNS} unknowns: use precision='double'"
            )

        exact = exact_series(plant, Q, R, degree, values, method, P)
        K, P, V, U = exact.K, exact.P, exact.value_terms, exact.feedback_terms
        extra = {"precision": "exact", "error_bound": exact.error_bound}
    else:
        V, U = albrekht_series(
            F, K, P, R, np.linalg.inv(R), degree, method,
            lambda b, k: solve_operator(b, A_cl, k, solver),
        )  # fmt: skip
        if not all(np.all(np.isfinite(c)) for c in list(V.values()) + list(U.values())):
            raise SynthesisError("synthesis produced non-finite coefficients")
        scales = _state_scales(P)
        V = {k: _chop(c, k, scales) for k, c in V.items()}
        U = {k: _chop(c, k, scales) for k, c in U.items()}
    return Controller(
        plant_name=plant.name,
        state_names=plant.state_names,
        input_names=plant.input_names,
        parameters={str(s): v for s, v in values.items()},
        Q=Q,
        R=R,
        K=K,
        P=P,
        degree=int(degree),
        method=method,
        value_terms=V,
        feedback_terms=U,
        **extra,
    )
