"""Where a synthesised series can be trusted: the HJB residual along rays (issue 11).

The Al'brekht series solves the HJB equation ``min_u H = 0``, ``H = ∇V f(x, u) + x'Qx + u'Ru``,
degree by degree; away from the origin the neglected degrees dominate and the law stops being
optimal (or stabilising). The estimate here measures that directly, with the plant's full
``f``, not its Taylor terms:

- **Scales.** ``x = S z`` with ``S = diag(s_i)``, ``s_i = 1 / sqrt(P_ii)`` (the extent of the
  LQR level set ``x'Px = 1`` along ``x_i``), so that every direction of ``z`` is comparable
  whatever the units or weights.
- **Rays.** The ``2n`` axis directions ``±e_i`` and :data:`RANDOM_RAYS` unit directions of a
  fixed-seed normal draw, each scanned at the radii :data:`RADII` (``|z|`` from 1e-3 to 1e2,
  ten per decade).
- **Residual ratio.** ``|H(x, u(x))| / (|∇V f| + x'Qx + u'Ru)``: 0 for an exact solution, 1
  when the terms no longer balance at all. A ray's radius is the last scanned ``|z|`` before
  the ratio first reaches :data:`RESIDUAL_FRACTION` (0.1).
- **Radius.** The smallest ray radius ``rho``: the series is trusted for ``|S^-1 x| <= rho``,
  which reaches ``rho s_i`` along ``x_i`` (the *extent*, in ``x_i``'s units). When no ray
  reaches the fraction, ``rho`` is the largest radius scanned (``bounded`` is False).
- **Warning.** When some extent is below :data:`WARN_FRACTION` (0.1) of the plant's typical
  magnitude of that state (:attr:`synth.plant.Plant.typical`, 1 in the state's units unless
  the plant says otherwise; for the SIPC the paper's ``theta0 = 0.35 rad``).
- **When.** :func:`synth.synthesize` estimates it for every controller (``ctrl.validity``,
  0.02-0.07 s for the SIPC at degrees 1-7) unless told not to (``validity=False``: weight
  sweeps, benchmarks) or, by default, when the scan would evaluate more than
  :data:`MAX_SCAN` monomial values (:func:`scan_size`: points times the value's monomials;
  measured: Burgers n = 20, degree 3, 3.9e7 values in 0.33 s CPU, 225 MB peak): the PDE-sized
  plants of ``Plant.from_polynomial`` (Burgers n = 128: 1.8e11), where the scan would cost
  more than the synthesis. ``validity=True`` estimates it whatever the size; the writers
  (``synth generate``/``sipc``/``design``) do.

SIPC, ``Q = I, R = 1``: trusted to ``|theta| <= 0.29, 0.58, 0.74 rad`` at degrees 1, 3, 5 (no
warning); ``Q = diag(1e8, 1, 1, 1), R = 1e-8`` only to ``1.9e-3 rad`` at degree 3 (warning;
``|X| <= 7.9e-4 m``), where the issue measured a residual of a third of the terms at
``theta = 0.01``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "MAX_SCAN",
    "RADII",
    "RANDOM_RAYS",
    "RESIDUAL_FRACTION",
    "WARN_FRACTION",
    "Validity",
    "describe",
    "estimate",
    "residual_ratio",
    "scan_size",
]

#: The HJB residual, as a fraction of the magnitude of its terms, that ends the trusted region.
RESIDUAL_FRACTION = 0.1
#: A design warns when its trusted extent along a state is below this fraction of the state's
#: typical magnitude.
WARN_FRACTION = 0.1
#: Radii ``|z|`` scanned along each ray (scaled coordinates, module docstring).
RADII = np.logspace(-3.0, 2.0, 51)
#: Rays beyond the ``2n`` axis directions (drawn once from a fixed seed).
RANDOM_RAYS = 32
_SEED = 20261217
#: Default limit of :func:`scan_size` for :func:`synth.synthesize` (module docstring, When).
MAX_SCAN = 50_000_000


@dataclass(frozen=True)
class Validity:
    """The trusted region of a controller (module docstring).

    Attributes
    ----------
    radius : ``rho``, in the scaled coordinates ``z = S^-1 x``.
    extent : state name -> ``rho s_i``, in the state's units.
    bounded : False when no ray reached the residual fraction (``rho`` is then a lower bound).
    typical : state name -> the plant's typical magnitude of the state.
    warning : one line when an extent is below ``WARN_FRACTION`` of its typical magnitude.
    """

    radius: float
    extent: dict
    bounded: bool
    typical: dict
    warning: str | None

    def as_dict(self) -> dict:
        """The coefficients file's ``validity`` field."""
        return {
            "method": (
                f"HJB residual along {RANDOM_RAYS} random and the axis rays in z = S^-1 x, "
                "s_i = 1/sqrt(P_ii): trusted while |H| < "
                f"{RESIDUAL_FRACTION:g} (|dV f| + x'Qx + u'Ru)"
            ),
            "residual_fraction": RESIDUAL_FRACTION,
            "radius": self.radius,
            "bounded": self.bounded,
            "extent": dict(self.extent),
            "typical": dict(self.typical),
            "warn_fraction": WARN_FRACTION,
            "warning": self.warning,
        }


