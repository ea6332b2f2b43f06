"""What the stages of a study share, and the loop that runs them.

Every stage is a function of one :class:`StudyContext` that writes its
results into the report dictionary.  :func:`run_stages` runs them in order;
a stage that raises is recorded as "not computed" with its reason and the
stages that do not need it still run.  ``report.json`` is replaced
atomically after every stage, so a killed run keeps every finished stage and
``resume=True`` continues from it.
"""

from __future__ import annotations

import contextlib
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .. import noise
from ..exceptions import StudyError
from ..model.problem import EconomicOCP
from .folder import write_report

__all__ = ["Stage", "StudyContext", "StageSkipped", "run_stages", "quiet_solvers", "NoiseCounter"]


class StageSkipped(RuntimeError):
    """A stage that has nothing to compute for this model (recorded with its reason)."""


@dataclass
class StudyContext:
    """What the stages share: the model, settings, output folder and the report."""

    prob: EconomicOCP
    settings: "object"
    out: Path
    paper: bool = False
    quiet: bool = False
    executor: "object" = None
    rep: dict = field(default_factory=dict)
    ss: "object" = None
    lqa: "object" = None
    noise: "NoiseCounter | None" = None
    t0: float = field(default_factory=time.perf_counter)
    cache: dict = field(default_factory=dict)

    def log(self, text: str) -> None:
        """One progress line on stderr when it is not a terminal (bars are used on a terminal)."""
        if not self.quiet and not sys.__stderr__.isatty():
            print(f"[{time.perf_counter() - self.t0:7.1f} s] {text}", file=sys.__stderr__, flush=True)


@dataclass(frozen=True)
class Stage:
    """One stage: ``fn(ctx)`` fills ``ctx.rep``; ``needs`` are stages it depends on;
    ``weight`` its expected share of the work (for the progress bar's ETA)."""

    name: str
    fn: Callable
    needs: tuple = ()
    weight: float = 1.0


class NoiseCounter:
    """The solvers' messages of one study: :mod:`lqempc.noise`'s counts since the study began."""

    def __init__(self):
        self._start = noise.messages()

    def _since(self, key: str) -> int:
        return noise.messages()[key] - self._start[key]

    @property
    def lines(self) -> int:
        return self._since("lines")

    @property
    def warnings(self) -> int:
        return self._since("warnings")


def _reason(exc: BaseException) -> dict:
    d = {"type": type(exc).__name__, "message": str(exc).splitlines()[0] if str(exc) else type(exc).__name__}
    status = getattr(exc, "status", "")
    if status:
        d["status"] = status
    return d


def _missing(rec: dict, st: Stage) -> dict:
    missing = [d for d in st.needs if rec.get(d, {}).get("status") != "done"]
    if not missing:
        return {}
    what = " and ".join(missing)
    return {"status": "not computed", "reason": {
        "type": "dependency", "message": f"needs {what}, which {'was' if len(missing) == 1 else 'were'} not computed"}}


def _run_one(ctx: StudyContext, st: Stage) -> dict:
    ctx.log(f"{st.name}: started")
    t0 = time.perf_counter()
    try:
        st.fn(ctx)
    except (KeyboardInterrupt, SystemExit, StudyError):  # the folder, not the model: the study stops
        raise
    except Exception as exc:  # a failed stage is a recorded result, never a crash
        ctx.log(f"{st.name}: not computed ({type(exc).__name__}: {str(exc)[:200]})")
        return {"status": "not computed", "reason": _reason(exc), "time_s": round(time.perf_counter() - t0, 2)}
    ctx.log(f"{st.name}: done ({time.perf_counter() - t0:.1f} s)")
    return {"status": "done", "time_s": round(time.perf_counter() - t0, 2)}


def run_stages(ctx: StudyContext, stages, done: "set | None" = None) -> dict:
    """Run ``stages`` in order, recording each; returns ``ctx.rep["stages"]``.

    Stages in ``done`` (from a resumed report) are kept as they are.
    """
    from tqdm import tqdm  # a terminal bar: it is shown only when stderr is a tty

    done = done or set()
    rec = ctx.rep.setdefault("stages", {})
    bar = tqdm(total=sum(s.weight for s in stages), desc="study", unit="",
               disable=ctx.quiet or not sys.__stderr__.isatty(),
               bar_format="{l_bar}{bar}| {elapsed}<{remaining} {postfix}")
    try:
        for st in stages:
            if st.name in done and rec.get(st.name, {}).get("status") == "done":
                ctx.log(f"{st.name}: done in an earlier run, kept")
            elif _missing(rec, st):
                rec[st.name] = _missing(rec, st)
                ctx.log(f"{st.name}: not computed ({rec[st.name]['reason']['message']})")
            else:
                bar.set_postfix_str(st.name)
                rec[st.name] = _run_one(ctx, st)
            if ctx.noise is not None:
                ctx.rep["solver_warnings"] = {"warnings": ctx.noise.warnings, "lines": ctx.noise.lines}
            write_report(ctx.out, ctx.rep)
            bar.update(st.weight)
    finally:
        bar.close()
    return rec


@contextlib.contextmanager
def quiet_solvers(verbose: bool):
    """Send CasADi's and the solvers' chatter (written through Python's streams) to :mod:`lqempc.noise`."""
    was = noise.is_verbose()
    noise.set_verbose(verbose)
    counter = NoiseCounter()
    try:
        with noise.quiet():
            yield counter
    finally:
        noise.set_verbose(was)
