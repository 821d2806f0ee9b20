"""The kernel's fixed C (synth/kernel/) on its own, and its registries against sim's.

- The fixed sources compile as they are, with the strictest flags, against a plant part written
  beside them (a cart-pendulum with one contact, and a plant without contacts or parameters).
- The C friction table (read from a built kernel) has the models, parameters and states of
  :mod:`sim.friction`, and each model's C functions give the force, the bristle rate, the
  breakaway force and the derivatives of its Python class (the reference, called, not copied).
- The C integrator table has the names :data:`sim.compiled.METHODS` lists.
- The plant part's functions, with the parameter-only subexpressions computed once
  (``plant_constants``) and a force that acts where an input does entering as ``u - F``,
  give the plant's ``full_rhs`` and its Jacobians (sympy, lambdified) at random parameters.
"""

import ctypes
import dataclasses
import shutil
import subprocess

import numpy as np
import pytest
import sympy as sp

from sim.cbuild import FP_FLAGS
from sim.compiled import METHODS, load_kernel
from sim.friction import MODEL_NAMES, from_name
from synth.emit.closed_loop import (
    KERNEL_DIR,
    KERNEL_SOURCES,
    _net_inputs,
    plant_part,
    simulated_plant,
)
from synth.plants import furuta, scalar_cubic, sipc

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

STRICT = ["-std=c99", "-O2", *FP_FLAGS, "-Wall", "-Wextra", "-Werror", "-Wconversion", "-pedantic"]


def _controller(plant, degree=1):
    from synth.albrekht import synthesize

    n, m = plant.n, plant.m
    return synthesize(plant, np.eye(n), np.eye(m), degree)


