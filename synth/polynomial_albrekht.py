"""Al'brekht's series for plants given by polynomial coefficients (no sympy, large ``n``).

The equations are those of :mod:`synth.albrekht` (eqs. (16)-(17)) specialised to the
control-affine ``f = F(x) + g(x) u`` that :mod:`synth.polynomial_plant` stores, with
``g = B + G_1(x) + G_2(x) + ...``, so that no joint ``(x, u)`` basis is ever built:

    r_k = Σ_{j=2}^{k-1} [∇v_j · (F + g u_{<=k-2})]_k + [u_{<=k-2}' R u_{<=k-2}]_k,
    L v_k = -r_k,      u_{k-1} = -1/2 R⁻¹ [g(x)' ∇V_{<=k}(x)']_{k-1}.

Every product is a sum of outer products restricted to the non-zero monomials of its factors
(:func:`synth.kronecker_solver.sum_products`): a sparse ``F_d`` costs its non-zeros, the
``B u`` terms go through ``B' ∇v`` (``m`` rows), and the operator solves are matrix-free
(:func:`synth.hjb_operator.solve_operator`, the modal solver above ``LU_LIMIT`` unknowns).
"""

from __future__ import annotations

import numpy as np

from synth import kronecker_solver as ks
from synth import polynomials as poly
from synth.albrekht import _chop, _state_scales
from synth.controller import Controller
from synth.errors import SynthesisError
from synth.hjb_operator import solve_operator
from synth.polynomial_plant import PolynomialPlant
from synth.riccati import check_weights, lqr

__all__ = ["synthesize_polynomial", "hjb_residual"]


def synthesize_polynomial(
    plant: PolynomialPlant,
    Q,
    R,
    degree: int,
    method: str = "albrekht",
    solver: str = "auto",
    precision: str = "double",
    parameters=None,
) -> Controller:
    """Feedback of degree ``degree`` for a :class:`~synth.polynomial_plant.PolynomialPlant`
    (arguments as :func:`synth.synthesize`, which calls this for such plants). Only the
    double path: ``precision="exact"`` is refused, and such a plant has no parameters."""
    if precision != "double":
        raise SynthesisError(
            f"precision {precision!r}: plants given by polynomial coefficients have the "
            "double path only (precision='double')"
        )
    plant.resolve_parameters(parameters)  # none exist: any override is an unknown parameter
    data = plant.taylor
    n, m = data.n, data.m
    Q, R = check_weights(Q, R, n, m)
    F = data.drift
    G = data.input_map
    B = data.B
    design = lqr(data.A, B, Q, R)
    K, P, A_cl = design.K, design.P, design.closed_loop
    Rinv = np.linalg.inv(R)
    # A_cl = A + B K with a sparse A (a PDE's stencil): the solves' checks skip the n x n product
    split = ks.SplitClosedLoop.of(F[1], B, K) if 1 in F else None

    V: dict = {2: poly.from_kronecker(P.ravel(), n, 2)}
    U: dict = {1: K.copy()}
    grads: dict = {2: poly.gradient(V[2], n, 2)}

    def input_part(j: int, a: int, col: int) -> np.ndarray:
        """``[∇v_j · g_col]`` of degree ``j - 1 + a`` from ``G_a`` (``a >= 1``)."""
        return ks.sum_products(grads[j], j - 1, G[a][col], a, n)

    for k in range(3, degree + 2):
        r = np.zeros(poly.count(n, k))
        # dense products P_r Q_r of equal degrees are stacked into one sum_products call
        # (one outer product and one scatter for, e.g., the B u_2 and u_2' R u_2 terms)
        dense: dict = {}
        for j in range(2, k):
            d = k - j + 1  # degree of the closed-loop drift term paired with ∇v_j
            if d in F:
                r += ks.sum_products(grads[j], j - 1, F[d], d, n)
            for a in G:
                b = d - a
                if not (1 <= b <= k - 2):
                    continue
                if a == 0:
                    dense.setdefault((j - 1, b), []).append((B.T @ grads[j], U[b]))
                    continue
                for col in range(m):
                    h = input_part(j, a, col)[None, :]
                    dense.setdefault((j - 1 + a, b), []).append((h, U[b][col : col + 1]))
        for a in range(1, k - 1):
            b = k - a
            if b <= k - 2:
                dense.setdefault((a, b), []).append((U[a], R @ U[b]))
        for (a, b), pairs in dense.items():
            Ps, Qs = zip(*pairs, strict=True)
            r += ks.sum_products(np.vstack(Ps), a, np.vstack(Qs), b, n)
        if method == "paper-eq19":
            V[k] = -r
        else:
            V[k] = solve_operator(-r, A_cl, k, solver, split)
        grads[k] = poly.gradient(V[k], n, k)
        g = B.T @ grads[k]  # (m, N_{k-1}): the a = 0 term, j = k
        for j in range(2, k):
            a = k - j
            if a in G:
                for col in range(m):
                    g[col] += input_part(j, a, col)
        U[k - 1] = -0.5 * Rinv @ g

    if not all(np.all(np.isfinite(c)) for c in list(V.values()) + list(U.values())):
        raise SynthesisError("synthesis produced non-finite coefficients")
    scales = _state_scales(P)
    V = {k: _chop(c, k, scales) for k, c in V.items()}
    U = {k: _chop(c, k, scales) for k, c in U.items()}
    return Controller(
        plant_name=plant.name,
        state_names=plant.state_names,
        input_names=plant.input_names,
        parameters={},
        Q=Q,
        R=R,
        K=K,
        P=P,
        degree=int(degree),
        method=method,
        value_terms=V,
        feedback_terms=U,
    )


def hjb_residual(plant: PolynomialPlant, ctrl: Controller, X) -> np.ndarray:
    """``ρ(x) = min_u [∇V f(x, u) + x'Qx + u'Ru]`` at the rows of ``X (N, n)``, from the
    plant's coefficients (control affine: ``u = -1/2 R⁻¹ g(x)' ∇V(x)'``), in double
    precision: the check of :func:`synth.verify.hjb_residual` for plants without sympy."""
    from synth.polynomial_plant import evaluate_input_map, evaluate_rhs

    X = np.atleast_2d(np.asarray(X, dtype=float))
    n = plant.n
    # ∇V through the raise tables (Controller.value_gradient builds an N_k × n table)
    grad = poly.evaluate({k - 1: poly.gradient(c, n, k) for k, c in ctrl.value_terms.items()}, X)
    g = evaluate_input_map(plant.taylor, X)  # (N, n, m)
    u = -0.5 * np.einsum("ij,nkj,nk->ni", np.linalg.inv(ctrl.R), g, grad)
    f = evaluate_rhs(plant.taylor, X, u)
    return (
        np.einsum("ni,ni->n", grad, f)
        + np.einsum("ni,ij,nj->n", X, ctrl.Q, X)
        + np.einsum("ni,ij,nj->n", u, ctrl.R, u)
    )