def _numeric_rhs(plant, parameters: dict):
    """``f(X, U)`` for batches ``(N, n)``, ``(N, m)`` -> ``(N, n)``, the design's parameters."""
    if getattr(plant, "taylor", None) is not None:  # given by its polynomial coefficients
        from synth.polynomial_plant import evaluate_rhs

        return lambda X, U: evaluate_rhs(plant.taylor, X, U)
    import sympy as sp

    exprs = list(plant.numeric_rhs(parameters))
    fn = sp.lambdify(plant.states + plant.inputs, exprs, "numpy")

    def f(X, U):
        rows = fn(*X.T, *U.T)
        return np.stack([np.broadcast_to(np.asarray(r, dtype=float), X.shape[:1]) for r in rows], 1)

    return f


def residual_ratio(controller, f, X: np.ndarray) -> np.ndarray:
    """``|H| / (|∇V f| + x'Qx + u'Ru)`` at the rows of ``X`` (NaN where not finite)."""
    with np.errstate(all="ignore"):
        U = np.atleast_2d(controller.feedback(X)).reshape(len(X), controller.m)
        G = controller.value_gradient(X)
        drift = np.sum(G * f(X, U), axis=1)
        cost = np.einsum("ni,ij,nj->n", X, controller.Q, X)
        cost += np.einsum("ni,ij,nj->n", U, controller.R, U)
        return np.abs(drift + cost) / (np.abs(drift) + cost)


def _rays(n: int) -> np.ndarray:
    rng = np.random.default_rng(_SEED)
    rays = np.vstack([np.eye(n), rng.standard_normal((RANDOM_RAYS, n))])
    return rays / np.linalg.norm(rays, axis=1)[:, None]


def scan_size(n: int, degree: int) -> int:
    """Monomial values the scan of a degree-``degree`` controller of ``n`` states evaluates:
    its ``(2n + RANDOM_RAYS) * len(RADII)`` points times the monomials of the value's degrees
    2 to ``degree + 1`` (the value's gradient is evaluated on them; the law is smaller)."""
    from math import comb

    monomials = comb(n + degree + 1, n) - 1 - n  # degrees 2..degree+1
    return (2 * n + RANDOM_RAYS) * RADII.size * monomials


def estimate(controller, plant) -> Validity:
    """The :class:`Validity` of ``controller`` (synthesised on ``plant``; the design's
    parameters, ``controller.parameters``, are used)."""
    n = controller.n
    d = np.diag(np.asarray(controller.P, dtype=float))
    scales = np.where(d > 0.0, 1.0 / np.sqrt(np.where(d > 0.0, d, 1.0)), 1.0)
    f = _numeric_rhs(plant, controller.parameters)
    rays = _rays(n)
    X = (RADII[None, :, None] * rays[:, None, :] * scales).reshape(-1, n)
    ratio = residual_ratio(controller, f, X).reshape(len(rays), RADII.size)
    bad = ~(ratio < RESIDUAL_FRACTION)  # NaN counts as bad
    radius, bounded = float(RADII[-1]), False
    for row in bad:
        if row.any():
            first = int(np.argmax(row))
            # the last scanned radius before the fraction was reached; half the first radius
            # if it already was there (the region is then below the scan)
            ray_radius = float(RADII[first - 1]) if first else float(RADII[0]) / 2
            radius, bounded = min(radius, ray_radius), True
    names = controller.state_names
    extent = {name: radius * float(s) for name, s in zip(names, scales, strict=True)}
    typical_by_symbol = getattr(plant, "typical", {}) or {}
    typical = {str(k): float(v) for k, v in typical_by_symbol.items()}
    typical = {name: typical.get(name, 1.0) for name in names}
    worst = min(names, key=lambda name: extent[name] / typical[name])
    warning = None
    if extent[worst] < WARN_FRACTION * typical[worst]:
        warning = (
            f"the series is trusted only to |{worst}| <= {extent[worst]:.3g} "
            f"(HJB residual {RESIDUAL_FRACTION:g} of its terms), below {WARN_FRACTION:g} of "
            f"the plant's typical {worst} = {typical[worst]:g}: check the weights"
        )
    return Validity(radius=radius, extent=extent, bounded=bounded, typical=typical, warning=warning)


def describe(validity: dict, state_names=None) -> str:
    """One line of a coefficients file's ``validity`` field (``synth show``, ``synth sipc``),
    the extents in ``state_names`` order (the file sorts its keys)."""
    order = list(state_names or validity["extent"])
    extent = ", ".join(f"|{k}| <= {float(validity['extent'][k]):.3g}" for k in order)
    bound = "" if validity["bounded"] else "at least "
    return (
        f"validity: series trusted to {bound}|S^-1 x| <= {validity['radius']:.3g} "
        f"({extent}; HJB residual < {validity['residual_fraction']:g} of its terms)"
    )
