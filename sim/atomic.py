"""Atomic output: nothing a reader can see is ever half-written.

A file is written beside its destination and renamed over it (``os.replace`` is atomic on
POSIX); a folder is built as a whole in a sibling temporary folder and swapped in, and only
where the tool may write (:mod:`synth.files`: a folder is the tool's, by its marker, or
nobody's).

JSON written by sim goes through :func:`json_text`: numpy scalars and arrays become Python
numbers and lists, tuples lists, paths strings, and non-finite floats (NaN, +-inf) ``None``, so
no file ever holds the non-standard ``NaN``/``Infinity`` tokens.

Figures computed by simulation are written to the digits that carry meaning
(``json_text(doc, SIMULATION)``, :data:`SIMULATION`, :data:`BY_KEY`): their last bits follow
the CPU's libm paths, the digits written do not.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import PurePath

from synth.files import (  # re-exported: one implementation
    FolderError,
    check_file,
    check_folder,
    replace_folder,
    write_bytes,
    write_text,
)

__all__ = [
    "BY_KEY",
    "SIMULATION",
    "Digits",
    "FolderError",
    "check_file",
    "check_folder",
    "json_safe",
    "json_text",
    "replace_folder",
    "significant",
    "write_bytes",
    "write_text",
]


@dataclass(frozen=True)
class Digits:
    """How a float computed by simulation is written: rounded to ``significant`` decimal
    digits, and 0 where its magnitude is below ``floor`` (below the integrators' absolute
    tolerance a state carries no digit: 1.5e-323 on one machine, 0.0 on another)."""

    significant: int
    floor: float = 0.0

    def __call__(self, value: float) -> float:
        return 0.0 if abs(value) < self.floor else significant(value, self.significant)


#: Floats of the committed documents computed by simulation (the main job's docs/). The
#: integrators run at rtol 1e-8 (sim.simulate.RTOL): a perturbation of the last bit (another
#: libm path for sin or exp, a coefficient 1 ulp away) moves a result by a few times that,
#: where a step is accepted on one machine and rejected on another. Measured between two
#: machines on the 7 785 floats of docs/weight_sweep.json: error energies, amplitudes,
#: periods and fall times differ by up to 7.4e-7 (relative); 6 digits (a quantum of 1e-6 to
#: 1e-5) agreed on all of them, 7 digits on all but 3.
SIMULATION = Digits(6)
#: Keys whose figures carry fewer digits. ``final_x`` (|X| at t_final, m) of a run that keeps
#: moving follows the phase of its stick-slip or limit cycle, which drifts by up to 2e-4
#: (relative) between those machines: 2 digits, as the report prints it (``M 0.0052``); of a
#: run that settles it is below the absolute tolerance 1e-10 (sim.simulate.ATOL): 0.
#: Amplitudes of the compensation table (m): below the absolute tolerance (a LuGre observer's
#: 2e-18 m, a disturbance observer's 3e-13 m, which moved by 15 % between machines) they
#: are 0. The signal-level ANC's residual (``signal_amplitude``, ``cancellation_residual``) is
#: the difference of two signals 170 times its size: its 6th digit moved between a default
#: and a Sandybridge/non-FMA-libm run (0.000944437 against 0.000944438), so 4 digits.
BY_KEY = {
    "final_x": Digits(2, floor=1e-10),
    "physical_amplitude": Digits(6, floor=1e-10),
    "signal_amplitude": Digits(4, floor=1e-10),
    "cancellation_residual": Digits(4, floor=1e-10),
}


def significant(value: float, digits: int) -> float:
    """``value`` rounded to ``digits`` significant decimal digits: the double nearest to that
    decimal, which JSON prints as the decimal itself (``2.08244``, not ``2.082436532884241``)."""
    return float(f"{value:.{digits - 1}e}")


def json_safe(obj, digits: Digits | None = None, by_key: dict | None = None):
    """``obj`` with plain JSON types only (module docstring); dict keys are kept. With
    ``digits``, every finite float is written as :class:`Digits` says, those under a dict key
    of ``by_key`` as its entry says (integers and booleans are kept)."""
    import numpy as np

    by_key = by_key or {}
    if isinstance(obj, dict):
        return {k: json_safe(v, by_key.get(k, digits), by_key) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v, digits, by_key) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist(), digits, by_key)
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, float):
        if not math.isfinite(obj):
            return None
        return obj if digits is None else digits(obj)
    return obj


def json_text(obj, digits: Digits | None = None, **kwargs) -> str:
    """``json.dumps(json_safe(obj, digits, BY_KEY), allow_nan=False, **kwargs)``: strict JSON
    text; with ``digits`` (:data:`SIMULATION` for figures from simulation) its floats rounded,
    those under the keys of :data:`BY_KEY` as it says."""
    kwargs["allow_nan"] = False
    return json.dumps(json_safe(obj, digits, BY_KEY if digits is not None else None), **kwargs)
