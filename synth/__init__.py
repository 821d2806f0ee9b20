"""hjb-synth: nonlinear optimal controllers from the Al'brekht series solution of the HJB equation.

Public API (imported lazily so that the command line starts instantly)::

    from synth import Plant, synthesize, plants
    ctrl = synthesize(plants.sipc(), Q=np.eye(4), R=[[1.0]], degree=3)
    ctrl.feedback(x), ctrl.value(x), ctrl.K, ctrl.P, ctrl.coefficients()
"""

from synth._version import __version__

__all__ = [
    "__version__",
    "Plant",
    "Contact",
    "PlantError",
    "synthesize",
    "Controller",
    "plants",
    "SynthesisError",
]

_LAZY = {
    "Plant": ("synth.plant", "Plant"),
    "Contact": ("synth.plant", "Contact"),
    "PlantError": ("synth.plant", "PlantError"),
    "synthesize": ("synth.albrekht", "synthesize"),
    "Controller": ("synth.controller", "Controller"),
    "SynthesisError": ("synth.errors", "SynthesisError"),
    "plants": ("synth.plants", None),
}


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'synth' has no attribute {name!r}")
    import importlib

    module_name, attr = _LAZY[name]
    module = importlib.import_module(module_name)
    value = module if attr is None else getattr(module, attr)
    globals()[name] = value
    return value
