"""Closed-loop simulation of the generated SIPC controllers with friction.

``import sim; sim.simulate("noc3", "lugre", x0=(0, 0.3488, 0, 0), t_final=30.0)`` works: the
heavy modules are imported on first use (PEP 562 module ``__getattr__``), so ``import sim`` and
``sim --help`` stay instant. ``sim.simulate`` is the callable module :mod:`sim.simulate`
(calling it calls :func:`sim.simulate.simulate`).
"""

from __future__ import annotations

import importlib

__all__ = ["SimulationResult", "prepare", "run", "simulate", "versions"]

#: Public name -> (module, attribute or None for the module itself).
_LAZY = {
    "simulate": ("sim.simulate", None),
    "prepare": ("sim.simulate", "prepare"),
    "run": ("sim.simulate", "run"),
    "SimulationResult": ("sim.simulate", "SimulationResult"),
    "versions": ("sim.provenance", "versions"),
}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'sim' has no attribute {name!r}")
    module_name, attribute = _LAZY[name]
    module = importlib.import_module(module_name)
    return module if attribute is None else getattr(module, attribute)


def __dir__():
    return sorted(set(globals()) | set(__all__))
