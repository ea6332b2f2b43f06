"""The study folder: atomic writes with unique temporary names, one run at a time, damaged files refused.

A study folder holds ``report.json`` (replaced atomically after every
stage), ``report.md``/``report.html``, the figures and one SQLite store per
sweep.  Two runs on one folder would overwrite each other's stores, so a run
holds an exclusive lock on ``.lqempc.lock`` (``fcntl.flock``, released by the
kernel when the process ends, so a killed run leaves no stale lock) and a
second run refuses at once.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import tempfile
import time
from pathlib import Path

from ..exceptions import StudyError
from ..core.jsonable import jsonable

__all__ = ["write_report", "write_text", "check_writable", "study_lock", "load_report", "check_stores",
           "LOCK_NAME"]

LOCK_NAME = ".lqempc.lock"


def write_text(path: Path, text: str) -> None:
    """Replace ``path`` atomically: a uniquely named temporary file in the same folder, then a rename."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_report(out: Path, rep: dict) -> None:
    """Replace ``out/report.json`` atomically."""
    write_text(Path(out) / "report.json", json.dumps(jsonable(rep), indent=2))


def check_writable(out: Path) -> bool:
    """Create ``out`` if needed and check that a file can be written there.

    Returns whether the folder was created (so that a failed argument check
    can remove it again).

    Raises
    ------
    StudyError
        When it cannot be created or written.
    """
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".lqempc-write-test.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        if created and out.exists():
            with contextlib.suppress(OSError):
                out.rmdir()
        raise StudyError(f"cannot write to the output folder {out}: {exc.strerror or exc}") from None
    return created


@contextlib.contextmanager
def study_lock(out: Path, what: str = "lqempc"):
    """Hold the folder's lock for the duration of a run.

    Raises
    ------
    StudyError
        At once when another run holds it; the message names that run.
    """
    import fcntl  # POSIX: the lock is the kernel's, so it dies with its process

    path = Path(out) / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 400, 0).decode(errors="replace").strip() or "another process"
            raise StudyError(f"{out} is in use by another run ({holder}); wait for it to end or choose "
                             "another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{what}, pid {os.getpid()}, started {time.strftime('%Y-%m-%d %H:%M:%S')}".encode(), 0)
        yield path
    finally:
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # closing releases the lock


def load_report(out: Path) -> dict:
    """``out/report.json`` for ``--resume``.

    Raises
    ------
    StudyError
        When it is missing or damaged; nothing in the folder is changed.
    """
    path = Path(out) / "report.json"
    if not path.exists():
        raise StudyError(f"--resume: there is no report.json in {out} to continue from")
    try:
        rep = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise StudyError(f"--resume: {path} is damaged ({type(exc).__name__}: {exc}); nothing was changed: "
                         "restore it, or run again without --resume to start the study over") from None
    if not isinstance(rep, dict):
        raise StudyError(f"--resume: {path} is damaged (it holds a {type(rep).__name__}, not a report); nothing "
                         "was changed: restore it, or run again without --resume to start the study over")
    return rep


def check_stores(out: Path) -> None:
    """Open every sweep store of ``out`` read-only and check it.

    Raises
    ------
    StudyError
        Naming the first damaged store and what to do; nothing is changed.
    """
    for f in sorted(Path(out).glob("sweep_*.sqlite")):
        try:
            con = sqlite3.connect(f"file:{f}?mode=ro&immutable=1", uri=True)  # creates no -wal/-shm
            try:
                ok = con.execute("PRAGMA quick_check").fetchone()[0]
                con.execute("SELECT COUNT(*) FROM samples").fetchone()
            finally:
                con.close()
        except sqlite3.Error as exc:
            ok = str(exc)
        if ok != "ok":
            raise StudyError(f"--resume: the sweep store {f} is damaged ({ok}); nothing was changed: delete it "
                             "to recompute that sweep's closed loops, or run again without --resume")
