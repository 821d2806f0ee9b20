"""C and CasADi backends agree with independent evaluations of the same mathematics.

Oracles: polynomials are evaluated term by term as ``c * prod(x ** e)`` from the exponent
table (not through the hierarchical monomials the emitters use) and also through
``Controller.feedback``; plant dynamics through ``sympy.lambdify(modules="math")`` of the
declared right-hand side.
"""

import ctypes
import math
import re
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from synth import polynomials as poly
from synth.controller import Controller
from synth.emit.c import (
    controller_c,
    dynamics_c,
    dynamics_jacobian_c,
    expand_multiple_angles,
)
from synth.emit.casadi import (
    UnsupportedExpressionError,
    controller_function,
    dynamics_function,
    sympy_to_casadi,
    value_function,
)
from synth.plant import Plant
from synth.plants import scalar_cubic, sipc, two_input

SAMPLES = 1000
DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def random_controller(n, m, degree, seed, names=None, inputs=None):
    """A Controller with random coefficients, about a third of them exactly zero."""
    rng = np.random.default_rng(seed)

    def coefficients(shape):
        c = rng.standard_normal(shape) * 10.0 ** rng.uniform(-6, 2, shape)
        c[rng.random(shape) < 0.3] = 0.0
        return c

    feedback = {k: coefficients((m, poly.count(n, k))) for k in range(1, degree + 1)}
    value = {k: coefficients((poly.count(n, k),)) for k in range(2, degree + 2)}
    return Controller(
        plant_name="random",
        state_names=tuple(names or (f"x{i + 1}" for i in range(n))),
        input_names=tuple(inputs or (f"u{j + 1}" for j in range(m))),
        parameters={"a": 0.5},
        Q=np.eye(n),
        R=np.eye(m),
        K=feedback[1],
        P=np.eye(n),
        degree=degree,
        method="albrekht",
        value_terms=value,
        feedback_terms=feedback,
    )


def termwise(terms, X):
    """``(values, scale)``: sum and sum of absolute values of the terms ``c * prod(x ** e)``."""
    n = X.shape[1]
    total = scale = 0.0
    for k, c in terms.items():
        c = np.atleast_2d(c)
        monomials = np.prod(X[:, None, :] ** poly.exponents(n, k)[None], axis=2)
        total = total + monomials @ c.T
        scale = scale + np.abs(monomials) @ np.abs(c).T
    return total, scale


def call_controller(lib, name, X, m):
    fn = getattr(lib, name)
    fn.argtypes = [DOUBLE_P, DOUBLE_P]
    fn.restype = None
    out = np.empty((X.shape[0], m))
    u = (ctypes.c_double * m)()
    for i, x in enumerate(X):
        xs = (ctypes.c_double * X.shape[1])(*x)
        fn(xs, u)
        out[i] = u[:]
    return out


CASES = [
    ("sipc_like", 4, 1, 5, ("X", "theta", "Xdot", "thetadot"), ("u",)),
    ("two_by_two", 2, 2, 5, None, None),
]


@pytest.mark.parametrize("name, n, m, degree, states, inputs", CASES)
def test_compiled_controller_matches_termwise_polynomial(
    build_c, name, n, m, degree, states, inputs
):
    controller = random_controller(n, m, degree, seed=n, names=states, inputs=inputs)
    c_src, h_src = controller_c(controller, name)
    lib = build_c({f"{name}.c": c_src, f"{name}.h": h_src})
    X = np.random.default_rng(1).uniform(-1.5, 1.5, (SAMPLES, n))
    U = call_controller(lib, name, X, m)
    expected, scale = termwise(controller.feedback_terms, X)
    assert np.all(np.abs(U - expected) <= 1e-12 * scale)
    assert np.all(np.abs(U - controller.feedback(X)) <= 1e-12 * scale)


