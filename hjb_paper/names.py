"""The paper's names for the SIPC's states and metrics, mapped on the generic ones by state name.

The paper speaks of "the cart" and "the pendulum"; the generic simulator knows only the plant's
states (:mod:`sim.facts`): the cart is the state ``X``, the pendulum the state ``theta``. So
the paper's ``cart_error_energy`` (fig. 5b, ``int X^2 dt``) is :func:`sim.metrics.summary`'s
``error_energy_X``, its ``pendulum_settling_time`` the summary's ``settling_time_theta``, and
the figures' panel ``pendulum_error_energy`` is :func:`sim.metrics.cumulative_error_energy`
over ``states=("theta",)``.

    from hjb_paper.names import paper_metrics
    paper_metrics(result.metrics)["cart_error_energy"]   # = result.metrics["error_energy_X"]
"""

from __future__ import annotations

__all__ = ["BODIES", "CART_MASS", "ENERGY_PANELS", "METRIC_KINDS", "cart_mass", "paper_metrics"]

#: The paper's bodies and the SIPC state that is each one's coordinate (eq. (1)).
BODIES = {"cart": "X", "pendulum": "theta"}
#: The SIPC parameter that is the cart's mass (Table 1's M1): the mass its contact acts on.
CART_MASS = "M1"
#: Per-state metrics of :func:`sim.metrics.summary` the paper names per body:
#: ``<body>_<kind>`` is the summary's ``<kind>_<state>``.
METRIC_KINDS = ("error_energy", "settling_time")
#: Figure panels of running error energies and the states each integrates (figs. 5b and 6b;
#: ``error_energy`` the sum of section 3C).
ENERGY_PANELS = {
    "cart_error_energy": (BODIES["cart"],),
    "pendulum_error_energy": (BODIES["pendulum"],),
    "error_energy": (BODIES["cart"], BODIES["pendulum"]),
}


def paper_metrics(metrics: dict) -> dict:
    """``metrics`` (:func:`sim.metrics.summary` of an SIPC run) with the paper's names added:
    ``cart_error_energy``, ``cart_settling_time``, ``pendulum_error_energy`` and
    ``pendulum_settling_time``, each the summary's entry of the body's state (a run with no
    summary, e.g. one that fell at ``t0``, gets none)."""
    out = dict(metrics)
    for body, state in BODIES.items():
        for kind in METRIC_KINDS:
            generic = f"{kind}_{state}"
            if generic in metrics:
                out[f"{body}_{kind}"] = metrics[generic]
    return out


def cart_mass(generated=None) -> float:
    """The cart's mass (kg): the default of the SIPC parameter :data:`CART_MASS` in the
    manifest of ``generated`` (default the generated set; Table 1's 0.815 kg)."""
    from sim.artifacts import generated_dir
    from sim.facts import plant_facts

    return plant_facts(generated_dir(generated), "sipc").parameter_defaults[CART_MASS]
