"""An unstable viscous Burgers equation by finite differences, as polynomial coefficients.

    z_t = ν z_xx - z z_x + μ z + Σ_l χ_l(x) u_l(t),   x ∈ (0, 1),   z(0) = z(1) = 0,

on ``n`` interior points ``x_i = i h``, ``h = 1 / (n + 1)``: second differences for ``z_xx``
and the conservative central difference ``(z z_x)_i ≈ (z_{i+1}² - z_{i-1}²) / (4h)``, whose
quadratic term conserves ``Σ z_i²`` (so the nonlinearity moves energy, the linear part
decides stability). The linearisation has eigenvalues ``μ - 4ν sin²(jπh/2)/h²``: with the
defaults ``ν = 0.05``, ``μ = 1`` the first mode grows (rate ``≈ 1 - ν π² = 0.51``). Each
actuator ``χ_l`` is the indicator of an interval. Built by
:meth:`synth.Plant.from_polynomial` in Kronecker form (sparse), no sympy.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from synth.plant import PlantError
from synth.polynomial_plant import PolynomialPlant, from_polynomial

__all__ = ["burgers", "DEFAULT_ACTUATORS"]

#: one actuator on each of two intervals of (0, 1)
DEFAULT_ACTUATORS = ((0.2, 0.4), (0.6, 0.8))


def burgers(
    n: int = 128,
    nu: float = 0.05,
    mu: float = 1.0,
    actuators: Sequence[tuple[float, float]] = DEFAULT_ACTUATORS,
) -> PolynomialPlant:
    """The discretised Burgers plant (module docstring): ``n`` states, one input per interval."""
    if n < 2:
        raise PlantError("the Burgers discretisation needs n >= 2 interior points")
    h = 1.0 / (n + 1)
    x = h * np.arange(1, n + 1)
    main = np.full(n, mu - 2.0 * nu / h**2)
    off = np.full(n - 1, nu / h**2)
    A = sp.diags([off, main, off], [-1, 0, 1], format="csr")
    rows, cols, vals = [], [], []
    for i in range(n):
        if i + 1 < n:  # - z_{i+1}^2 / (4h)
            rows.append(i)
            cols.append((i + 1) * n + (i + 1))
            vals.append(-1.0 / (4.0 * h))
        if i >= 1:  # + z_{i-1}^2 / (4h)
            rows.append(i)
            cols.append((i - 1) * n + (i - 1))
            vals.append(1.0 / (4.0 * h))
    F2 = sp.csr_matrix((vals, (rows, cols)), shape=(n, n * n))
    B = np.column_stack([((x >= a) & (x <= b)).astype(float) for a, b in actuators])
    if not B.any(axis=0).all():
        raise PlantError("an actuator interval contains no grid point")
    return from_polynomial(
        drift=[A, F2],
        input_map=[B],
        name=f"burgers_n{n}",
        state_names=[f"z{i + 1}" for i in range(n)],
        input_names=[f"u{l + 1}" for l in range(B.shape[1])],
    )