@pytest.mark.parametrize("name, n, m, degree, states, inputs", CASES)
def test_saved_casadi_functions_match_termwise_polynomials(
    tmp_path, name, n, m, degree, states, inputs
):
    controller = random_controller(n, m, degree, seed=10 + n, names=states, inputs=inputs)
    controller_function(controller, name).save(str(tmp_path / "u.casadi"))
    value_function(controller, name + "_value").save(str(tmp_path / "v.casadi"))
    f = ca.Function.load(str(tmp_path / "u.casadi"))
    g = ca.Function.load(str(tmp_path / "v.casadi"))
    assert (f.name_in(), f.name_out()) == (["x"], ["u"])
    X = np.random.default_rng(2).uniform(-1.5, 1.5, (SAMPLES, n))
    U = np.array(f(X.T)).T
    expected, scale = termwise(controller.feedback_terms, X)
    assert np.all(np.abs(U - expected) <= 1e-12 * scale)
    assert np.all(np.abs(U - controller.feedback(X)) <= 1e-12 * scale)
    V = np.array(g(X.T)).ravel()
    expected, scale = termwise(controller.value_terms, X)
    assert np.all(np.abs(V - expected[:, 0]) <= 1e-12 * scale[:, 0])


def test_controller_c_computes_each_monomial_once_and_omits_zero_coefficients():
    controller = random_controller(4, 1, 3, seed=3, names=("X", "theta", "Xdot", "thetadot"))
    source, _ = controller_c(controller, "law")
    declared = re.findall(r"const double (m_\w+) = (\w+) \* (\w+);", source)
    assert len({d[0] for d in declared}) == len(declared)  # each monomial computed once
    for name, parent, _ in declared:  # ... from an already computed parent
        assert parent in ("X", "theta", "Xdot", "thetadot") or source.index(
            f"const double {parent} ="
        ) < source.index(f"const double {name} =")
    for k, c in controller.feedback_terms.items():
        terms = source.split(f"/* degree {k} */", 1)[1].split("/*", 1)[0]
        assert len(re.findall(r"^\s+[+-] ", terms, flags=re.M)) == np.count_nonzero(c)
    assert "m_X_theta_Xdot = m_X_theta * Xdot;  /* X*theta*Xdot */" in source


def test_controller_c_prints_coefficients_that_read_back_exactly():
    controller = random_controller(2, 2, 3, seed=4)
    source, _ = controller_c(controller, "law")
    printed = {float(tok) for tok in re.findall(r"[+-] ([0-9.e+-]+) \*", source)}
    stored = {abs(float(v)) for c in controller.feedback_terms.values() for v in c.ravel() if v}
    assert printed == stored


def test_controller_c_of_zero_law_compiles_without_warnings(build_c):
    controller = random_controller(3, 1, 2, seed=5)
    zero = Controller(
        **{
            **controller.__dict__,
            "feedback_terms": {k: np.zeros_like(c) for k, c in controller.feedback_terms.items()},
        }
    )
    lib = build_c(dict(zip(("z.c", "z.h"), controller_c(zero, "z"), strict=True)))
    assert np.all(call_controller(lib, "z", np.ones((2, 3)), 1) == 0.0)


def test_controller_c_renames_states_that_clash_with_c_names(build_c):
    controller = random_controller(3, 1, 3, seed=6, names=("x", "u", "double"), inputs=("u",))
    lib = build_c(dict(zip(("k.c", "k.h"), controller_c(controller, "k"), strict=True)))
    X = np.random.default_rng(6).uniform(-1, 1, (50, 3))
    expected, scale = termwise(controller.feedback_terms, X)
    assert np.all(np.abs(call_controller(lib, "k", X, 1) - expected) <= 1e-12 * scale)


def test_emitted_c_has_no_timestamp_or_path():
    controller = random_controller(2, 1, 2, seed=7)
    texts = [*controller_c(controller, "law"), *dynamics_c(sipc(), "dyn")]
    for text in texts:
        assert "/tmp" not in text and "/work" not in text and "/home" not in text
        assert not re.search(r"\b20\d\d-\d\d-\d\d\b", text)