@pytest.mark.parametrize("plant", [sipc(), scalar_cubic()], ids=["sipc", "no_contacts"])
def test_fixed_sources_compile_as_they_are_against_a_plant_part(tmp_path, plant):
    plant = simulated_plant(plant)
    dims, plant_c = plant_part(_controller(plant), plant, f"{plant.name}_lqr")
    (tmp_path / "kernel_dims.h").write_text(dims)
    (tmp_path / "kernel_plant.c").write_text(plant_c)
    assert set(KERNEL_SOURCES) <= {p.name for p in KERNEL_DIR.iterdir()}
    cmd = ["cc", *STRICT, f"-I{tmp_path}", "-c", str(KERNEL_DIR / "kernel.c"), "-o",
           str(tmp_path / "kernel.o")]  # fmt: skip
    build = subprocess.run(cmd, capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", build.stderr
    symbols = subprocess.run(["nm", str(tmp_path / "kernel.o")], capture_output=True, text=True)
    if symbols.returncode == 0:  # the public names before the amalgamation renames them
        for name in ("kernel_init", "kernel_step", "kernel_simulate", "kernel_linearize"):
            assert f" T {name}" in symbols.stdout


#: the plant part's static functions, exported with the constants filled per call
PLANT_SHIM = r"""
#include <math.h>
#include <string.h>
#include "kernel.h"
#define M_PI 3.14159265358979323846
#include "kernel_plant.c"
void shim_dynamics(const double *x, const double *uf, const double *p, double *xdot)
{
    kernel_constants_t k;
    plant_constants(p, &k);
    plant_dynamics(x, uf, p, &k, xdot);
}
void shim_jacobian(const double *x, const double *uf, const double *p, double *A, double *B)
{
    kernel_constants_t k;
    plant_constants(p, &k);
    plant_jacobian(x, uf, p, &k, A, B);
}
void shim_columns(const double *x, const double *uf, const double *p, double *xdot, double *C)
{
    kernel_constants_t k;
    plant_constants(p, &k);
    plant_columns(x, uf, p, &k, xdot, C);
}
"""


def _dipc_joints():
    from pathlib import Path

    from synth.specs import load_plant

    return load_plant(f"{Path(__file__).resolve().parents[1] / 'examples' / 'dipc.py'}:dipc_joints")


@pytest.mark.filterwarnings("ignore::synth.errors.ValidityWarning")  # the law is not tested
@pytest.mark.parametrize("make", [sipc, furuta, _dipc_joints], ids=["sipc", "furuta", "dipc"])
def test_plant_part_with_hoisted_constants_gives_the_plants_equations(tmp_path, make):
    plant = simulated_plant(make())
    dims, plant_c = plant_part(_controller(plant), plant, f"{plant.name}_lqr")
    (tmp_path / "kernel_dims.h").write_text(dims)
    (tmp_path / "kernel_plant.c").write_text(plant_c)
    (tmp_path / "shim.c").write_text(PLANT_SHIM)
    lib = tmp_path / "shim.so"
    # the law, the failure predicate and the tables are not the shim's: unused here
    cmd = ["cc", *STRICT, "-Wno-unused-function", "-fPIC", "-shared", f"-I{tmp_path}",
           f"-I{KERNEL_DIR}", "-o", str(lib),
           str(tmp_path / "shim.c"), "-lm"]  # fmt: skip
    build = subprocess.run(cmd, capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", build.stderr
    shim = ctypes.CDLL(str(lib))
    forces = list(plant.contact_forces)
    n, m, k = plant.n, plant.m, len(forces)
    params = list(plant.parameters)
    inputs = [*plant.inputs, *forces]
    f = sp.Matrix(plant.full_rhs)
    exact = sp.lambdify(
        [list(plant.states), inputs, params],
        [f, f.jacobian(list(plant.states)), f.jacobian(inputs)],
    )
    rng = np.random.default_rng(3)
    for _ in range(5):
        # parameters away from their defaults: constants computed from this p, not baked in
        p = np.array([float(plant.parameters[q]) * rng.uniform(0.5, 2.0) for q in params])
        x, uf = rng.uniform(-1.0, 1.0, n), rng.uniform(-1.0, 1.0, m + k)
        want_f, want_A, want_B = (np.asarray(v, dtype=float) for v in exact(x, uf, p))
        got = {name: np.zeros(size) for name, size in
               [("f", n), ("A", n * n), ("B", n * (m + k)), ("g", n), ("C", n * k)]}  # fmt: skip
        ptr = {key: v.ctypes.data_as(ctypes.c_void_p) for key, v in got.items()}
        args = [a.ctypes.data_as(ctypes.c_void_p) for a in (x, uf, p)]
        shim.shim_dynamics(*args, ptr["f"])
        shim.shim_jacobian(*args, ptr["A"], ptr["B"])
        if k:
            shim.shim_columns(*args, ptr["g"], ptr["C"])
            np.testing.assert_allclose(got["g"], want_f.ravel(), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(got["C"], want_B[:, m:].ravel(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got["f"], want_f.ravel(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got["A"], want_A.ravel(), rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(got["B"], want_B.ravel(), rtol=1e-12, atol=1e-12)


@pytest.mark.filterwarnings("ignore::synth.errors.ValidityWarning")
def test_a_force_acting_where_the_input_does_enters_as_their_difference():
    """The SIPC's cart friction opposes the force on the cart: f depends on u - F alone, formed
    once; the DIPC's joint torques act where no input does, so only its cart pairs."""
    plant = simulated_plant(sipc())
    (u,), (force,) = plant.inputs, plant.contact_forces
    assert _net_inputs(plant) == [(u, force)]
    _, plant_c = plant_part(_controller(plant), plant, "sipc_lqr")
    dynamics = plant_c.split("static void plant_dynamics", 1)[1].split("\n}", 1)[0]
    assert "const double u_minus_F = -F + u_;" in dynamics
    assert "F*" not in dynamics and "*F" not in dynamics  # F only through the difference
    assert "1.0/l" not in dynamics and "const double l = p[2];" not in dynamics  # hoisted
    dipc = simulated_plant(_dipc_joints())
    cart = next(c.force for c in dipc.contacts if c.name == "cart")
    assert _net_inputs(dipc) == [(dipc.inputs[0], cart)]


@pytest.fixture(scope="module")
def kernel():
    return load_kernel("sipc_lqr")


def test_friction_table_has_the_models_of_sim_friction(kernel):
    assert tuple(kernel.friction_models) == MODEL_NAMES
    for name, model in kernel.friction_models.items():
        reference = from_name(name)
        fields = {f.name for f in dataclasses.fields(reference)} - {"smoothing_width"}
        assert set(model.parameters) == fields, name
        assert model.n_states == reference.n_states, name
        assert (model.kind == "dynamic") == reference.is_dynamic, name
    assert set(kernel.friction_parameter_names) >= {
        p for m in kernel.friction_models.values() for p in m.parameters
    }


def test_integrator_table_has_the_methods_sim_names(kernel):
    assert tuple(kernel.methods) == METHODS


_FORCE = ctypes.CFUNCTYPE(
    ctypes.c_double, ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double,
    ctypes.POINTER(ctypes.c_double),
)  # fmt: skip
_DERIVATIVES = ctypes.CFUNCTYPE(
    None, ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_void_p
)
_OF_FP = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p)
_RATE = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p, ctypes.c_double)


def _c_functions(kernel, name):
    from sim.compiled import _CFriction

    table = (_CFriction * len(kernel.friction_models)).in_dll(
        kernel._lib, f"{kernel.name}_friction_models"
    )
    row = table[kernel.friction_models[name].code]
    return (_FORCE(row.force), _DERIVATIVES(row.derivatives), _OF_FP(row.breakaway),
            _RATE(row.rate))  # fmt: skip


def _block(kernel, model):
    """The kernel's parameter block of ``model``: its parameters in order, then 1 / vs."""
    values = [float(getattr(model, n, 0.0)) for n in kernel.friction_parameter_names]
    vs = getattr(model, "vs", 1.0)
    return np.array([*values, 1.0 / vs])


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_each_c_friction_model_gives_the_force_of_its_python_class(kernel, name):
    """Moving at v (mode = sign v), state z: the C force and bristle rate against the Python
    class's ``slip_force`` (static) or ``force`` and ``state_derivative`` (dynamic), its
    ``breakaway_force``, and the C derivatives against central differences of the C force."""
    force, derivatives, breakaway, rate = _c_functions(kernel, name)
    params = {"Fc": 0.3, "Fs": 0.5, "vs": 0.07, "Fv": 1.5, "sigma0": 90.0, "sigma1": 20.0}
    params["dv"] = 1e-3
    fields = {f.name for f in dataclasses.fields(from_name(name))}
    model = from_name(name, **{k: v for k, v in params.items() if k in fields})
    fp = _block(kernel, model)
    at = fp.ctypes.data
    assert breakaway(at) == pytest.approx(model.breakaway_force, rel=1e-15)
    rng = np.random.default_rng(7)
    for v, z in zip(rng.uniform(-0.4, 0.4, 25), rng.uniform(-4e-3, 4e-3, 25), strict=True):
        mode = 1 if v > 0 else -1
        zdot = ctypes.c_double(0.0)
        got = force(at, mode, v, z, ctypes.byref(zdot))
        if model.is_dynamic:
            assert got == pytest.approx(float(model.force(v, z)), rel=1e-13, abs=1e-15)
            assert zdot.value == pytest.approx(float(model.state_derivative(v, z)), rel=1e-13,
                                               abs=1e-15)  # fmt: skip
            assert rate(at, v) * abs(z) == pytest.approx(
                abs(v * z) / float(model.g(v) if hasattr(model, "g") else model.Fc / model.sigma0),
                rel=1e-12,
            )
        else:
            assert got == pytest.approx(float(model.slip_force(v)), rel=1e-13, abs=1e-15)
            assert zdot.value == 0.0
        d = (ctypes.c_double * 4)()
        derivatives(at, mode, v, z, d)
        step = 1e-7
        for k, (dv, dz) in enumerate([(step, 0.0), (0.0, step)]):
            up, down = ctypes.c_double(), ctypes.c_double()
            f_up = force(at, mode, v + dv, z + dz, ctypes.byref(up))
            f_down = force(at, mode, v - dv, z - dz, ctypes.byref(down))
            scale = max(1.0, abs(d[k]))
            assert d[k] == pytest.approx((f_up - f_down) / (2 * step), abs=1e-5 * scale)
            assert d[2 + k] == pytest.approx((up.value - down.value) / (2 * step),
                                             abs=1e-5 * max(1.0, abs(d[2 + k])))  # fmt: skip
