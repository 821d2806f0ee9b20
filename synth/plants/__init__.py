"""Built-in plants."""

from synth.plants.dipc import dipc
from synth.plants.examples import scalar_cubic, two_input
from synth.plants.furuta import furuta
from synth.plants.sipc import sipc, sipc_viscous

__all__ = ["sipc", "sipc_viscous", "scalar_cubic", "two_input", "furuta", "dipc", "BUILTIN"]

BUILTIN = {
    "sipc": sipc,
    "sipc_viscous": sipc_viscous,
    "scalar_cubic": scalar_cubic,
    "two_input": two_input,
    "furuta": furuta,
    "dipc": dipc,
}
