"""The rule at rest of the reference engine (:mod:`sim.stick_slip`), the compiled kernel's: a
contact at rest slips in direction d iff that slip accelerates it that way, d vdot_slip(d) > 0;
a required force exactly at the limit holds (Modelica's friction element); several contacts are
decided one at a time in contact order. Closed forms of blocks and coupled carts; the
comparison with the kernel is in tests/test_engines.py."""

import numpy as np
import pytest

from sim.friction import Classic, Exponential
from sim.stick_slip import FORWARD, STUCK, Contact, simulate, simulate_contacts

MASS = 0.815


def block(t, x, applied):
    return [x[1], applied / MASS]


def push_block(friction, u, t_end, **options):
    return simulate(block, (0.0, 0.0), (0.0, t_end), friction, u=u, velocity_index=1, **options)


@pytest.mark.parametrize("friction", [Classic(), Exponential()], ids=["classic", "exponential"])
@pytest.mark.parametrize("side", [-1, 0, 1], ids=["ulp-below", "at", "ulp-above"])
def test_a_push_exactly_at_the_limit_holds_and_one_ulp_more_slips(friction, side):
    """A block at rest under a constant push u: the slip would accelerate it by
    (u - limit) / m, which is exactly 0 for u = limit (one rounding-free subtraction). At the
    limit it is held, friction = u, no switch (the strict rule |F_req| < limit sent it into
    that slip, which ended at once: 57 switches in 0.5 s); one ulp above, it slips forward."""
    limit = friction.breakaway_force
    u = np.nextafter(limit, side * np.inf) if side else limit
    r = push_block(friction, float(u), 0.5)
    assert r.status == "ok"
    if side <= 0:
        assert r.n_events == 0 and np.all(r.mode == STUCK) and np.all(r.x == 0.0)
        np.testing.assert_array_equal(r.friction, u)
    else:
        assert r.n_events == 0 and np.all(r.mode == FORWARD) and r.x[-1, 1] > 0.0


def test_a_push_that_rises_to_the_limit_and_stays_there_holds():
    """u = min(rate t, Fc): the breakaway value (u - Fc) / m rises to exactly 0 at Fc / rate and
    stays 0: the event has not fired (0 is lowered below 0), the block stays held to the end,
    its friction the push."""
    friction, rate = Classic(), 0.5
    limit = friction.breakaway_force
    r = push_block(friction, lambda t, x: min(rate * t, limit), 3.0)
    assert r.status == "ok" and r.n_events == 0
    assert np.all(r.mode == STUCK) and np.all(r.x == 0.0)
    np.testing.assert_array_equal(r.friction, np.minimum(rate * r.t, limit))


#: ``M = [[2, 1], [1, 3]]``: ``M^-1 = ADJUGATE / 5``, in integers (no rounding of the inverse).
ADJUGATE = np.array([[3.0, -1.0], [-1.0, 2.0]])


def _coupled(pushes):
    """Two carts, ``M vdot = f - F``: ``vdot = ADJUGATE (f - F) / 5``."""

    def rhs(t, x, F):
        return np.concatenate([x[2:], ADJUGATE @ (pushes - np.asarray(F)) / 5.0])

    return rhs


