"""Old spellings kept for one release, each with a ``DeprecationWarning`` that names the new one."""

from __future__ import annotations

import functools
import inspect
import warnings

__all__ = ["keyword_only", "warn_renamed", "renamed"]


def warn_renamed(old: str, new: str, stacklevel: int = 3) -> None:
    warnings.warn(f"{old} is deprecated and will be removed in the next release; use {new}",
                  DeprecationWarning, stacklevel=stacklevel)


def keyword_only(*names: str):
    """Accept the keyword-only parameters ``names`` positionally (after the others) for one release.

    The decorated function declares them after ``*``; a call that still
    passes them by position gets a ``DeprecationWarning`` and works as before.
    """

    def deco(fn):
        params = inspect.signature(fn).parameters.values()
        n_pos = sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) for p in params)

        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            if len(args) > n_pos:
                extra = args[n_pos:]
                if len(extra) > len(names):
                    raise TypeError(f"{fn.__name__}() takes {n_pos} positional arguments "
                                    f"but {len(args)} were given")
                given = names[:len(extra)]
                warn_renamed(f"passing {', '.join(given)} to {fn.__qualname__.replace('.__init__', '')}() by position",
                             f"{given[0]}=... (keyword-only)")
                for name, value in zip(given, extra):
                    if name in kwargs:
                        raise TypeError(f"{fn.__name__}() got multiple values for argument {name!r}")
                    kwargs[name] = value
                args = args[:n_pos]
            return fn(*args, **kwargs)

        return wrapper

    return deco


def renamed(**old_to_new: str):
    """Accept the keywords ``old=`` under their new names for one release, with a ``DeprecationWarning``.

    Examples
    --------
    >>> import warnings
    >>> @renamed(solver="method")
    ... def f(*, method="auto"):
    ...     return method
    >>> with warnings.catch_warnings(record=True) as w:
    ...     warnings.simplefilter("always")
    ...     f(solver="osqp"), w[0].category.__name__
    ('osqp', 'DeprecationWarning')
    """

    def deco(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            for old, new in old_to_new.items():
                if old in kwargs:
                    if new in kwargs:
                        raise TypeError(f"{fn.__qualname__}() got both {old!r} (deprecated) and {new!r}")
                    warn_renamed(f"{fn.__qualname__.replace('.__init__', '')}({old}=...)", f"{new}=...")
                    kwargs[new] = kwargs.pop(old)
            return fn(*args, **kwargs)

        wrapper.__lqempc_renamed__ = dict(old_to_new)
        return wrapper

    return deco
