"""Plants from sympy.physics.mechanics and from a mass matrix: against independent derivations."""

import numpy as np
import pytest
import sympy as sp
from sympy.physics import mechanics as me

from synth import Contact, Plant, synthesize
from synth.errors import SynthesisError
from synth.plant import PlantError
from synth.plants import sipc
from synth.taylor import taylor_terms


def _sipc_bodies():
    """Eq. (1) as bodies: a cart (M1) and a uniform rod of length 2 l (M2), theta = 0 upright,
    the cart force u - F (F the cart-ground friction)."""
    X, theta = me.dynamicsymbols("X theta")
    u, F = me.dynamicsymbols("u F")
    M1, M2, l, g = sp.symbols("M1 M2 l g", positive=True)
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    cart = O.locatenew("C", X * N.x)
    cart.set_vel(N, X.diff() * N.x)
    A = N.orientnew("A", "Axis", [-theta, N.z])
    A.set_ang_vel(N, -theta.diff() * N.z)
    G = cart.locatenew("G", l * A.y)
    G.v2pt_theory(cart, N, A)
    rod = me.RigidBody("rod", G, A, M2, (me.inertia(A, 0, 0, M2 * l**2 / 3), G))
    bodies = [me.Particle("cart", cart, M1), rod]
    loads = [(cart, (u - F) * N.x), (G, -M2 * g * N.y)]
    params = {M1: 0.815, M2: 0.210, l: 0.305, g: 9.81}
    return (X, theta), (u, F), N, bodies, loads, params


def _sipc_lagrange():
    q, (u, F), N, bodies, loads, params = _sipc_bodies()
    lm = me.LagrangesMethod(me.Lagrangian(N, *bodies), list(q), forcelist=loads, frame=N)
    lm.form_lagranges_equations()
    contact = Contact("cart", velocity=q[0].diff(), force=F)
    return Plant.from_mechanics(
        lm,
        [u],
        params,
        name="sipc_lagrange",
        contacts=[contact],
        units={q[0]: "m", "theta": "rad", q[0].diff(): "m/s", F: "N"},
        failure=abs(q[1]) > sp.pi / 2,
        typical={q[1]: 0.35},
    )


def _assert_same_taylor_terms(a, b, degree, tol=1e-12):
    ta, tb = a.taylor_terms(degree), b.taylor_terms(degree)
    for k in range(degree + 1):
        scale = max(1.0, np.abs(tb[k]).max())
        np.testing.assert_allclose(ta[k], tb[k], rtol=0, atol=tol * scale)


def test_lagrange_sipc_has_q_then_qdot_states_and_the_taylor_terms_of_eq_1():
    plant = _sipc_lagrange()
    assert plant.state_names == ("X", "theta", "Xdot", "thetadot")
    assert plant.input_names == ("u",) and tuple(map(str, plant.contact_forces)) == ("F",)
    (contact,) = plant.contacts
    assert contact.velocity == plant.states[2]
    X, theta, Xdot, _ = plant.states
    assert plant.units == {X: "m", theta: "rad", Xdot: "m/s", plant.contact_forces[0]: "N"}
    assert plant.failure == (abs(theta) > sp.pi / 2) and plant.typical == {theta: 0.35}
    # the library SIPC solves eq. (1) by its adjugate, symbolically: an independent route
    _assert_same_taylor_terms(plant, sipc(), 5)


def test_kane_sipc_has_q_then_u_states_and_the_same_taylor_terms():
    (X, theta), (u, F), N, bodies, loads, params = _sipc_bodies()
    v, w = me.dynamicsymbols("v w")
    # speeds v = X', w = theta' (Kane); re-state the velocities in terms of them
    cart, rod = bodies[0].point, bodies[1]
    cart.set_vel(N, v * N.x)
    rod.frame.set_ang_vel(N, -w * N.z)
    rod.masscenter.v2pt_theory(cart, N, rod.frame)
    km = me.KanesMethod(N, q_ind=[X, theta], u_ind=[v, w], kd_eqs=[X.diff() - v, theta.diff() - w])
    km.kanes_equations(bodies, loads)
    plant = Plant.from_mechanics(km, [u], params, contacts=[Contact("cart", velocity=v, force=F)])
    assert plant.state_names == ("X", "theta", "v", "w")
    _assert_same_taylor_terms(plant, sipc(), 5)


