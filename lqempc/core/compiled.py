"""CasADi functions compiled to C with the system compiler, cached on disk by a hash of their graphs.

CasADi's code generation writes a function (and any derivative function that
is part of its graph) as C; ``gcc`` turns it into a shared library that
``casadi.external`` loads.  Evaluated that way, a stage function of a large
model runs several times faster than in CasADi's virtual machine.  The
library is kept in a cache folder under the SHA-256 of the function's
serialised graph, the compiler flags and CasADi's version, so that a changed
model or option compiles anew and an unchanged one is loaded in milliseconds.

- the folder: ``$LQEMPC_CACHE_DIR``, else ``$XDG_CACHE_HOME/lqempc``, else
  ``~/.cache/lqempc`` (never inside the package);
- the switch: ``LQEMPC_COMPILE=0`` (or ``false``, ``no``, ``off``) evaluates
  every function in CasADi's virtual machine instead;
- the compiler: ``$CC``, else ``gcc``, else ``cc``.  Where there is none, or
  a compilation fails, one warning line says why and the function is
  evaluated uncompiled: compiling is a fast path, never the only one.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import warnings
from pathlib import Path
from typing import Optional

import casadi as ca

__all__ = ["compiled", "cache_dir", "compiler", "compile_enabled", "FLAGS", "COMPILES"]

#: gcc's flags: -O1 compiles the large generated files of second derivatives several times faster than
#: -O2 and their code is within a few per cent of it (measured on the distillation column's stage Hessian)
FLAGS = ("-O1", "-fPIC", "-shared")
#: functions compiled (not loaded from the cache) in this process, by name: tests check rebuilds with it
COMPILES: dict = {}
_WARNED: set = set()
_LOCK = threading.Lock()


def compile_enabled() -> bool:
    """``LQEMPC_COMPILE`` is not set to 0/false/no/off, and a C compiler is found."""
    if os.environ.get("LQEMPC_COMPILE", "1").strip().lower() in ("0", "false", "no", "off"):
        return False
    return compiler() is not None


def compiler() -> Optional[str]:
    """``$CC``, else ``gcc``, else ``cc`` on the ``PATH``, or None."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def cache_dir() -> Path:
    """``$LQEMPC_CACHE_DIR``, else ``$XDG_CACHE_HOME/lqempc``, else ``~/.cache/lqempc``."""
    env = os.environ.get("LQEMPC_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lqempc"


def _key(fn: ca.Function) -> str:
    h = hashlib.sha256()
    h.update(fn.serialize().encode() if isinstance(fn.serialize(), str) else fn.serialize())
    h.update(repr((FLAGS, ca.__version__, fn.name())).encode())
    return h.hexdigest()


def _warn(why: str) -> None:
    if why not in _WARNED:
        _WARNED.add(why)
        warnings.warn(f"lqempc: {why}; evaluating in CasADi's virtual machine instead (slower, the same numbers)",
                      RuntimeWarning, stacklevel=4)


def compiled(fn: ca.Function, *, enabled: Optional[bool] = None) -> ca.Function:
    """``fn`` compiled to C and loaded as an external function, or ``fn`` itself where it cannot be.

    Parameters
    ----------
    fn : casadi.Function
    enabled : bool, optional
        Default :func:`compile_enabled`.

    Returns
    -------
    casadi.Function
        The same inputs and outputs (by position) and the same values.

    Examples
    --------
    >>> import casadi as ca
    >>> x = ca.SX.sym("x", 2)
    >>> f = ca.Function("lqempc_doc_f", [x], [ca.sin(x) * x[0]])
    >>> g = compiled(f)
    >>> float(ca.norm_inf(g([1.0, 2.0]) - f([1.0, 2.0])))
    0.0
    """
    if enabled is None:
        enabled = compile_enabled()
    if not enabled:
        return fn
    cc = compiler()
    if cc is None:
        _warn("no C compiler found (set $CC, or install gcc)")
        return fn
    key = _key(fn)
    folder = cache_dir() / key[:2]
    lib = folder / f"{key}.so"
    if not lib.exists():
        with _LOCK:
            if not lib.exists():
                why = _build(fn, cc, folder, lib)
                if why is not None:
                    _warn(why)
                    return fn
    try:
        return ca.external(fn.name(), str(lib))
    except RuntimeError as exc:  # a damaged library: rebuilt next time
        lib.unlink(missing_ok=True)
        _warn(f"the compiled {fn.name()} did not load ({str(exc).splitlines()[0][:120]})")
        return fn


def _build(fn: ca.Function, cc: str, folder: Path, lib: Path) -> Optional[str]:
    """Generate, compile and move the library into place atomically; the reason on failure, else None."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix="lqempc-cc-", dir=folder) as tmp:
            cname = f"{fn.name()}.c"
            gen = ca.CodeGenerator(cname, {"with_header": False})
            gen.add(fn)
            gen.generate(tmp + os.sep)
            out = os.path.join(tmp, lib.name)
            r = subprocess.run([cc, *FLAGS, os.path.join(tmp, cname), "-o", out, "-lm"], capture_output=True,
                               text=True, timeout=1800)
            if r.returncode != 0:
                return f"{os.path.basename(cc)} failed on {fn.name()}: {(r.stderr or r.stdout).strip().splitlines()[-1:]}"
            os.replace(out, lib)
        COMPILES[fn.name()] = COMPILES.get(fn.name(), 0) + 1
        return None
    except (OSError, subprocess.SubprocessError, RuntimeError) as exc:
        return f"compiling {fn.name()} failed ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})"
