"""LQR from the continuous algebraic Riccati equation, cost ``∫ (x'Qx + u'Ru) dt`` (no 1/2).

A'P + PA - P B R^{-1} B' P + Q = 0,   K = -R^{-1} B' P,   u = Kx,   V2(x) = x'Px.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as la

from synth.errors import StabilizabilityError, WeightError

__all__ = [
    "LQR",
    "STABILITY_MARGIN",
    "care_residual",
    "check_weights",
    "is_detectable",
    "is_stabilizable",
    "lqr",
]


@dataclass(frozen=True)
class LQR:
    """``K`` (m, n), ``P`` (n, n) and the closed-loop matrix ``A + BK``."""

    K: np.ndarray
    P: np.ndarray
    closed_loop: np.ndarray


def check_weights(Q, R, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate shapes, symmetry, Q ⪰ 0, R ≻ 0; return them as float arrays."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    if Q.shape != (n, n):
        raise WeightError(f"Q must be {n}x{n}, got {Q.shape[0]}x{Q.shape[1]}")
    if R.shape != (m, m):
        raise WeightError(f"R must be {m}x{m}, got {R.shape[0]}x{R.shape[1]}")
    if not (np.all(np.isfinite(Q)) and np.all(np.isfinite(R))):
        raise WeightError("Q and R must be finite")
    scale = max(1.0, np.abs(Q).max())
    if not np.allclose(Q, Q.T, rtol=0, atol=1e-12 * scale):
        raise WeightError("Q must be symmetric")
    if not np.allclose(R, R.T, rtol=0, atol=1e-12 * max(1.0, np.abs(R).max())):
        raise WeightError("R must be symmetric")
    if np.linalg.eigvalsh(Q).min() < -1e-12 * scale:
        raise WeightError("Q must be positive semidefinite")
    if np.linalg.eigvalsh(R).min() <= 0.0:
        raise WeightError("R must be positive definite")
    return 0.5 * (Q + Q.T), 0.5 * (R + R.T)


#: A stabilising design's slowest closed-loop pole lies left of -STABILITY_MARGIN times its
#: fastest (and of -STABILITY_MARGIN): eigenvalues do not change with the states' units.
STABILITY_MARGIN = 1e-8


def _balanced(A: np.ndarray, B: np.ndarray | None = None, Q: np.ndarray | None = None):
    """``(A, B, Q)`` in balanced coordinates ``x = D x_b`` (``D`` diagonal, from
    :func:`scipy.linalg.matrix_balance`), ``B``'s columns scaled to unit norm (None stays
    None): the rank tests below then do not depend on the units of the states and inputs."""
    _, (scale, _) = la.matrix_balance(A, permute=False, separate=True)
    A_b = A * scale[None, :] / scale[:, None]
    B_b = None
    if B is not None:
        B_b = B / scale[:, None]
        norms = np.linalg.norm(B_b, axis=0)
        B_b = B_b / np.where(norms > 0.0, norms, 1.0)
    Q_b = None if Q is None else Q * scale[None, :] * scale[:, None]
    return A_b, B_b, Q_b


def _full_rank(M: np.ndarray, n: int, tol: float) -> bool:
    return np.linalg.matrix_rank(M, tol=tol * max(1.0, np.abs(M).max())) == n


def _pbh(A_b: np.ndarray, extra: np.ndarray, stack, tol: float) -> bool:
    """Full rank of ``stack([A_b - λI, extra])`` at every eigenvalue with Re λ >= -tol."""
    n = A_b.shape[0]
    return all(
        _full_rank(stack([A_b - lam * np.eye(n), extra]), n, tol)
        for lam in np.linalg.eigvals(A_b)
        if lam.real >= -tol
    )


def is_stabilizable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test on the balanced pair: rank [A - λI, B] = n for every eigenvalue Re λ >= 0."""
    A_b, B_b, _ = _balanced(np.asarray(A, dtype=float), np.asarray(B, dtype=float))
    return _pbh(A_b, B_b, np.hstack, tol)


