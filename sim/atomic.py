"""Atomic output: nothing a reader can see is ever half-written.

A file is written beside its destination and renamed over it (``os.replace`` is atomic on
POSIX); a folder is built as a whole in a sibling temporary folder and swapped in, and only
where the tool may write (:mod:`synth.files`: a folder is the tool's, by its marker, or
nobody's).

JSON written by sim goes through :func:`json_text`: numpy scalars and arrays become Python
numbers and lists, tuples lists, paths strings, and non-finite floats (NaN, +-inf) ``None``, so
no file ever holds the non-standard ``NaN``/``Infinity`` tokens.
"""

from __future__ import annotations

import json
import math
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
    "FolderError",
    "check_file",
    "check_folder",
    "json_safe",
    "json_text",
    "replace_folder",
    "write_bytes",
    "write_text",
]


def json_safe(obj):
    """``obj`` with plain JSON types only (module docstring); dict keys are kept."""
    import numpy as np

    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def json_text(obj, **kwargs) -> str:
    """``json.dumps(json_safe(obj), allow_nan=False, **kwargs)``: strict JSON text."""
    kwargs["allow_nan"] = False
    return json.dumps(json_safe(obj), **kwargs)