def test_controller_c_rejects_names_that_are_not_identifiers():
    with pytest.raises(ValueError, match="C identifier"):
        controller_c(random_controller(2, 1, 1, seed=8), "not-a-name")


# ---------------------------------------------------------------------------------------------
# Dynamics


def dynamics_samples(plant, rng):
    params = np.array(list(plant.parameters.values()))
    X = rng.uniform(-2.0, 2.0, (SAMPLES, plant.n))
    U = rng.uniform(-5.0, 5.0, (SAMPLES, plant.m))
    P = params * rng.uniform(0.5, 1.5, (SAMPLES, params.size))
    return X, U, P


def lambdified(plant):
    symbols = list(plant.states) + list(plant.inputs) + list(plant.parameters)
    return sp.lambdify(symbols, list(plant.rhs), modules="math")


def close(actual, expected):
    return np.all(np.abs(actual - expected) <= 1e-12 * np.maximum(np.abs(expected), 1.0))


def trig_and_parameter_divisions():
    """Multiple angles with and without their base angle, divisions by parameter expressions."""
    x1, x2 = sp.symbols("x1 x2", real=True)
    u = sp.Symbol("u", real=True)
    a, b = sp.symbols("a b", positive=True)
    rhs = sp.Matrix(
        [
            sp.cos(2 * x1) / a + sp.cos(x1) * x2 - sp.sin(3 * x1) / (a * b),
            sp.sin(x1) + sp.sin(2 * x2) / b**2 + u / (a + b),
        ]
    )
    return Plant([x1, x2], [u], rhs, parameters={a: 0.7, b: 1.3}, name="trig_divisions")


PLANTS = [sipc, two_input, lambda: scalar_cubic(1), trig_and_parameter_divisions]
PLANT_IDS = ["sipc", "two_input", "scalar_cubic", "trig_divisions"]


@pytest.mark.parametrize("make_plant", PLANTS, ids=PLANT_IDS)
def test_compiled_dynamics_match_lambdified_sympy(build_c, make_plant):
    plant = make_plant()
    c_src, h_src = dynamics_c(plant, "dyn")
    lib = build_c({"dyn.c": c_src, "dyn.h": h_src})
    fn = lib.dyn
    fn.argtypes = [DOUBLE_P, DOUBLE_P, DOUBLE_P, DOUBLE_P]
    fn.restype = None
    f = lambdified(plant)
    X, U, P = dynamics_samples(plant, np.random.default_rng(11))
    xdot = (ctypes.c_double * plant.n)()
    for x, u, p in zip(X, U, P, strict=True):
        arrays = [(ctypes.c_double * max(len(v), 1))(*v) for v in (x, u, p)]
        fn(*arrays, xdot)
        assert close(np.array(xdot[:]), np.array(f(*x, *u, *p), dtype=float))


@pytest.mark.parametrize("make_plant", PLANTS, ids=PLANT_IDS)
def test_compiled_dynamics_jacobians_match_sympy_derivatives(build_c, make_plant):
    plant = make_plant()
    c_src, h_src = dynamics_jacobian_c(plant, "jac")
    lib = build_c({"jac.c": c_src, "jac.h": h_src})
    fn = lib.jac
    fn.argtypes = [DOUBLE_P] * 5
    fn.restype = None
    symbols = list(plant.states) + list(plant.inputs) + list(plant.parameters)
    f = sp.Matrix(plant.rhs)
    A = sp.lambdify(symbols, f.jacobian(list(plant.states)).tolist(), modules="math")
    B = sp.lambdify(symbols, f.jacobian(list(plant.inputs)).tolist(), modules="math")
    X, U, P = dynamics_samples(plant, np.random.default_rng(13))
    n, m = plant.n, plant.m
    a, b = (ctypes.c_double * (n * n))(), (ctypes.c_double * (n * m))()
    for x, u, p in zip(X, U, P, strict=True):
        arrays = [(ctypes.c_double * max(len(v), 1))(*v) for v in (x, u, p)]
        fn(*arrays, a, b)
        assert close(np.array(a[:]), np.array(A(*x, *u, *p), dtype=float).ravel())
        assert close(np.array(b[:]), np.array(B(*x, *u, *p), dtype=float).ravel())


