"""The common base of lqempc's frozen result dataclasses."""

from __future__ import annotations

from dataclasses import fields
from typing import ClassVar

from .jsonable import jsonable

__all__ = ["Result"]


class Result:
    """Base of the result dataclasses: ``to_dict()`` from the fields, through :func:`jsonable`.

    A subclass lists the fields it leaves out of ``to_dict()`` in
    ``_exclude`` (bulky or derived data), and may add entries in
    ``_extra_dict()``; everything else is written, so the dictionary cannot
    drift from the class.

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> import numpy as np
    >>> from lqempc.core.results import Result
    >>> @dataclass(frozen=True)
    ... class R(Result):
    ...     x: np.ndarray
    ...     note: str = ""
    ...     _exclude = ("note",)
    >>> R(np.array([1.0, np.inf])).to_dict()
    {'x': [1.0, None]}
    """

    _exclude: ClassVar[tuple] = ()

    def _extra_dict(self) -> dict:
        return {}

    def to_dict(self) -> dict:
        out = {f.name: jsonable(getattr(self, f.name)) for f in fields(self) if f.name not in self._exclude}
        out.update(jsonable(self._extra_dict()))
        return out
