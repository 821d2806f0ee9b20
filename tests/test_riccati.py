"""The CARE solvers of synth.riccati: the Hamiltonian Schur path for large plants against
the pencil method and against a closed form; the fallback when it is not accurate."""

import numpy as np
import scipy.linalg as la

from synth import riccati


def _random_plant(n: int, m: int, seed: int):
    """A random (A, B): about half of A's eigenvalues unstable, m = n / 4 inputs so that the
    design is well conditioned (P of order 10^2, not 10^9 as with m = 3)."""
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, n)) / np.sqrt(n), rng.standard_normal((n, m))


def test_large_plants_take_the_hamiltonian_path_and_match_the_pencil_method(monkeypatch):
    n = riccati.HAMILTONIAN_MIN_ORDER
    m = n // 4
    A, B = _random_plant(n, m, 0)
    Q, R = np.eye(n), np.diag(np.linspace(0.5, 2.0, m))
    called = []
    real = riccati._hamiltonian_schur
    monkeypatch.setattr(riccati, "_hamiltonian_schur", lambda *a: called.append(1) or real(*a))
    design = riccati.lqr(A, B, Q, R)
    assert called, "n >= HAMILTONIAN_MIN_ORDER must try the Hamiltonian Schur method"
    reference = la.solve_continuous_are(A, B, Q, R)
    assert np.abs(design.P - reference).max() <= 1e-11 * np.abs(reference).max()
    assert riccati._relative_residual(A, B, Q, R, design.P) <= 1e-13
    assert np.linalg.eigvals(design.closed_loop).real.max() < 0


def test_hamiltonian_path_equals_the_decoupled_scalar_closed_form():
    """A = diag(a), B = I, Q = q I, R = r I: P = diag(r (a + sqrt(a^2 + q / r)))."""
    n = 2 * riccati.HAMILTONIAN_MIN_ORDER
    a = np.linspace(-2.0, 3.0, n)
    q, r = 2.0, 0.5
    design = riccati.lqr(np.diag(a), np.eye(n), q * np.eye(n), r * np.eye(n))
    expected = r * (a + np.sqrt(a**2 + q / r))
    assert np.abs(np.diag(design.P) - expected).max() <= 1e-13 * expected.max()
    assert np.abs(design.P - np.diag(np.diag(design.P))).max() <= 1e-13 * expected.max()


def test_inaccurate_hamiltonian_solution_falls_back_to_the_pencil_method(monkeypatch):
    n = riccati.HAMILTONIAN_MIN_ORDER
    m = n // 4
    A, B = _random_plant(n, m, 1)
    Q, R = np.eye(n), np.eye(m)
    wrong = np.eye(n)
    assert riccati._relative_residual(A, B, Q, R, wrong) > riccati.HAMILTONIAN_RESIDUAL
    real_refine, pencil = riccati._newton_refine, []
    monkeypatch.setattr(riccati, "_hamiltonian_schur", lambda *a: wrong)
    # Newton left out of the Hamiltonian path only, so that its wrong P reaches the check
    monkeypatch.setattr(
        riccati,
        "_newton_refine",
        lambda A, B, Q, R, P, steps=3: (
            P if P is wrong else pencil.append(1) or real_refine(A, B, Q, R, P, steps)
        ),
    )
    design = riccati.lqr(A, B, Q, R)
    assert pencil == [1], "the pencil method must have been used"
    reference = la.solve_continuous_are(A, B, Q, R)
    assert np.abs(design.P - reference).max() <= 1e-11 * np.abs(reference).max()


def test_fallback_gives_the_pencil_solution_when_the_subspace_is_not_a_graph(monkeypatch):
    n = riccati.HAMILTONIAN_MIN_ORDER
    m = n // 4
    A, B = _random_plant(n, m, 2)
    Q, R = np.eye(n), np.eye(m)

    def refuse(*a):
        raise np.linalg.LinAlgError("not a graph")

    monkeypatch.setattr(riccati, "_hamiltonian_schur", refuse)
    design = riccati.lqr(A, B, Q, R)
    reference = la.solve_continuous_are(A, B, Q, R)
    assert np.abs(design.P - reference).max() <= 1e-11 * np.abs(reference).max()


def test_newton_stops_once_the_residual_is_at_its_rounding_level(monkeypatch):
    """The Hamiltonian solution, polished: one Lyapunov solve reaches ``n ε`` (the rounding
    level of the residual), so the second step the old rule paid for is not taken."""
    n = riccati.HAMILTONIAN_MIN_ORDER
    m = n // 4
    A, B = _random_plant(n, m, 3)
    Q, R = np.eye(n), np.eye(m)
    solves = []
    real = la.solve_continuous_lyapunov
    monkeypatch.setattr(la, "solve_continuous_lyapunov", lambda *a: solves.append(1) or real(*a))
    P = riccati._newton_refine(A, B, Q, R, riccati._hamiltonian_schur(A, B, Q, R))
    level = n * np.finfo(float).eps
    assert riccati._relative_residual(A, B, Q, R, P) <= level
    assert len(solves) == 1
    reference = la.solve_continuous_are(A, B, Q, R)
    assert np.abs(P - reference).max() <= 1e-11 * np.abs(reference).max()
