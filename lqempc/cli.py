"""Command-line interface ``lqempc``."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import sys
from typing import Optional, Sequence

__all__ = ["main", "build_parser", "load_factory"]


def _int_at_least(lo: int, what: str):
    """An argparse type: an integer ``>= lo``, else a one-line error (exit 2)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"expected {what}, got {v}")
        return v
    return parse


_positive_int = _int_at_least(1, "a positive integer")


def _box(text: str) -> tuple:
    """``lo1,lo2,..:hi1,hi2,..`` (``None`` or empty for no value) as a pair of lists."""
    try:
        lo, hi = text.split(":")
        conv = lambda part: [None if v.strip() in ("", "None") else float(v) for v in part.split(",")]
        return conv(lo), conv(hi)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,..:HI,.. (e.g. -1,-1:1,1), got {text!r}") from None


def _periods(text: str) -> tuple:
    """``FIRST:LAST`` (positive integers) as the periods searched."""
    from .exceptions import ModelError
    from .periodic import as_periods

    try:
        return as_periods(text)
    except ModelError as exc:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST, positive integers (e.g. 1:20): {exc}") from None


_workers = _int_at_least(0, "a non-negative integer (0: all cores)")


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line (``prog: error: …``) and exit code 2, without the usage block."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = _Parser(
        prog="lqempc",
        description="Analyse economic MPC through the LQ approximation of its OCP "
                    "(Faulwasser & Zanon, 'Primal or Dual Terminal Constraints in Economic MPC?').",
    )
    p.add_argument("--version", action="version", version=f"lqempc {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    r = sub.add_parser("reproduce", help="reproduce the paper's study of its reactor (Table 1, Figure 1, ...)")
    r.add_argument("--out", default="lqempc-report", help="output directory (default: lqempc-report)")
    a = sub.add_parser("analyze", help="the same study for your model: MODULE:FACTORY returning an EconomicOCP "
                                       "(this imports and runs your code)")
    a.add_argument("factory", metavar="MODULE:FACTORY",
                   help="an importable module (installed or on PYTHONPATH) or a file path like "
                        "models.py, and a function returning an lqempc.EconomicOCP")
    a.add_argument("--N", type=_positive_int, default=10, help="horizon of the assumption checks (default 10)")
    a.add_argument("--out", default="lqempc-analysis", help="output directory (default: lqempc-analysis)")
    a.add_argument("--samples", type=_positive_int, default=None,
                   help="number of sampled initial states (a grid up to 2 states, Sobol points beyond)")
    a.add_argument("--box", type=_box, default=None, metavar="LO,..:HI,..",
                   help="sampling box of the states where they have no finite bound, e.g. -1,-1:1,1")
    for sp in (r, a):
        sp.add_argument("--quick", action="store_true", help="coarser grids and fewer horizons")
        sp.add_argument("--periods", type=_periods, default=None, metavar="FIRST:LAST",
                        help="periods searched for a cheaper periodic operation (default 1:20, --quick 1:10)")
        sp.add_argument("--workers", type=_workers, default=0, help="worker processes (default: all cores)")
        sp.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run the sweeps on a Dask distributed scheduler, e.g. tcp://10.0.0.5:8786 "
                             "(needs lqempc[dask]; --workers is then ignored)")
        sp.add_argument("--resume", action="store_true",
                        help="continue the study in --out from its report.json (refuses a different study)")
        sp.add_argument("--verbose", action="store_true", help="show CasADi's and the solvers' messages")
        sp.add_argument("--quiet", action="store_true", help="no progress output")
    ss = sub.add_parser("steady-state", help="solve the steady-state problem of a built-in model")
    ss.add_argument("--model", default="cstr", help="built-in model name (default: cstr)")
    return p


def load_factory(spec: str):
    """Import ``MODULE:FACTORY`` (or ``path/to/file.py:FACTORY``) and return the callable.

    Raises ``ValueError`` with a clear message when the import fails or the
    attribute is missing or not callable.  This imports and runs user code.
    """
    if ":" not in spec:
        raise ValueError(f"expected MODULE:FACTORY (e.g. mypkg.models:reactor), got {spec!r}")
    mod_name, attr = spec.rsplit(":", 1)
    try:
        if mod_name.endswith(".py"):
            from pathlib import Path

            path = Path(mod_name)
            if not path.is_file():
                raise FileNotFoundError(f"no file {mod_name}")
            sp = importlib.util.spec_from_file_location(path.stem, path)
            mod = importlib.util.module_from_spec(sp)
            sp.loader.exec_module(mod)
        else:
            mod = importlib.import_module(mod_name)
    except Exception as exc:
        raise ValueError(f"cannot import module {mod_name!r}: {type(exc).__name__}: {exc}"
                         + _file_hint(mod_name, attr, exc)) from exc
    obj = mod
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"{spec} is not callable")
    return obj


