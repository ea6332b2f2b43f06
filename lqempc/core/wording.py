"""Small helpers for the sentences lqempc prints (errors, reports, CLI)."""

from __future__ import annotations

__all__ = ["plural", "num", "vec"]

_IRREGULAR = {"entry": "entries", "is": "are", "was": "were", "matrix": "matrices"}


def plural(n: int, word: str, many: "str | None" = None) -> str:
    """``"1 entry"``, ``"3 entries"``: ``n`` and ``word`` in the number ``n`` asks for.

    Examples
    --------
    >>> plural(1, "entry"), plural(2, "entry"), plural(0, "state")
    ('1 entry', '2 entries', '0 states')
    """
    if n == 1:
        return f"{n} {word}"
    return f"{n} {many or _IRREGULAR.get(word, word + 's')}"


def num(v, digits: int = 3) -> str:
    """A number as a reader wants it: ``digits`` significant digits, no ``-0``, ``∞`` for infinity,
    ``—`` for ``None`` or NaN.

    Examples
    --------
    >>> num(0.8800000000000153), num(-0.0), num(float("inf")), num(None), num(12345.678, 4)
    ('0.88', '0', '∞', '—', '1.235e+04')
    """
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if x != x:
        return "—"
    if x in (float("inf"), float("-inf")):
        return "∞" if x > 0 else "−∞"
    text = format(x, f".{digits}g")
    return "0" if text in ("-0", "0") or float(text) == 0 else text


#: a vector longer than this is shown by its largest entries (a report of an 82-state model stays readable)
VEC_MAX = 12


def vec(v, digits: int = 4) -> str:
    """A vector as ``[a, b, …]`` with :func:`num` entries (real parts of a real-valued complex vector);
    beyond :data:`VEC_MAX` entries, its largest ones with their indices.

    Examples
    --------
    >>> vec([0.70710678, -0.0]), vec([[1.0, 2.0]])
    ('[0.7071, 0]', '[[1, 2]]')
    >>> vec([0.0] * 20 + [3.0, -5.0])
    '[22 entries; largest: x[21] = -5, x[20] = 3, x[0] = 0, x[1] = 0]'
    """
    import numpy as np

    a = np.real_if_close(np.asarray(v))
    if a.ndim > 1:
        return "[" + ", ".join(vec(r, digits) for r in a) + "]"
    one = (lambda z: f"{num(z.real, digits)}{'+' if z.imag >= 0 else '−'}{num(abs(z.imag), digits)}j") \
        if np.iscomplexobj(a) else (lambda x: num(x, digits))
    a = a.ravel()
    if a.size > VEC_MAX:
        top = np.argsort(-np.abs(a), kind="stable")[:4]
        return f"[{a.size} entries; largest: " + ", ".join(f"x[{i}] = {one(a[i])}" for i in top) + "]"
    return "[" + ", ".join(one(x) for x in a) + "]"
