"""Defaults of the generic simulator written once (the paper's initial state and weights are
:mod:`hjb_paper.defaults`; a run starts from the plant manifest's ``initial_state``)."""

from __future__ import annotations

__all__ = ["MAX_FREQUENCIES", "ROA_RANGES"]

#: most ANC frequencies (``sim compensate --count``): each adds two regressor columns and a
#: filtered-x state; a limit cycle shows its fundamental and a few harmonics
MAX_FREQUENCIES = 64

#: Default grid range of a region-of-attraction axis by the unit of its state (the
#: manifest's): an angle and an angular rate (the SIPC's theta and thetadot); an axis of
#: another unit needs a range given (``sim roa --range``, ``sim.roa.estimate(ranges=...)``).
ROA_RANGES = {"rad": (-1.2, 1.2), "rad/s": (-3.0, 3.0)}