def _file_hint(mod_name: str, attr: str, exc: Exception) -> str:
    """For a module that is not importable but is a file here: the ``file.py:FACTORY`` form to use."""
    from pathlib import Path

    if not isinstance(exc, ModuleNotFoundError) or mod_name.endswith(".py"):
        return ""
    path = Path(*mod_name.split(".")).with_suffix(".py")
    if path.is_file():
        return (f"; {path} is here, but the current folder is not on the import path: pass the file, "
                f"{path}:{attr}")
    return (f"; a module must be installed or on PYTHONPATH (for a file, pass its path: "
            f"path/to/{mod_name.split('.')[-1]}.py:{attr})")


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    if args.command in ("reproduce", "analyze"):
        return _study(args)
    if args.command == "steady-state":
        from . import models, solve_steady_state

        name = args.model.replace("-", "_")
        if name not in models.__all__:
            return _error("steady-state", f"unknown model {args.model!r}; built-in: {', '.join(models.__all__)}")
        ss = solve_steady_state(getattr(models, name)())
        print(json.dumps(ss.to_dict(), indent=2))
        return 0 if ss.success else 1
    return 0  # pragma: no cover


def _finish(rep: dict, out, paper: bool) -> int:
    from .study.reproduce import table1_markdown

    print(table1_markdown(rep, paper=paper))
    missing = rep.get("not_computed", [])
    line = f"\nreport: {out}/report.md ({rep['timing']['total_s']} s)"
    if missing:
        stages = rep.get("stages", {})
        roots = [k for k in missing if stages[k].get("reason", {}).get("type") != "dependency"]
        deps = len(missing) - len(roots)
        print(line + f"; not computed: {', '.join(roots)}"
              + (f" (and {deps} stage{'s' if deps != 1 else ''} that need{'s' if deps == 1 else ''} it)" if deps else ""))
        return 1
    print(line)
    return 0


class _ArgumentError(Exception):
    """A bad argument of ``reproduce``/``analyze``: one line, exit code 2."""


def _error(cmd: str, msg) -> int:
    print(f"lqempc {cmd}: error: {msg}", file=sys.stderr)
    return 2


def _user_model(args):
    """The model of ``analyze``: what ``MODULE:FACTORY`` returns, with ``--box`` applied."""
    from .exceptions import ModelError
    from .model.problem import EconomicOCP

    try:
        factory = load_factory(args.factory)
    except ValueError as exc:
        raise _ArgumentError(str(exc)) from None
    try:
        prob = factory()
    except Exception as exc:  # user code: any failure is a one-line argument error
        raise _ArgumentError(f"{args.factory}() raised {type(exc).__name__}: {exc}") from None
    if not isinstance(prob, EconomicOCP):
        raise _ArgumentError(f"{args.factory}() returned {type(prob).__name__}, expected an lqempc.EconomicOCP")
    if args.box is not None:
        try:
            prob = prob.replace(sample_box=args.box)
        except ModelError as exc:
            raise _ArgumentError(f"--box: {exc}") from None
    return prob


def _study(args) -> int:
    """``reproduce`` and ``analyze``: argument checks (exit 2, nothing left behind), then the study."""
    import shutil
    from pathlib import Path

    from .exceptions import ModelError, StudyError
    from .study.reproduce import StudySettings, run_study
    from .study import check_writable

    out = Path(args.out)
    try:
        created = check_writable(out)
    except StudyError as exc:
        return _error(args.command, exc)
    paper = args.command == "reproduce"
    try:
        if paper:
            from .models import cstr

            prob, N, samples = cstr(), None, None
        else:
            prob, N, samples = _user_model(args), args.N, args.samples
    except _ArgumentError as exc:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        return _error(args.command, exc)
    settings = StudySettings.make(quick=args.quick, workers=args.workers, N=N, samples=samples,
                                  periods=args.periods)
    try:
        rep = run_study(prob, out, settings, paper=paper, quiet=args.quiet, resume=args.resume,
                        verbose=args.verbose, scheduler=args.scheduler)
    except (ModelError, StudyError) as exc:  # the folder in use or damaged, --resume of another study, no scheduler
        return _error(args.command, exc)
    return _finish(rep, args.out, paper)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