@pytest.mark.parametrize("make_plant", PLANTS, ids=PLANT_IDS)
def test_saved_casadi_dynamics_match_lambdified_sympy(tmp_path, make_plant):
    plant = make_plant()
    dynamics_function(plant, "dyn").save(str(tmp_path / "dyn.casadi"))
    f = ca.Function.load(str(tmp_path / "dyn.casadi"))
    assert f.name_in() == ["x", "u", "p"] and f.name_out() == ["xdot"]
    X, U, P = dynamics_samples(plant, np.random.default_rng(12))
    actual = np.array(f.map(SAMPLES)(X.T, U.T, P.T)).T
    g = lambdified(plant)
    expected = np.array([g(*x, *u, *p) for x, u, p in zip(X, U, P, strict=True)], dtype=float)
    assert close(actual, expected)


def test_dynamics_c_shares_sin_and_cos_instead_of_calling_them_on_multiple_angles():
    source, _ = dynamics_c(sipc(), "sipc_dynamics")
    assert "sin(2*theta)" not in source
    assert source.count("sin(theta)") == 1 and source.count("cos(theta)") == 1
    source, _ = dynamics_c(trig_and_parameter_divisions(), "dyn")
    assert "cos(2*x1)" not in source and "sin(3*x1)" not in source
    assert "sin(2*x2)" in source  # neither sin(x2) nor cos(x2) to share: left as it is


def test_expand_multiple_angles_is_an_identity():
    x = sp.Symbol("x", real=True)
    expr = sp.sin(2 * x) + sp.cos(3 * x) * sp.sin(x) - sp.sin(-2 * x) * sp.cos(x)
    expanded = expand_multiple_angles(expr)
    assert not expanded.has(sp.sin(2 * x)) and not expanded.has(sp.cos(3 * x))
    assert sp.simplify(sp.expand_trig(expr) - expanded) == 0
    for value in np.linspace(-3.0, 3.0, 13):
        assert math.isclose(float(expr.subs(x, value)), float(expanded.subs(x, value)),
                            rel_tol=1e-13, abs_tol=1e-13)  # fmt: skip


def test_dynamics_c_divides_by_parameters_once_per_call():
    source, _ = dynamics_c(sipc(), "sipc_dynamics")
    assert "const double inv_l = 1.0/l;" in source
    assert re.search(r"/\s*l\b", source.split("inv_l = 1.0/l;")[1]) is None
    body = dynamics_c(trig_and_parameter_divisions(), "dyn")[0].split("{", 1)[1]
    definitions = re.findall(r"const double (inv\w*) = 1\.0/", body)
    assert set(definitions) >= {"inv_a"} and len(definitions) >= 3  # 1/a, 1/b^2, 1/(a + b)
    statements = body.split("xdot[0]", 1)[1]
    assert "/" not in re.sub(r"/\*.*?\*/", "", statements)  # no division left in xdot


def test_dynamics_c_uses_named_locals_and_parameter_order():
    source, header = dynamics_c(sipc(), "sipc_dynamics")
    for i, name in enumerate(("X", "theta", "Xdot", "thetadot")[1:], start=1):
        assert f"const double {name} = x[{i}];" in source
    for i, name in enumerate(("M1", "M2", "l", "g")):
        assert f"const double {name} = p[{i}];" in source
    assert "const double t0 = " in source  # common subexpressions were shared
    assert (
        "void sipc_dynamics(const double *x, const double *u, const double *p, double *xdot);"
        in header
    )


