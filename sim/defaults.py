"""Defaults of the generic simulator written once (the paper's initial state and weights are
:mod:`hjb_paper.defaults`; a run starts from the plant manifest's ``initial_state``)."""

from __future__ import annotations

__all__ = ["MAX_FREQUENCIES"]

#: most ANC frequencies (``sim compensate --count``): each adds two regressor columns and a
#: filtered-x state; a limit cycle shows its fundamental and a few harmonics
MAX_FREQUENCIES = 64
