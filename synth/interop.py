"""python-control interop: plants and controllers as ``control.NonlinearIOSystem``.

``control`` (python-control, pinned in the ``dev`` extra) is imported only here, on use.
Cost conventions: ours is ``∫ x'Qx + u'Ru`` (no 1/2), ``control.lqr`` minimises the same
integral, so both give the same gain; ours is written ``u = Kx``, python-control's
``u = -K x``: ``K_ours = -K_control``, and the Riccati solutions are equal.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

__all__ = ["plant_iosystem", "controller_iosystem"]


def _control():
    try:
        import control
    except ImportError:  # pragma: no cover - control is in the dev extra
        raise ImportError(
            "to_iosystem needs python-control: pip install 'control==0.10.2' (the dev extra)"
        ) from None
    return control


def plant_iosystem(plant, parameters=None):
    """``plant`` as a ``control.NonlinearIOSystem``: states and outputs ``x``, inputs ``u`` then
    the contact forces (0 gives the design model); ``parameters`` override the defaults.

    A mass-matrix plant is evaluated as ``M(x)^-1 forcing`` by a numeric solve at each call
    (its symbolic LU form is left to the emitters)."""
    control = _control()
    values = plant.resolve_parameters(parameters)
    variables = list(plant.states) + list(plant.inputs) + list(plant.contact_forces)
    n = plant.n
    if plant.mass_matrix is None:
        f = sp.lambdify(variables, list(plant.full_rhs.subs(values)), modules="numpy")

        def update(t, x, u, params):
            return np.array(f(*x, *u), dtype=float).ravel()

    else:
        kin = sp.lambdify(variables, list(plant.kinematics), modules="numpy")
        mass = sp.lambdify(variables, sp.Matrix(plant.mass_matrix).subs(values), "numpy")
        forcing = sp.lambdify(variables, list(plant.forcing.subs(values)), modules="numpy")
        r = plant.mass_matrix.shape[0]

        def update(t, x, u, params):
            args = (*x, *u)
            M = np.array(mass(*args), dtype=float).reshape(r, r)
            rhs = np.array(forcing(*args), dtype=float).ravel()
            q = np.array(kin(*args), dtype=float).reshape(n - r)
            return np.concatenate([q, np.linalg.solve(M, rhs)])

    inputs = list(plant.input_names) + [str(F) for F in plant.contact_forces]
    return control.nlsys(
        update,
        lambda t, x, u, params: np.asarray(x, dtype=float),
        states=list(plant.state_names),
        inputs=inputs,
        outputs=list(plant.state_names),
        name=plant.name,
    )


def controller_iosystem(controller, name=None):
    """The feedback law ``u(x)`` as a static ``control.NonlinearIOSystem``: inputs the states,
    outputs ``u``, no states of its own."""
    control = _control()
    return control.nlsys(
        None,
        lambda t, x, u, params: controller.feedback(np.asarray(u, dtype=float)),
        inputs=list(controller.state_names),
        outputs=list(controller.input_names),
        name=name or f"{controller.plant_name}_law",
    )