def test_sympy_translator_covers_each_supported_function():
    z = sp.Symbol("z")
    cases = {
        sp.sin(z): math.sin,
        sp.cos(z): math.cos,
        sp.tan(z): math.tan,
        sp.exp(z): math.exp,
        sp.log(z): math.log,
        sp.sqrt(z): math.sqrt,
        sp.tanh(z): math.tanh,
        sp.Abs(z - 1): lambda v: abs(v - 1),
        sp.sign(z - 1): lambda v: math.copysign(1, v - 1),
        z ** sp.Rational(3, 2) + z**-3 + sp.pi * z / 7: lambda v: v**1.5 + v**-3 + math.pi * v / 7,
        z**z: lambda v: v**v,
    }
    zs = ca.SX.sym("z")
    for expr, reference in cases.items():
        f = ca.Function("f", [zs], [sympy_to_casadi(expr, {z: zs})])
        for v in (0.3, 0.7, 1.9):
            assert float(f(v)) == pytest.approx(reference(v), rel=1e-14), expr


def test_sympy_translator_names_the_unsupported_node():
    z = sp.Symbol("z")
    with pytest.raises(UnsupportedExpressionError, match="gamma"):
        sympy_to_casadi(sp.gamma(z), {z: ca.SX.sym("z")})
    with pytest.raises(UnsupportedExpressionError, match="symbol w"):
        sympy_to_casadi(z + sp.Symbol("w"), {z: ca.SX.sym("z")})


SAVE_SCRIPT = """
import sys
from synth.emit.casadi import dynamics_function
from synth.plants import sipc
dynamics_function(sipc(), "sipc_dynamics").save(sys.argv[1])
"""


def test_casadi_save_is_byte_identical_within_and_across_processes(tmp_path):
    f = dynamics_function(sipc(), "sipc_dynamics")
    f.save(str(tmp_path / "a.casadi"))
    f.save(str(tmp_path / "b.casadi"))
    dynamics_function(sipc(), "sipc_dynamics").save(str(tmp_path / "c.casadi"))
    subprocess.run([sys.executable, "-c", SAVE_SCRIPT, str(tmp_path / "d.casadi")], check=True)
    blobs = {(tmp_path / f"{k}.casadi").read_bytes() for k in "abcd"}
    assert len(blobs) == 1


def test_large_controller_c_loops_over_tables_and_matches_python(build_c, monkeypatch):
    from synth.emit import c_tables

    controller = random_controller(24, 2, 3, seed=9)
    used = c_tables.used_monomials(controller.feedback_terms)
    assert used > c_tables.TABLE_THRESHOLD  # 24 states, degree 3: the table form
    c_src, h_src = controller_c(controller, "big")
    assert "static const double coef3[" in c_src and "for (t = 0;" in c_src
    assert c_src.count("\n") < 2000 + used // 2  # tables, not one line per term
    lib = build_c({"big.c": c_src, "big.h": h_src})
    X = np.random.default_rng(2).uniform(-1.5, 1.5, (200, 24))
    U = call_controller(lib, "big", X, 2)
    expected, scale = termwise(controller.feedback_terms, X)
    assert np.all(np.abs(U - expected) <= 1e-12 * scale)
    assert np.all(np.abs(U - controller.feedback(X)) <= 1e-12 * scale)
    # the same law below the threshold: the unrolled form, the same values
    monkeypatch.setattr(c_tables, "TABLE_THRESHOLD", used)
    monkeypatch.setattr("synth.emit.c.TABLE_THRESHOLD", used)
    unrolled, header = controller_c(controller, "big")
    assert "coef3" not in unrolled
    lib2 = build_c({"big.c": unrolled, "big.h": header})
    assert np.all(np.abs(call_controller(lib2, "big", X, 2) - U) <= 1e-12 * scale)
