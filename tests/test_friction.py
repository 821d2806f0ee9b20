"""Friction models of sim.friction against closed forms written out here (Table 2, eqs. 2-6)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim import friction as fr

# Table 2, typed from the paper, not read from the module under test.
FV, FC, FS, VS, SIGMA0, SIGMA1 = 3.0, 0.431, 0.844, 0.105, 121.0, 70.0
CART = 0.815


def stribeck(v):
    return FC + (FS - FC) * math.exp(-((v / VS) ** 2))


def test_defaults_are_table_2():
    assert (fr.Classic().Fc, fr.Classic().Fv) == (FC, FV)
    e = fr.Exponential()
    assert (e.Fc, e.Fs, e.vs, e.Fv) == (FC, FS, VS, FV)
    lu = fr.LuGre()
    assert (lu.Fc, lu.Fs, lu.vs, lu.sigma0, lu.sigma1, lu.Fv) == (FC, FS, VS, SIGMA0, SIGMA1, FV)


def test_classic_slip_force_is_coulomb_plus_viscous_eq2():
    v = np.array([-0.7, -1e-9, 1e-9, 0.2])
    expected = [FC * math.copysign(1, vi) + FV * vi for vi in v]
    np.testing.assert_allclose(fr.Classic().slip_force(v), expected, rtol=1e-15)


def test_exponential_slip_force_follows_stribeck_curve_eq3():
    v = np.array([-0.3, -VS, 0.02, VS, 1.0])
    expected = [stribeck(vi) * math.copysign(1, vi) + FV * vi for vi in v]
    np.testing.assert_allclose(fr.Exponential().slip_force(v), expected, rtol=1e-14)
    # at v = vs the Stribeck bump has decayed by 1/e
    assert fr.Exponential().sliding_magnitude(VS) == pytest.approx(FC + (FS - FC) / math.e)


def test_static_limits_are_fs_for_exponential_and_fc_for_classic():
    assert fr.Exponential().breakaway_force == FS
    assert fr.Classic().breakaway_force == FC
    assert fr.Karnopp().breakaway_force == FS
    assert fr.NoFriction().breakaway_force == 0.0


def test_smoothing_is_explicit_and_uses_tanh():
    plain = fr.Classic()
    smooth = plain.smoothed(0.01)
    assert not plain.is_smoothed and smooth.is_smoothed
    assert plain.smoothing_width is None  # the original is untouched
    v = np.linspace(-0.05, 0.05, 11)
    np.testing.assert_allclose(smooth.slip_force(v), FC * np.tanh(v / 0.01) + FV * v, rtol=1e-14)
    e = fr.Exponential().smoothed(0.02)
    expected = [stribeck(vi) * math.tanh(vi / 0.02) + FV * vi for vi in v]
    np.testing.assert_allclose(e.slip_force(v), expected, rtol=1e-14)


def test_smoothing_dynamic_models_is_refused():
    with pytest.raises(ValueError, match="static models only"):
        fr.LuGre().smoothed(0.01)


def test_from_name_builds_each_model_with_overrides():
    kinds = {
        "none": fr.NoFriction,
        "classic": fr.Classic,
        "exponential": fr.Exponential,
        "lugre": fr.LuGre,
        "dahl": fr.Dahl,
        "karnopp": fr.Karnopp,
    }
    for name, cls in kinds.items():
        assert type(fr.from_name(name)) is cls
    assert fr.from_name("LuGre", sigma1=1.0).sigma1 == 1.0
    assert fr.from_name("karnopp", dv=1e-3).dv == 1e-3


def test_from_name_rejects_unknown_name_and_parameter():
    with pytest.raises(ValueError, match="unknown friction model 'stribeck'.*classic"):
        fr.from_name("stribeck")
    with pytest.raises(ValueError, match="no parameter sigma0"):
        fr.from_name("classic", sigma0=1.0)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: fr.Classic(Fc=-0.1), "Fc must be >= 0"),
        (lambda: fr.Classic(Fv=-3.0), "Fv must be >= 0"),
        (lambda: fr.Exponential(Fs=0.3), "Fs must be >= Fc"),
        (lambda: fr.Exponential(vs=0.0), "vs must be > 0"),
        (lambda: fr.LuGre(sigma0=0.0), "sigma0 must be > 0"),
        (lambda: fr.LuGre(sigma0=-121.0), "sigma0 must be > 0"),
        (lambda: fr.LuGre(sigma1=-1.0), "sigma1 must be >= 0"),
        (lambda: fr.LuGre(Fs=0.2), "Fs must be >= Fc"),
        (lambda: fr.LuGre(vs=-0.1), "vs must be > 0"),
        (lambda: fr.Dahl(sigma0=0.0), "sigma0 must be > 0"),
        (lambda: fr.Karnopp(dv=0.0), "dv must be > 0"),
        (lambda: fr.Classic(Fc=math.nan), "Fc must be finite"),
        (lambda: fr.Classic().smoothed(0.0), "smoothing_width must be > 0"),
    ],
)
def test_invalid_parameters_raise_one_line_value_error(make, message):
    with pytest.raises(ValueError, match=message) as info:
        make()
    assert "\n" not in str(info.value)


def _integrate_z(model, v, t_end, z0=0.0):
    sol = solve_ivp(
        lambda t, z: [model.state_derivative(v, z[0])],
        (0.0, t_end),
        [z0],
        method="LSODA",
        rtol=1e-11,
        atol=1e-14,
    )
    return sol.y[0, -1]


@pytest.mark.parametrize("v", [-0.4, -0.05, 0.02, 0.1, 0.6])
def test_lugre_steady_state_matches_stribeck_curve(v):
    model = fr.LuGre()
    # z relaxes at rate sigma0 |v| / h(v); integrate for 40 time constants
    z = _integrate_z(model, v, 40.0 * stribeck(v) / (SIGMA0 * abs(v)))
    expected = stribeck(v) * math.copysign(1, v) + FV * v
    assert float(model.force(v, z)) == pytest.approx(expected, rel=1e-9)
    assert float(model.steady_state_force(v)) == pytest.approx(expected, rel=1e-12)


def test_lugre_presliding_is_a_spring_of_stiffness_sigma0():
    # Move 20 um at a slow constant speed, then hold: with v = 0, F = sigma0 z exactly.
    model, v, x = fr.LuGre(), 1e-4, 2e-5
    z = _integrate_z(model, v, x / v)
    force_at_rest = float(model.force(0.0, z))
    # first-order deviation from the spring law: sigma0 x / (2 h(v)) = 0.14 %
    assert force_at_rest == pytest.approx(SIGMA0 * x, rel=5e-3)
    # exact: dz/dx = 1 - sigma0 z / h(v) at constant v > 0
    h = stribeck(v)
    assert z == pytest.approx(h / SIGMA0 * (1.0 - math.exp(-SIGMA0 * x / h)), rel=1e-8)


def test_dahl_steady_state_is_coulomb_plus_viscous():
    model = fr.Dahl()
    for v in (-0.2, 0.05):
        z = _integrate_z(model, v, 40.0 * FC / (SIGMA0 * abs(v)))
        assert float(model.force(v, z)) == pytest.approx(
            FC * math.copysign(1, v) + FV * v, rel=1e-9
        )


def test_karnopp_band_balances_applied_force_up_to_fs():
    k = fr.Karnopp(dv=1e-3)
    assert float(k.band_force(5e-4, 0.6)) == 0.6
    assert float(k.band_force(-5e-4, -2.0)) == -FS
    assert float(k.band_force(0.01, 0.6)) == pytest.approx(FC + FV * 0.01)


def test_lugre_presliding_damping_ratio_matches_closed_form():
    figures = fr.lugre_figures(mass=CART)
    assert figures.damping_ratio == pytest.approx(SIGMA1 / (2 * math.sqrt(SIGMA0 * CART)))
    assert figures.damping_ratio == pytest.approx(3.5245, abs=1e-4)
    assert figures.damping_ratio_with_viscous == pytest.approx(
        (SIGMA1 + FV) / (2 * math.sqrt(SIGMA0 * CART))
    )
    assert figures.natural_frequency == pytest.approx(math.sqrt(SIGMA0 / CART))
    for s in figures.presliding_eigenvalues:  # roots of m s^2 + (sigma1 + Fv) s + sigma0
        assert CART * s**2 + (SIGMA1 + FV) * s + SIGMA0 == pytest.approx(0.0, abs=1e-9)
    assert figures.fastest_time_constant == pytest.approx(
        1.0 / max(abs(s) for s in figures.presliding_eigenvalues)
    )


def _cycle_energy(model, cycles=3, v_slow=0.01, t_slow=1.5, v_fast=5.0):
    """Energy fed into the contact, ∫ F v dt, over the last cycle of: a slow glide that loads
    the bristles to ~Fs/sigma0, then a fast dash over half a Coulomb deflection length."""
    t_fast = 0.5 * FC / SIGMA0 / v_fast
    y = np.zeros(2)
    for _ in range(cycles):
        start = y[1]
        for v, duration in ((v_slow, t_slow), (v_fast, t_fast)):

            def f(t, y, v=v):
                return [model.state_derivative(v, y[0]), model.force(v, y[0]) * v]

            y = solve_ivp(f, (0, duration), y, method="LSODA", rtol=1e-10, atol=1e-13).y[:, -1]
    return y[1] - start


def test_table2_lugre_is_not_passive_and_a_cycle_returns_energy():
    figures = fr.lugre_figures(mass=CART)
    assert not figures.is_passive
    assert figures.passivity_bound == pytest.approx(FV * FC / (FS - FC))
    # counterexample: a periodic velocity (always >= 0) for which the contact gives energy back
    assert _cycle_energy(fr.LuGre()) < -0.1


def test_lugre_with_small_bristle_damping_is_passive_and_absorbs_energy():
    model = fr.LuGre(sigma1=1.0)
    assert fr.lugre_figures(model, mass=CART).is_passive
    assert _cycle_energy(model) > 0.0


def _release_cycle_energy(model, release, v_fast=1e5, v_slow=1e-4, cycles=4):
    """∫ F dx (the energy fed into the contact) over the last of ``cycles`` periodic cycles:
    a slow glide over 8 static deflections Fs/sigma0 (z loads to g(v_slow) ~ Fs/sigma0),
    then a release over ``release`` Coulomb deflections Fc/sigma0 at speed ``v_fast``.
    Integrated over distance x (v > 0 throughout): dz/dx = zdot / v, dE/dx = F."""
    legs = ((v_slow, 8.0 * FS / SIGMA0), (v_fast, release * FC / SIGMA0))
    y = np.zeros(2)
    for _ in range(cycles):
        start = y[1]
        for v, length in legs:

            def f(x, y, v=v):
                return [model.state_derivative(v, y[0]) / v, model.force(v, y[0])]

            y = solve_ivp(f, (0, length), y, method="LSODA", rtol=1e-12, atol=1e-15).y[:, -1]
    return y[1] - start


@pytest.mark.parametrize("factor", [0.95, 1.05])
def test_passivity_bound_is_where_fast_releases_start_returning_energy(factor):
    """Per unit release speed V the cycle returns sigma1 (Fs - Fc)/sigma0 (1 - e^-r) and
    viscous friction takes Fv r Fc / sigma0 (r the release length in Coulomb deflections), so
    for V large energy comes back for some r iff sigma1 > Fv Fc / (Fs - Fc): the bound of
    lugre_figures, located here to within 5 % by simulating the model's energy balance
    (V = 1e5 m/s: the speed-independent terms are then small beside the V terms)."""
    bound = fr.lugre_figures(mass=CART).passivity_bound
    model = fr.LuGre(sigma1=factor * bound)
    assert fr.lugre_figures(model, mass=CART).is_passive == (factor < 1)
    releases = np.linspace(0.01, 0.5, 50)  # the best release, ln(factor), lies inside
    worst = min(_release_cycle_energy(model, r) for r in releases)
    if factor < 1:
        assert worst > 0.0  # no release length returns energy
    else:
        assert worst < -0.1  # some release returns energy every cycle: not passive
