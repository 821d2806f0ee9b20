"""Command-line argument reading shared by every ``sim`` subcommand.

One usage error (:class:`UsageError`, reported by :func:`sim.cli.main` as one line and exit
code 2) and one way to read numbers, integers and name lists, so that every option of every
subcommand rejects the same malformed text with the same message. Only the standard library
is imported: ``sim --help`` stays instant, and ``sim`` does not depend on ``synth``'s CLI.
"""

from __future__ import annotations

import argparse
import math

from synth.cli import join_negative_values  # one rule for both command lines

__all__ = [
    "MAX_WORKERS",
    "friction_option",
    "friction_params_option",
    "workers",
    "Parser",
    "UsageError",
    "integer",
    "integers",
    "join_negative_values",
    "names",
    "number",
    "numbers",
]


class UsageError(Exception):
    """Bad input: reported as one line ``sim: error: ...``, exit code 2."""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are :class:`UsageError` (not a usage dump + exit).

    No abbreviated options: ``sim sweep CONFIG --r 1`` would otherwise be ``--replay 1``.
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message):
        raise UsageError(message)


#: Most worker processes a command starts (``--workers``, ``--jobs``).
MAX_WORKERS = 256


def workers(text) -> int | None:
    """``--workers``: None (the CPU count) or an integer from 1 to :data:`MAX_WORKERS`."""
    return None if text is None else integer(text, "--workers", minimum=1, maximum=MAX_WORKERS)


def _plural(count: int, word: str) -> str:
    return f"{count} {word}" if count == 1 else f"{count} {word}s"


def numbers(
    text, option: str, count: int | None = None, *, positive: bool = False, finite: bool = True
) -> list[float]:
    """The comma-separated numbers of ``text`` (the value of ``option``).

    Parameters
    ----------
    text : the option's value. option : its name, e.g. ``"--x0"``, for the message.
    count : exactly this many numbers (any number, at least one, if None).
    positive : every number must be > 0. finite : no ``nan`` / ``inf`` (the default).

    Raises
    ------
    UsageError
        Not numbers, the wrong count, non-finite or (``positive``) not > 0.
    """
    what = "numbers" if count is None else _plural(count, "number")
    try:
        values = [float(v) for v in str(text).split(",")]
    except ValueError:
        raise UsageError(f"{option}: expected {what} (comma-separated), got {text!r}") from None
    if count is not None and len(values) != count:
        raise UsageError(f"{option}: expected {what}, got {text!r}")
    if finite and not all(math.isfinite(v) for v in values):
        raise UsageError(f"{option}: must be finite, got {text!r}")
    if positive and not all(v > 0 for v in values):
        raise UsageError(f"{option}: must be > 0, got {text!r}")
    return values


def number(text, option: str, *, positive: bool = False, finite: bool = True) -> float:
    """The single number of ``text``; as :func:`numbers` with ``count=1``."""
    return numbers(text, option, 1, positive=positive, finite=finite)[0]


def integers(
    text,
    option: str,
    count: int | None = None,
    *,
    minimum: int | None = None,
    maximum: int | None = None,
) -> list[int]:
    """The comma-separated integers of ``text``; ``2.5`` is an error, not 2.

    Raises
    ------
    UsageError
        Not integers, the wrong count, or one below ``minimum`` or above ``maximum``.
    """
    what = "integers" if count is None else _plural(count, "integer")
    try:
        values = [int(v.strip()) for v in str(text).split(",")]
    except ValueError:
        raise UsageError(f"{option}: expected {what} (comma-separated), got {text!r}") from None
    if count is not None and len(values) != count:
        raise UsageError(f"{option}: expected {what}, got {text!r}")
    if minimum is not None and not all(v >= minimum for v in values):
        raise UsageError(f"{option}: must be >= {minimum}, got {text!r}")
    if maximum is not None and not all(v <= maximum for v in values):
        raise UsageError(f"{option}: must be <= {maximum}, got {text!r}")
    return values


def integer(text, option: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """The single integer of ``text``; as :func:`integers` with ``count=1``."""
    return integers(text, option, 1, minimum=minimum, maximum=maximum)[0]


def names(text, option: str) -> list[str]:
    """The comma-separated names of ``text``, stripped; at least one, none empty.

    Raises
    ------
    UsageError
        ``text`` is empty or has an empty item (``"lqr,,noc3"``, ``","``).
    """
    items = [item.strip() for item in str(text).split(",")]
    if not any(items):
        raise UsageError(f"{option}: give at least one name, got {text!r}")
    if not all(items):
        raise UsageError(f"{option}: empty name in {text!r}")
    return items


def friction_params_option(items: list[str]) -> dict:
    """``{name: value}`` (no contact named) or ``{contact: {name: value}}`` of
    ``--friction-param [CONTACT.]NAME=VALUE`` items (both forms together: an error)."""
    flat, nested = {}, {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--friction-param: expected [CONTACT.]NAME=VALUE, got {item!r}")
        contact, dot, param = name.rpartition(".")
        if dot and not (contact and param):
            raise UsageError(f"--friction-param: expected CONTACT.NAME=VALUE, got {item!r}")
        parsed = number(value, f"--friction-param {name}")
        if dot:
            nested.setdefault(contact, {})[param] = parsed
        else:
            flat[name] = parsed
    if flat and nested:
        raise UsageError(
            "--friction-param: name every contact (CONTACT.NAME=VALUE) or none (NAME=VALUE)"
        )
    return nested or flat


def friction_option(text, default: str = "lugre"):
    """``--friction MODEL`` (a plant with one contact) or ``CONTACT=MODEL[,CONTACT=MODEL...]``;
    ``text`` may be the list of a repeated option (``--friction arm=lugre --friction
    pendulum=classic``: the same as one comma-separated value), None for ``default``."""
    if text is None:
        text = default
    elif not isinstance(text, str):
        text = ",".join(text)
    items = [item.strip() for item in str(text).split(",")]
    if len(items) == 1 and "=" not in items[0]:
        if not items[0]:
            raise UsageError("--friction: expected MODEL or CONTACT=MODEL, got ''")
        return items[0]
    out = {}
    for item in items:
        contact, sep, model = item.partition("=")
        if not sep or not contact.strip() or not model.strip():
            raise UsageError(f"--friction: expected CONTACT=MODEL, got {item!r}")
        if contact.strip() in out:
            raise UsageError(f"--friction: contact {contact.strip()!r} given twice")
        out[contact.strip()] = model.strip()
    return out
