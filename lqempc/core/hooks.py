"""Calls from a layer into one above it, provided by the layer above when it is imported.

Three calls run against the layers' direction, because a user reaches a higher layer's work through a lower
layer's function: ``solve_ocp(..., orbit=)`` and ``simulate_closed_loop(..., orbit=)`` go on to the periodic
schemes, and scheme (i)'s LQ-OCP is solved by the nonlinear OCP's Newton–Riccati method on the LQ model.  The
lower layer asks for the call by name (:func:`provided`); the higher layer hands it over (:func:`provide`) when
it is imported, and ``import lqempc`` imports every layer, so the call is always there.  The import graph then
runs one way (``tests/test_api_layers.py``).
"""

from __future__ import annotations

from typing import Callable

__all__ = ["provide", "provided"]

_PROVIDED: dict = {}


def provide(name: str, fn: Callable) -> None:
    """Hand ``fn`` to the lower layers under ``name`` (``"<package>.<what>"``)."""
    _PROVIDED[name] = fn


def provided(name: str) -> Callable:
    """The call provided under ``name``.

    Examples
    --------
    >>> import lqempc
    >>> from lqempc.core.hooks import provided
    >>> provided("periodic.solve_ocp").__name__
    'solve_periodic_ocp'
    """
    try:
        return _PROVIDED[name]
    except KeyError:
        pkg = name.split(".")[0]
        raise RuntimeError(f"{name} is provided by lqempc.{pkg}, which is not imported (import lqempc)") from None
