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
_workers = _int_at_least(0, "a non-negative integer (0: all cores)")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(
        prog="lqempc",
        description="Analyse economic MPC through the LQ approximation of its OCP "
                    "(Faulwasser & Zanon, 'Primal or Dual Terminal Constraints in Economic MPC?').",
    )
    p.add_argument("--version", action="version", version=f"lqempc {__version__}")
    sub = p.add_subparsers(dest="command")
    r = sub.add_parser("reproduce", help="reproduce the paper's study of its reactor (Table 1, Figure 1, ...)")
    r.add_argument("--out", default="lqempc-report", help="output directory (default: lqempc-report)")
    r.add_argument("--quick", action="store_true", help="coarser grids and fewer horizons")
    r.add_argument("--workers", type=_workers, default=0, help="worker processes (default: all cores)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    a = sub.add_parser("analyze", help="the same study for your model: MODULE:FACTORY returning an EconomicOCP "
                                       "(this imports and runs your code)")
    a.add_argument("factory", metavar="MODULE:FACTORY",
                   help="an importable module (installed or on PYTHONPATH) or a file path like "
                        "models.py, and a function returning an lqempc.EconomicOCP")
    a.add_argument("--N", type=_positive_int, default=10, help="horizon of the assumption checks (default 10)")
    a.add_argument("--out", default="lqempc-analysis", help="output directory (default: lqempc-analysis)")
    a.add_argument("--quick", action="store_true")
    a.add_argument("--workers", type=_workers, default=0, help="worker processes (default: all cores)")
    a.add_argument("--quiet", action="store_true")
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
        raise ValueError(f"cannot import module {mod_name!r}: {type(exc).__name__}: {exc}") from exc
    obj = mod
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"{spec} is not callable")
    return obj


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    if args.command == "reproduce":
        from .reproduce import reproduce, table1_markdown

        rep = reproduce(args.out, quick=args.quick, workers=args.workers, quiet=args.quiet)
        print(table1_markdown(rep, paper=True))
        print(f"\nreport: {args.out}/report.md ({rep['timing']['total_s']} s)")
        return 0
    if args.command == "analyze":
        from .problem import EconomicOCP
        from .reproduce import StudySettings, run_study, table1_markdown

        try:
            factory = load_factory(args.factory)
        except ValueError as exc:
            print(f"lqempc analyze: {exc}", file=sys.stderr)
            return 2
        try:
            prob = factory()
        except Exception as exc:
            print(f"lqempc analyze: {args.factory}() raised {type(exc).__name__}: {exc}", file=sys.stderr)
            return 2
        if not isinstance(prob, EconomicOCP):
            print(f"lqempc analyze: {args.factory}() returned {type(prob).__name__}, expected an "
                  "lqempc.EconomicOCP", file=sys.stderr)
            return 2
        rep = run_study(prob, args.out, StudySettings.make(quick=args.quick, workers=args.workers, N=args.N),
                        paper=False, quiet=args.quiet)
        print(table1_markdown(rep, paper=False))
        print(f"\nreport: {args.out}/report.md ({rep['timing']['total_s']} s)")
        return 0
    if args.command == "steady-state":
        from . import models, solve_steady_state

        name = args.model.replace("-", "_")
        if name not in models.__all__:
            print(f"lqempc: unknown model {args.model!r}; built-in: {', '.join(models.__all__)}",
                  file=sys.stderr)
            return 2
        ss = solve_steady_state(getattr(models, name)())
        print(json.dumps(ss.to_dict(), indent=2))
        return 0 if ss.success else 1
    return 0  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
