"""Stick-slip at several contacts at once, against single-contact runs and closed forms."""

import numpy as np
import pytest

from sim.friction import Classic, Exponential, LuGre
from sim.stick_slip import BACKWARD, FORWARD, STUCK, Contact, simulate, simulate_contacts

M1, M2 = 0.815, 1.3


def _push1(t):
    return 1.2 * np.sin(2.0 * t)


def _push2(t):
    return 0.9 * np.cos(1.3 * t) + 0.2


def test_two_decoupled_carts_each_match_their_own_single_contact_run():
    """Two carts that share nothing but the integrator: each one's events and final state are
    those of its single-contact simulation (the earlier one-slider interface)."""
    f1, f2 = Classic(Fc=0.6, Fv=0.5), Exponential(Fc=0.3, Fs=0.7, vs=0.1, Fv=0.4)

    def rhs(t, x, F):
        return [x[2], x[3], (_push1(t) - F[0]) / M1, (_push2(t) - F[1]) / M2]

    both = simulate_contacts(
        rhs,
        [0.0, 0.0, 0.0, 0.0],
        (0.0, 8.0),
        [Contact(2, f1, "one"), Contact(3, f2, "two")],
        rtol=1e-10,
        atol=1e-12,
    )
    assert both.status == "ok" and both.mode.shape == (both.t.size, 2)
    singles = []
    for m, push, friction in ((M1, _push1, f1), (M2, _push2, f2)):
        singles.append(
            simulate(
                lambda t, x, applied, m=m: [x[1], applied / m],
                [0.0, 0.0],
                (0.0, 8.0),
                friction,
                u=lambda t, x, push=push: push(t),
                velocity_index=1,
                rtol=1e-10,
                atol=1e-12,
            )
        )
    events = set(np.round(both.event_times, 6))
    for j, single in enumerate(singles):
        assert single.n_events >= 3  # each cart sticks and slips repeatedly
        assert set(np.round(single.event_times, 6)) <= events
        np.testing.assert_allclose(both.x[-1, [j, 2 + j]], single.x[-1], rtol=0, atol=1e-7)
        # the modes agree wherever both runs have a row at the same time (away from events)
        common, ia, ib = np.intersect1d(both.t, single.t, return_indices=True)
        away = np.min(np.abs(common[:, None] - both.event_times[None, :]), axis=1) > 1e-6
        assert np.all(both.mode[ia[away], j] == single.mode[ib[away]])
    assert both.n_events == sum(s.n_events for s in singles)


def _coupled(f, mass):
    """``M vdot = f(t) - F``: the forces enter both accelerations through ``M^-1``."""
    inverse = np.linalg.inv(mass)

    def rhs(t, x, F):
        return np.concatenate([x[2:], inverse @ (f(t) - np.asarray(F))])

    return rhs


def test_both_stuck_holding_forces_equal_the_pushes_through_a_coupled_mass_matrix():
    """Both contacts held: ``vdot = M^-1 (f - F) = 0`` gives ``F = f`` exactly, whatever the
    coupling of ``M``: the stuck-set solve ``B_SS F_S = -a_S`` with a full ``B``."""
    mass = np.array([[2.0, 1.0], [1.0, 3.0]])
    pushes = np.array([0.4, -0.7])
    res = simulate_contacts(
        _coupled(lambda t: pushes, mass),
        [0.0, 0.0, 0.0, 0.0],
        (0.0, 3.0),
        [Contact(2, Classic(Fc=1.0, Fv=0.0)), Contact(3, Classic(Fc=1.0, Fv=0.0))],
    )
    assert res.status == "ok" and res.n_events == 0
    assert np.all(res.mode == STUCK) and np.all(res.x == 0.0)
    np.testing.assert_allclose(res.friction, np.tile(pushes, (res.t.size, 1)), rtol=0, atol=1e-15)


def test_one_contact_breaks_away_and_the_others_holding_force_follows_the_closed_form():
    """Contact 1 pushed by a ramp ``a t`` breaks away at ``t = Fc1 / a``; then, with contact 2
    still held, ``F2 = f2 - M21 (f1 - F1) / M11`` (row 2 of ``M vdot = f - F`` with
    ``v2' = 0``), until ``|F2|`` reaches ``Fc2``: backward breakaway at
    ``a t = Fc1 + M11 (f2 + Fc2) / M21``."""
    mass = np.array([[2.0, 1.0], [1.0, 3.0]])
    a, f2, fc1, fc2 = 1.0, 0.5, 1.0, 2.0
    res = simulate_contacts(
        _coupled(lambda t: np.array([a * t, f2]), mass),
        [0.0, 0.0, 0.0, 0.0],
        (0.0, 8.0),
        [Contact(2, Classic(Fc=fc1, Fv=0.0)), Contact(3, Classic(Fc=fc2, Fv=0.0))],
        rtol=1e-10,
        atol=1e-12,
    )
    t_break1 = fc1 / a
    t_break2 = (fc1 + mass[0, 0] * (f2 + fc2) / mass[1, 0]) / a
    np.testing.assert_allclose(res.event_times[:2], [t_break1, t_break2], rtol=0, atol=1e-8)
    between = (res.t > t_break1 + 1e-9) & (res.t < t_break2 - 1e-9)
    assert np.all(res.mode[between] == [FORWARD, STUCK])
    expected = f2 - mass[1, 0] * (a * res.t[between] - fc1) / mass[0, 0]
    np.testing.assert_allclose(res.friction[between, 1], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.friction[between, 0], fc1, rtol=0, atol=0)
    assert np.all(res.x[between, 3] == 0.0)  # held exactly
    after = res.t > t_break2 + 1e-9
    assert res.mode[after][0, 1] == BACKWARD


def test_a_dynamic_and_a_switching_contact_together():
    """LuGre at one contact, Coulomb at another, decoupled: the LuGre cart's trajectory is
    that of its own single-contact run (within the tolerances)."""
    lugre, classic = LuGre(), Classic(Fc=0.6, Fv=0.5)

    def rhs(t, x, F):
        return [x[2], x[3], (_push1(t) - F[0]) / M1, (_push2(t) - F[1]) / M2]

    both = simulate_contacts(
        rhs, [0.0] * 4, (0.0, 4.0), [Contact(2, lugre), Contact(3, classic)], rtol=1e-9
    )
    alone = simulate(
        lambda t, x, applied: [x[1], applied / M1],
        [0.0, 0.0],
        (0.0, 4.0),
        lugre,
        u=lambda t, x: _push1(t),
        velocity_index=1,
        rtol=1e-9,
    )
    assert both.status == alone.status == "ok"
    assert both.z.shape == (both.t.size, 1) and both.method == "LSODA"
    np.testing.assert_allclose(both.x[-1, [0, 2]], alone.x[-1], rtol=0, atol=1e-5)
    assert np.all(both.mode[:, 0] == 2)


def test_a_contact_whose_acceleration_grows_with_its_friction_is_refused():
    def rhs(t, x, F):
        return [x[1], 0.1 + F[0]]  # wrong sign: friction would push

    with pytest.raises(ValueError, match="must decrease with its friction force"):
        simulate_contacts(rhs, [0.0, 0.0], (0.0, 1.0), [Contact(1, Classic(), "bad")])
