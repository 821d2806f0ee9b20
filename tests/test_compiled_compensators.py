"""Each compensator of ``sim compensate`` runs in the compiled kernel as its Python class does
on the reference engine (issue 13, item 4).

The oracle is the Python class itself in the reference engine's loop (:mod:`sim.simulate`'s
compensator hook, scipy's integrator); the kernel runs the C of ``synth/kernel/compensators.h``
from the block :mod:`sim.compiled` writes for that object. Both runs at tight tolerances from
the paper's x0 under LuGre friction, the ANC methods on the frequencies of one identification
experiment.
"""

import shutil
from dataclasses import replace

import numpy as np
import pytest

from sim.compensators import METHODS
from sim.compensators.experiment import build, identify
from sim.simulate import prepare, run

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")

OPTIONS = dict(q=(100.0, 1.0, 1.0, 1.0), r=1.0)
X0 = (0.0, 0.3488, 0.0, 0.0)


@pytest.fixture(scope="module")
def identification():
    return identify("lqr", "lugre", X0, 40.0, count=4, transient=20.0, **OPTIONS)


@pytest.mark.parametrize("method", [m for m in METHODS if m != "none"])
def test_compiled_compensator_runs_as_its_python_class(identification, method):
    runs = {}
    for engine in ("reference", "compiled"):
        setup = prepare("lqr", "lugre", X0, 5.0, engine=engine, rtol=1e-11, atol=1e-13,
                        **OPTIONS)  # fmt: skip
        comp = build(method, setup, identification=identification)
        runs[engine] = run(replace(setup, compensator=comp))
    ref, compiled = runs["reference"], runs["compiled"]
    assert ref.config["solver"]["engine"] == "reference"
    assert compiled.config["solver"]["engine"] == "compiled"
    assert compiled.config["compensator"] == ref.config["compensator"]
    assert ref.status == compiled.status == "ok" and ref.t.shape == compiled.t.shape
    assert np.abs(compiled.x - ref.x).max() < 1e-7
    for key in ("force", "states", "measured", "command"):
        a, b = np.asarray(compiled.compensator[key]), np.asarray(ref.compensator[key])
        assert a.shape == b.shape, key
        assert np.abs(a - b).max(initial=0.0) < 1e-6 * max(1.0, np.abs(b).max(initial=0.0)), key
    if method in ("anc-force", "coulomb-ff", "lugre-observer", "dob"):
        assert np.abs(ref.compensator["force"]).max() > 0.05  # it acts


def test_a_compensator_the_kernel_has_not_takes_the_reference_engine():
    class Nudge:
        n_states = 0

        def initial_state(self):
            return np.zeros(0)

        def measurement(self, t, x, w):
            return x

        def force(self, t, x, w):
            return 0.01

        def derivative(self, t, x, w, u):
            return np.zeros(0)

    setup = prepare("lqr", "lugre", X0, 0.5, **OPTIONS)
    result = run(replace(setup, compensator=Nudge()))
    assert result.config["solver"]["engine"] == "reference"


def test_the_compiled_dob_observes_with_its_nominal_plant_not_the_simulated_one():
    # The observer's model is the design plant; the simulated cart is 1.5x heavier and the
    # pendulum 0.8x as long, so a kernel that used the simulated plant's constants (or none)
    # for the observer parts from the Python class.
    scales = {"M1": 1.5, "l": 0.8}
    runs = {}
    for engine in ("reference", "compiled"):
        setup = prepare("lqr", "lugre", X0, 3.0, engine=engine, rtol=1e-11, atol=1e-13,
                        parameter_scales=scales, **OPTIONS)  # fmt: skip
        assert setup.config["plant"]["parameters"] != setup.config["plant"]["design_parameters"]
        runs[engine] = run(replace(setup, compensator=build("dob", setup)))
    ref, compiled = runs["reference"], runs["compiled"]
    assert compiled.config["solver"]["engine"] == "compiled"
    assert np.abs(compiled.x - ref.x).max() < 1e-7
    a, b = np.asarray(compiled.compensator["force"]), np.asarray(ref.compensator["force"])
    assert np.abs(a - b).max() < 1e-6 * max(1.0, np.abs(b).max())
