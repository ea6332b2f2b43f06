"""The machine a measurement ran on, in one line: the pages of measurements (bench, validation, zoo) carry it."""

from __future__ import annotations

import datetime
import os
import platform
from importlib.metadata import PackageNotFoundError, version

__all__ = ["machine", "stamp"]


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _memory_gb() -> float | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2 ** 30
    except (AttributeError, ValueError, OSError):
        return None


def machine() -> dict:
    """The CPU, the cores this process may use, the memory, the system and the versions that set the speed.

    Examples
    --------
    >>> from lqempc.core.machine import machine
    >>> sorted(machine())
    ['casadi', 'cores', 'cpu', 'lqempc', 'memory_gb', 'python', 'system']
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    out = {"cpu": _cpu(), "cores": cores, "memory_gb": _memory_gb(),
           "system": f"{platform.system()} {platform.release()}", "python": platform.python_version()}
    for pkg in ("lqempc", "casadi"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def stamp(command: str) -> str:
    """One Markdown paragraph: what was run, when (UTC), and on what machine.

    Examples
    --------
    >>> from lqempc.core.machine import stamp
    >>> stamp("python analysis/bench.py").startswith("Written by `python analysis/bench.py` on ")
    True
    """
    m = machine()
    mem = f", {m['memory_gb']:.0f} GB" if m["memory_gb"] else ""
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (f"Written by `{command}` on {when}, on {m['cpu']} ({m['cores']} cores{mem}; {m['system']}; "
            f"Python {m['python']}, CasADi {m['casadi']}, lqempc {m['lqempc']}).")
