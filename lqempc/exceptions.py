"""Exceptions raised by lqempc.

Both subclass builtins so that callers can catch them generically
(python-control does the same).
"""

from __future__ import annotations

__all__ = ["ModelError", "SolverError"]


class ModelError(ValueError):
    """A model part or an argument is malformed (shape, type, NaN, bounds)."""


class SolverError(RuntimeError):
    """A solve failed and the caller asked for a solution.

    Attributes
    ----------
    status : str
        The solver's own status text, when there is one.
    """

    def __init__(self, message: str, status: str = "") -> None:
        super().__init__(message)
        self.status = status