def is_detectable(A: np.ndarray, Q: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test on the balanced pair: rank [A - λI; C] = n for every eigenvalue Re λ >= 0, the
    rows of C the unit eigenvectors of Q with a positive weight (the modes the cost ``x'Qx``
    cannot see must decay by themselves). A diagnostic: :func:`lqr` decides by its poles."""
    A_b, _, Q_b = _balanced(np.asarray(A, dtype=float), Q=np.asarray(Q, dtype=float))
    weights, vectors = np.linalg.eigh(0.5 * (Q_b + Q_b.T))
    C = vectors[:, weights > 1e-13 * max(weights.max(), 0.0)].T
    return _pbh(A_b, C, np.vstack, tol)


def care_residual(A, B, Q, R, P) -> np.ndarray:
    """``A'P + PA - P B R^{-1} B' P + Q``."""
    return A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T @ P) + Q


def _newton_refine(A, B, Q, R, P, steps: int = 3) -> np.ndarray:
    """Kleinman-Newton polish of a CARE solution: ``A_cl' dP + dP A_cl = -res(P)``.

    One step typically brings the residual from ~1e-12 to rounding level; the iterate with the
    smallest residual is kept. The steps stop when the residual no longer decreases, or once
    it is at the rounding level of its own evaluation, :func:`_relative_residual` at most
    ``n ε`` (each entry sums length-``n`` products): a further step, which costs a Lyapunov
    solve (1.6 s at n = 512), could not be told from rounding.
    """
    level = A.shape[0] * np.finfo(float).eps
    best, best_res = P, np.abs(care_residual(A, B, Q, R, P)).max()
    for _ in range(steps):
        if _relative_residual(A, B, Q, R, best) <= level:
            break
        A_cl = A - B @ np.linalg.solve(R, B.T @ best)
        if np.linalg.eigvals(A_cl).real.max() >= 0.0:
            break  # not a stabilising iterate: the caller reports it
        try:
            dP = la.solve_continuous_lyapunov(A_cl.T, -care_residual(A, B, Q, R, best))
        except (np.linalg.LinAlgError, ValueError):
            break
        candidate = best + 0.5 * (dP + dP.T)
        res = np.abs(care_residual(A, B, Q, R, candidate)).max()
        if not res < best_res:
            break
        best, best_res = candidate, res
    return best


#: From this order on the CARE is first solved through the ordered real Schur form of the
#: Hamiltonian matrix (2n x 2n) instead of scipy's QZ on the extended (2n + m) pencil: at
#: n = 512 (Burgers) 2.3 s against 33 s at load 1, both then polished by Newton
#: (bench/riccati_bench.py).
#: Below it scipy's pencil method, the more robust one for ill-conditioned R, is the only one.
HAMILTONIAN_MIN_ORDER = 64
#: A Hamiltonian-Schur solution is kept when, after Newton, the CARE residual is at most this
#: fraction of its largest term; otherwise the pencil method is used.
HAMILTONIAN_RESIDUAL = 1e-12


def _hamiltonian_schur(A, B, Q, R) -> np.ndarray:
    """Stable invariant subspace of ``H = [[A, -B R⁻¹ B'], [-Q, -A']]`` from its ordered real
    Schur form ``H Z = Z T`` (Laub, 1979): ``P = Z₂₁ Z₁₁⁻¹``."""
    n = A.shape[0]
    G = B @ np.linalg.solve(R, B.T)
    H = np.block([[A, -G], [-Q, -A.T]])
    _, Z, stable = la.schur(H, output="real", sort="lhp")
    if stable != n:
        raise np.linalg.LinAlgError("the Hamiltonian matrix has eigenvalues on the imaginary axis")
    Z11, Z21 = Z[:n, :n], Z[n:, :n]
    if np.linalg.cond(Z11) > 1e-4 / np.finfo(float).eps:
        raise np.linalg.LinAlgError("the stable subspace is not a graph over the states")
    P = np.linalg.solve(Z11.T, Z21.T).T
    return 0.5 * (P + P.T)


def _relative_residual(A, B, Q, R, P) -> float:
    """``‖res(P)‖_max`` over the largest of ``‖A'P‖``, ``‖P B R⁻¹ B' P‖``, ``‖Q‖`` (max norms)."""
    AtP = A.T @ P
    PGP = P @ B @ np.linalg.solve(R, B.T @ P)
    scale = max(np.abs(AtP).max(), np.abs(PGP).max(), np.abs(Q).max(), np.finfo(float).tiny)
    return float(np.abs(AtP + AtP.T - PGP + Q).max() / scale)


def _hamiltonian_design(A, B, Q, R) -> np.ndarray | None:
    """The Newton-polished Hamiltonian-Schur solution, or None if it is not accurate."""
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            P = _newton_refine(A, B, Q, R, _hamiltonian_schur(A, B, Q, R))
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not (np.all(np.isfinite(P)) and _relative_residual(A, B, Q, R, P) <= HAMILTONIAN_RESIDUAL):
        return None
    return P


def _pencil_design(A, B, Q, R) -> np.ndarray:
    """scipy's CARE solver (QZ on the extended pencil), Newton-polished."""
    try:  # weights near overflow (Q = 1e300) make scipy warn before failing: the error says it
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            P = la.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise _no_design(A, B, Q, str(exc)) from None
    if not np.all(np.isfinite(P)):
        raise _no_design(A, B, Q, "the Riccati solver returned non-finite values")
    return _newton_refine(A, B, Q, R, 0.5 * (P + P.T))


def _no_design(A, B, Q, detail: str) -> StabilizabilityError:
    """The error of a design without a stabilising Riccati solution, with its likely cause."""
    if not is_stabilizable(A, B):
        return StabilizabilityError("(A, B) is not stabilisable: no LQR design exists")
    if not is_detectable(A, Q):
        return StabilizabilityError(
            "(Q, A) is not detectable: Q does not weigh a mode of A that does not decay by "
            f"itself, so no stabilising LQR design exists ({detail})"
        )
    return StabilizabilityError(f"the Riccati equation has no stabilising solution ({detail})")


def lqr(A, B, Q, R) -> LQR:
    """Stabilising solution of the CARE; clear errors when none exists.

    Solver: the Hamiltonian Schur method from :data:`HAMILTONIAN_MIN_ORDER` states on (kept
    when accurate after Newton), else scipy's pencil method; Newton-polished either way.

    The closed loop ``A + BK`` must be stable with a margin: every eigenvalue has
    ``Re λ < -STABILITY_MARGIN max(1, max |λ|)`` (a mode Q does not see would otherwise pass
    at Re λ ~ -1e-16). A design without one is diagnosed by PBH tests on the balanced pairs:
    (A, B) not stabilisable, or (Q, A) not detectable.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    Q, R = check_weights(Q, R, n, m)
    P = _hamiltonian_design(A, B, Q, R) if n >= HAMILTONIAN_MIN_ORDER else None
    if P is None:
        P = _pencil_design(A, B, Q, R)
    K = -np.linalg.solve(R, B.T @ P)
    closed = A + B @ K
    poles = np.linalg.eigvals(closed)
    slowest = poles.real.max()
    if not slowest < -STABILITY_MARGIN * max(1.0, np.abs(poles).max()):
        raise _no_design(A, B, Q, f"slowest closed-loop pole Re = {slowest:.3g}")
    return LQR(K=K, P=P, closed_loop=closed)