def test_series_solve_matches_the_taylor_terms_of_the_explicit_lu_solution():
    """M^-1 F by series (the synthesis route) against sympy's LU solve expanded term by term."""
    th1, th2, w1, w2, u = sp.symbols("th1 th2 w1 w2 u", real=True)
    a, b = sp.symbols("a b", positive=True)
    M = sp.Matrix([[2 + a * sp.cos(th2), 1 + sp.cos(th2)], [1 + sp.cos(th2), 1 + b * th1**2]])
    f = sp.Matrix([sp.sin(th1) + u + w1 * w2 * sp.sin(th2), sp.sin(th1 + th2) - w1**2 * th2])
    plant = Plant.from_mass_matrix([th1, th2], [w1, w2], M, f, [u], {a: 0.5, b: 0.3})
    ref = taylor_terms(plant.rhs, plant.states + plant.inputs, 6, plant.parameters)
    got = plant.taylor_terms(6)
    for k in range(7):
        np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-12)


def test_a_mass_matrix_singular_at_the_equilibrium_is_refused():
    q, w, u, c = sp.symbols("q w u c", real=True)
    with pytest.raises(PlantError, match="singular at the equilibrium"):
        Plant.from_mass_matrix([q], [w], [[sp.sin(q)]], [u], [u])
    plant = Plant.from_mass_matrix([q], [w], [[c + q**2]], [sp.sin(q) + u], [u], {c: 1.0})
    with pytest.raises(SynthesisError, match="singular at the equilibrium"):
        synthesize(plant, np.eye(2), [[1.0]], 3, parameters={"c": 0.0})


def test_mechanics_input_errors_name_the_problem():
    q, w, u = sp.symbols("q w u", real=True)
    with pytest.raises(PlantError, match="LagrangesMethod or KanesMethod"):
        Plant.from_mechanics(object(), [u])
    x = me.dynamicsymbols("x")
    N = me.ReferenceFrame("N")
    P = me.Point("P")
    P.set_vel(N, x.diff() * N.x)
    lm = me.LagrangesMethod(me.Lagrangian(N, me.Particle("p", P, 1)), [x], frame=N)
    with pytest.raises(PlantError, match="form the equations first"):
        Plant.from_mechanics(lm, [u])
    z = me.dynamicsymbols("z")  # a dynamicsymbol that is nothing of the plant
    with pytest.raises(PlantError, match="neither coordinates, speeds, inputs"):
        Plant.from_mass_matrix([q], [w], [[1]], [z + u], [u])
    with pytest.raises(PlantError, match="velocity s is not a state"):
        Plant.from_mass_matrix(
            [q], [w], [[1]], [u - z], [u], contacts=[Contact("c", velocity=sp.Symbol("s"), force=z)]
        )
    with pytest.raises(PlantError, match="1 x 1 for 2 speeds"):
        Plant.from_mass_matrix([q, w], [u, w], [[1]], [u, u], [u])


