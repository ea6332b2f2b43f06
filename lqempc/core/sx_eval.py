"""An SX function's algorithm evaluated in another arithmetic: exact rationals, or intervals.

CasADi evaluates its functions in double precision only.  A certificate needs
two other arithmetics on the same expression graph: exact rationals
(:class:`fractions.Fraction`, to decide whether an identity holds exactly) and
intervals with outward rounding (:mod:`mpmath`'s ``iv`` context, to bound a
derivative over a box).  This module walks the function's instruction list
(``Function.instruction_id`` and friends) once per evaluation; the
arithmetic is the number type's own, so nothing here rounds.  It is written by
hand because no library evaluates a CasADi graph over another number type.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Callable, Sequence

import casadi as ca

__all__ = ["Unsupported", "evaluate", "exact", "interval"]


class Unsupported(Exception):
    """The graph holds an operation the arithmetic cannot evaluate (a call, a branch, ``exp`` in rationals …)."""


def _power(a, n):
    """``a**n`` for an integer constant ``n``; any other exponent is unsupported."""
    if float(n) != int(n):
        raise Unsupported("a non-integer power")
    return a ** int(n)


# binary and unary operations every field supports (rationals and intervals alike)
_FIELD: dict = {
    ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b, ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b, ca.OP_NEG: lambda a: -a, ca.OP_SQ: lambda a: a ** 2,
    ca.OP_TWICE: lambda a: 2 * a, ca.OP_INV: lambda a: 1 / a, ca.OP_ASSIGN: lambda a: a,
}


def evaluate(F: ca.Function, inputs: Sequence[Sequence], const: Callable, ops: dict,
             arithmetic: str = "this arithmetic") -> list:
    """Outputs of the SX function ``F`` with every operation done by ``ops`` on ``const``-converted constants.

    Parameters
    ----------
    F : casadi.Function
        An SX function (``F.is_a("SXFunction")``).
    inputs : sequence of sequences
        One sequence of numbers per input of ``F``, its nonzeros in order.
    const : callable
        Converts a double constant of the graph to the number type.
    ops : dict
        ``{OP_code: callable}``; an operation not in it raises :class:`Unsupported`.
    arithmetic : str
        Its name, for the message.

    Returns
    -------
    list of lists
        The nonzeros of each output.
    """
    if not F.is_a("SXFunction"):
        raise Unsupported(f"{F.class_name()} is not an SX function")
    out = [[const(0.0)] * F.nnz_out(i) for i in range(F.n_out())]
    work: dict = {}
    for k in range(F.n_instructions()):
        op, i, o = F.instruction_id(k), F.instruction_input(k), F.instruction_output(k)
        if op == ca.OP_CONST:
            work[o[0]] = const(F.instruction_constant(k))
        elif op == ca.OP_INPUT:
            work[o[0]] = inputs[i[0]][i[1]]
        elif op == ca.OP_OUTPUT:
            out[o[0]][o[1]] = work[i[0]]
        elif op in ops:
            work[o[0]] = ops[op](*[work[j] for j in i])
        else:
            raise Unsupported(f"{F.name()} uses {_OP_NAMES.get(op, f'operation {op}')}, which {arithmetic} "
                              "cannot evaluate")
    return out


#: CasADi's operation codes by name (``OP_EXP`` -> "exp"), for the messages
_OP_NAMES = {getattr(ca, n): n[3:].lower() for n in dir(ca) if n.startswith("OP_")}


def exact(F: ca.Function, inputs: Sequence[Sequence[Fraction]]) -> list:
    """``F`` evaluated in exact rational arithmetic (rational operations only; constants taken exactly)."""
    ops = dict(_FIELD)
    ops[ca.OP_CONSTPOW] = ops[ca.OP_POW] = lambda a, b: _power(a, b)
    try:
        return evaluate(F, inputs, Fraction, ops, "the exact (rational) test")
    except ZeroDivisionError as e:
        raise Unsupported("a division by zero at the point drawn") from e


def interval(F: ca.Function, inputs: Sequence[Sequence]) -> list:
    """``F`` evaluated in interval arithmetic with outward rounding (:mod:`mpmath`'s ``iv``).

    ``inputs`` holds ``mpmath.iv.mpf`` intervals.  The result encloses every
    value ``F`` takes on the box, up to the graph's own operations (each
    enclosed separately, so the enclosure may be wide, never wrong).
    """
    from mpmath import iv

    def div(a, b):
        if 0 in b:
            raise Unsupported("a denominator whose interval holds 0")
        return a / b

    def log(a):
        if not float(a.a) > 0:
            raise Unsupported("log of an interval reaching 0")
        return iv.log(a)

    def sqrt(a):
        if float(a.a) < 0:
            raise Unsupported("sqrt of an interval below 0")
        return iv.sqrt(a)

    ops = dict(_FIELD)
    ops.update({ca.OP_DIV: div, ca.OP_INV: lambda a: div(iv.mpf(1), a), ca.OP_EXP: iv.exp, ca.OP_LOG: log,
                ca.OP_SQRT: sqrt, ca.OP_CONSTPOW: lambda a, b: _power(a, _point(b)),
                ca.OP_POW: lambda a, b: _power(a, _point(b))})
    return evaluate(F, inputs, iv.mpf, ops, "interval arithmetic")


def _point(b):
    """The value of a degenerate interval (an exponent must be a constant)."""
    if float(b.a) != float(b.b):
        raise Unsupported("a power whose exponent is not a constant")
    return float(b.a)