def test_coupled_contacts_at_rest_are_decided_in_contact_order_as_the_kernel_does():
    """Two coupled carts at rest, both pushed past their limit (Fc = 1): f = (1.1, 1.5).
    Contact 0 is decided first, with contact 1 held: its slip would accelerate it,
    v0' = (3 (f0 - 1) - (f1 - F1)) / 5 with F1 = f1 - (f0 - 1) / 2 (row 1 of M^-1 (f - F) = 0),
    = 0.05 > 0: FORWARD. Then contact 1 with contact 0 slipping: v1' = (2 (f1 - 1) - (f0 - 1))
    / 5 = 0.18 > 0: FORWARD. With both slipping, v0' = (3 (f0 - 1) - (f1 - 1)) / 5 = -0.04: cart
    0 stops at once and is held, F0 = f0 - (f1 - 1) / 3, from then on (one switch, at t = 0+).
    The largest-ratio release this engine used before held contact 0 from the start with no
    switch; the kernel decides as here (tests/test_engines.py compares the two)."""
    pushes = np.array([1.1, 1.5])
    contacts = [Contact(2, Classic(Fc=1.0, Fv=0.0), "zero"), Contact(3, Classic(Fc=1.0, Fv=0.0))]
    res = simulate_contacts(
        _coupled(pushes), [0.0] * 4, (0.0, 1.0), contacts, rtol=1e-10, atol=1e-12
    )
    assert res.status == "ok"
    assert res.mode[0].tolist() == [FORWARD, FORWARD]
    assert res.n_events == 1 and res.event_times[0] < 1e-9
    after = res.t > 1e-9
    assert np.all(res.mode[after] == [STUCK, FORWARD])
    np.testing.assert_allclose(
        res.friction[after, 0], pushes[0] - (pushes[1] - 1.0) / 3.0, atol=1e-12
    )
    np.testing.assert_allclose(res.friction[after, 1], 1.0, rtol=0, atol=0)
    # cart 1 accelerates at (M^-1 (f - F))_1 = (-(f0 - F0) + 2 (f1 - 1)) / 5 = (f1 - 1) / 3
    t = res.t[-1]
    assert res.x[-1, 3] == pytest.approx((pushes[1] - 1.0) / 3.0 * t, rel=1e-8)
    assert abs(res.x[-1, 2]) < 1e-12


def test_a_coupled_contact_exactly_at_its_limit_holds_while_the_other_slips():
    """Contact 0 slipping forward (f0 = 1.5 > Fc0 = 1), contact 1 held with the required force
    F1 = f1 - (f0 - Fc0) / 2 (the slip acceleration of row 1 of M^-1 (f - F) zero); with
    f1 = Fc1 + (f0 - Fc0) / 2 = 1.25 that force is exactly Fc1 = 1 (binary fractions: no
    rounding). Contact 1 holds (the strict rule let it slip, into an acceleration of 0)."""
    pushes = np.array([1.5, 1.25])
    contacts = [Contact(2, Classic(Fc=1.0, Fv=0.0)), Contact(3, Classic(Fc=1.0, Fv=0.0))]
    res = simulate_contacts(_coupled(pushes), [0.0] * 4, (0.0, 1.0), contacts)
    assert res.status == "ok" and res.n_events == 0
    assert np.all(res.mode == [FORWARD, STUCK])
    assert np.all(res.x[:, 3] == 0.0)
    np.testing.assert_allclose(res.friction[:, 1], 1.0, rtol=0, atol=1e-15)


def test_a_karnopp_contact_clipped_at_fs_leaves_the_other_one_held_by_a_re_solved_force():
    """Two coupled carts with Karnopp friction (Fs = 1), both in their band at rest, pushed by
    f = (3, 0.5): holding both needs F = f, over Fs at cart 0, so F0 = Fs and cart 1's force is
    solved again with it: F1 = f1 - (f0 - Fs) / 2 = -0.5 (row 1 of M^-1 (f - F) = 0), inside
    +-Fs, so cart 1 stays exactly still while cart 0 accelerates at (3 (f0 - Fs) - (f1 - F1)) / 5
    = 1 m/s^2 (until its velocity leaves the band, after 1 ms). (The kernel keeps cart 1's
    first-solve force f1 = 0.5 there, which leaves it an acceleration of -0.4:
    tests/test_engine_routing.py pins that divergence.)"""
    from sim.friction import Karnopp

    pushes = np.array([3.0, 0.5])
    band = Karnopp(Fc=0.5, Fs=1.0, Fv=0.0, dv=1e-3)
    res = simulate_contacts(
        _coupled(pushes), [0.0] * 4, (0.0, 5e-4), [Contact(2, band), Contact(3, band)]
    )
    assert res.status == "ok"
    np.testing.assert_allclose(res.friction[:, 0], 1.0, rtol=0, atol=0)
    np.testing.assert_allclose(res.friction[:, 1], -0.5, rtol=0, atol=1e-15)
    assert np.all(np.abs(res.x[:, 3]) < 1e-15)
    np.testing.assert_allclose(res.x[:, 2], res.t * 1.0, rtol=1e-9, atol=1e-15)