def test_compiled_dynamics_of_a_mass_matrix_plant_equal_a_numeric_solve(build_c):
    """The emitted C (sympy's unsimplified LU solve, CSE'd) against numpy's solve of
    M(x) a = forcing(x, u) at random states, inputs and parameters."""
    import ctypes

    from synth.emit.c import dynamics_c
    from synth.plants import furuta

    plant = furuta()
    c_src, h_src = dynamics_c(plant, "dyn")
    fn = build_c({"dyn.c": c_src, "dyn.h": h_src}).dyn
    pointer = ctypes.POINTER(ctypes.c_double)
    fn.argtypes, fn.restype = [pointer] * 4, None
    symbols = list(plant.states) + list(plant.inputs) + list(plant.parameters)
    zero = {F: 0 for F in plant.contact_forces}
    mass = sp.lambdify(symbols, plant.mass_matrix.tolist(), modules="math")
    forcing = sp.lambdify(symbols, list(plant.forcing.subs(zero)), modules="math")
    rng = np.random.default_rng(5)
    defaults = np.array(list(plant.parameters.values()))
    xdot = (ctypes.c_double * plant.n)()
    for _ in range(20):
        x, u = rng.uniform(-2, 2, plant.n), rng.uniform(-5, 5, plant.m)
        p = defaults * rng.uniform(0.5, 1.5, defaults.size)
        fn(*[(ctypes.c_double * len(v))(*v) for v in (x, u, p)], xdot)
        args = (*x, *u, *p)
        want = np.linalg.solve(np.array(mass(*args)), np.array(forcing(*args)))
        np.testing.assert_allclose(xdot[:2], x[2:], rtol=1e-15)
        np.testing.assert_allclose(xdot[2:], want, rtol=1e-10, atol=1e-10)


def test_contact_dynamics_of_a_mass_matrix_plant_equal_a_numeric_solve(build_c):
    """``NAME_contacts`` (f(x, u, p, F), what sim integrates with friction) against numpy's
    solve of M(x) a = forcing(x, u, F) with random contact torques; its failure margin is
    |alpha| - pi/2."""
    import ctypes

    from synth.emit.c import contact_dynamics_c
    from synth.plants import furuta

    plant = furuta()
    c_src, h_src = contact_dynamics_c(plant, "dyn_contacts")
    lib = build_c({"dyn_contacts.c": c_src, "dyn_contacts.h": h_src})
    fn, failure = lib.dyn_contacts, lib.dyn_contacts_failure
    pointer = ctypes.POINTER(ctypes.c_double)
    fn.argtypes, fn.restype = [pointer] * 5, None
    failure.argtypes, failure.restype = [pointer], ctypes.c_double
    forces = list(plant.contact_forces)
    symbols = list(plant.states) + list(plant.inputs) + list(plant.parameters) + forces
    mass = sp.lambdify(symbols, plant.mass_matrix.tolist(), modules="math")
    forcing = sp.lambdify(symbols, list(plant.forcing), modules="math")
    rng = np.random.default_rng(6)
    defaults = np.array(list(plant.parameters.values()))
    xdot = (ctypes.c_double * plant.n)()
    for _ in range(20):
        x, u = rng.uniform(-2, 2, plant.n), rng.uniform(-5, 5, plant.m)
        p, F = defaults * rng.uniform(0.5, 1.5, defaults.size), rng.uniform(-0.01, 0.01, 2)
        fn(*[(ctypes.c_double * len(v))(*v) for v in (x, u, p, F)], xdot)
        args = (*x, *u, *p, *F)
        want = np.linalg.solve(np.array(mass(*args)), np.array(forcing(*args)))
        np.testing.assert_allclose(xdot[:2], x[2:], rtol=1e-15)
        np.testing.assert_allclose(xdot[2:], want, rtol=1e-10, atol=1e-10)
        margin = failure((ctypes.c_double * plant.n)(*x))
        assert margin == pytest.approx(abs(x[1]) - np.pi / 2, abs=1e-15)


def test_a_mechanics_plant_whose_equilibrium_is_not_at_zero_is_refused():
    q, w, u = sp.symbols("q w u", real=True)
    tilted = Plant.from_mass_matrix([q], [w], [[2 + sp.cos(q)]], [sp.cos(q) + u], [u])
    with pytest.raises(SynthesisError, match="not an equilibrium"):
        synthesize(tilted, np.eye(2), [[1.0]], 3)


def test_exact_precision_of_a_mass_matrix_plant_rounds_the_double_result():
    from synth.plants import furuta

    plant = furuta()
    double = synthesize(plant, np.eye(4), [[1.0]], 3)
    exact = synthesize(plant, np.eye(4), [[1.0]], 3, precision="exact")
    for k, c in exact.feedback_terms.items():
        np.testing.assert_allclose(c, double.feedback_terms[k], rtol=1e-9, atol=1e-9)
