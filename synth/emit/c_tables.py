"""C for large polynomial maps: loops over sparse coefficient tables instead of unrolled sums.

Above :data:`TABLE_THRESHOLD` monomials with a non-zero coefficient, one statement per term
(:func:`synth.emit.c.polynomial_map_body`) makes C files of tens of megabytes that compilers
digest slowly; here each degree ``k`` is three read-only tables inside the function: the
``k`` variable indices of each used monomial, and its coefficient for every output, so that
each monomial is multiplied out once (``k - 1`` products) and added to every output. The
interface is unchanged: ``void NAME(const double *x, double *u)``, no allocation, no
mutable state (the tables are ``static const``).
"""

from __future__ import annotations

import numpy as np

from synth import polynomials as poly
from synth.emit.base import float_literal

__all__ = ["TABLE_THRESHOLD", "table_map_body", "used_monomials"]

#: above this many monomials with a non-zero coefficient (over all degrees >= 1), controller_c
#: emits tables and loops; at or below it, one unrolled expression per output
TABLE_THRESHOLD = 2000

_PER_LINE = 8


def used_monomials(terms: dict) -> int:
    """Number of (degree, monomial) pairs with a non-zero coefficient in any output."""
    return sum(
        int(np.any(np.atleast_2d(c) != 0.0, axis=0).sum()) for k, c in terms.items() if k >= 1
    )


def _array_lines(ctype: str, name: str, values: list[str]) -> list[str]:
    lines = [f"    static const {ctype} {name}[{len(values)}] = {{"]
    for lo in range(0, len(values), _PER_LINE):
        lines.append("        " + ", ".join(values[lo : lo + _PER_LINE]) + ",")
    lines.append("    };")
    return lines


def table_map_body(n: int, m: int, terms: dict, array: str = "u") -> list[str]:
    """C statements of ``array[j] = p_j(x)`` from tables (``terms[k]``: ``(m, N_k)``)."""
    index_type = "unsigned short" if n <= 0xFFFF else "unsigned int"
    lines = []
    loops = []
    constant = np.zeros(m)
    if 0 in terms:
        constant = np.atleast_2d(terms[0]).reshape(m, -1)[:, 0]
    for k in sorted(t for t in terms if t >= 1):
        c = np.atleast_2d(terms[k]).reshape(m, -1)
        used = np.nonzero(np.any(c != 0.0, axis=0))[0]
        if used.size == 0:
            continue
        variables = poly.multisets(n, k)[used].ravel()
        coefficients = c[:, used].T.ravel()  # term-major: m coefficients per monomial
        lines += [f"    /* degree {k}: {used.size} monomials */"]
        lines += _array_lines(index_type, f"var{k}", [str(int(v)) for v in variables])
        lines += _array_lines("double", f"coef{k}", [float_literal(v) for v in coefficients])
        product = " * ".join(
            f"x[var{k}[{k} * t + {l}]]" if l else f"x[var{k}[{k} * t]]" for l in range(k)
        )
        loops += [
            f"    for (t = 0; t < {used.size}L; ++t) {{",
            f"        const double mono = {product};",
            *(f"        {array}[{j}] += coef{k}[{m} * t + {j}] * mono;" for j in range(m)),
            "    }",
        ]
    body = [f"    {array}[{j}] = {float_literal(constant[j])};" for j in range(m)]
    if not loops:
        return ["    (void)x;", *body]
    return [*lines, "    long t;", "", *body, *loops]
