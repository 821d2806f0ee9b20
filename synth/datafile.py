"""Reading TOML and JSON data files with a bound on their nesting (standard library only).

``tomllib`` and ``json`` parse nested arrays and tables recursively: a file nested 5 000 deep
ends in a ``RecursionError`` whose traceback is thousands of lines. The files a user hands the
tools go through :func:`toml_loads` / :func:`json_loads`, which refuse
anything nested deeper than :data:`MAX_DEPTH` with one :class:`NestingError` line (a
``ValueError``, so both command lines report it as bad input, exit code 2): the configurations
(``synth --config``, ``sim sweep``, scenarios), ``synth show``'s coefficients file, the generated
folder's manifest, a sweep's ``sweep.json``, a weight sweep and the figures' results. No file
the tools write or ship is nested deeper than 5.
"""

from __future__ import annotations

import json
import tomllib

__all__ = ["MAX_DEPTH", "NestingError", "json_loads", "nesting_depth", "toml_load", "toml_loads"]

#: Deepest nesting of arrays and tables (objects) accepted in a data file.
MAX_DEPTH = 32


class NestingError(ValueError):
    """A data file nested deeper than :data:`MAX_DEPTH`."""


def nesting_depth(data) -> int:
    """Levels of nested lists and dicts in ``data`` (0 for a scalar); iterative."""
    depth, stack = 0, [(data, 1)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, list | tuple):
            children = item
        else:
            continue
        depth = max(depth, level)
        if depth > MAX_DEPTH:
            break
        stack.extend((child, level + 1) for child in children)
    return depth


def _checked(parse, text, source: str):
    message = f"{source}: nested deeper than {MAX_DEPTH} levels (MAX_DEPTH)"
    try:
        data = parse(text)
    except RecursionError:
        raise NestingError(message) from None
    if nesting_depth(data) > MAX_DEPTH:
        raise NestingError(message)
    return data


def toml_loads(text: str, source: str) -> dict:
    """``tomllib.loads(text)`` nested at most :data:`MAX_DEPTH` deep (``source`` names the
    file in the message). Raises ``tomllib.TOMLDecodeError`` or :class:`NestingError`."""
    return _checked(tomllib.loads, text, source)


def toml_load(fh, source: str) -> dict:
    """As :func:`toml_loads` for a file opened in binary mode (as ``tomllib.load``)."""
    return toml_loads(fh.read().decode(), source)


def json_loads(text: str, source: str):
    """``json.loads(text)`` nested at most :data:`MAX_DEPTH` deep. Raises ``ValueError``
    (``json.JSONDecodeError`` or :class:`NestingError`)."""
    return _checked(json.loads, text, source)
