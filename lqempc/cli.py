"""Command-line interface ``lqempc``."""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(
        prog="lqempc",
        description="Analyse economic MPC through the LQ approximation of its OCP "
                    "(Faulwasser & Zanon, 'Primal or Dual Terminal Constraints in Economic MPC?').",
    )
    p.add_argument("--version", action="version", version=f"lqempc {__version__}")
    sub = p.add_subparsers(dest="command")
    ss = sub.add_parser("steady-state", help="solve the steady-state problem of the paper's reactor")
    ss.add_argument("--model", default="cstr", help="built-in model name (default: cstr)")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    if args.command == "steady-state":
        import json

        from . import models, solve_steady_state

        factory = getattr(models, args.model.replace("-", "_"), None)
        if factory is None or args.model.startswith("_"):
            print(f"lqempc: unknown model {args.model!r}; built-in: {', '.join(models.__all__)}",
                  file=sys.stderr)
            return 2
        ss = solve_steady_state(factory())
        print(json.dumps(ss.to_dict(), indent=2))
        return 0 if ss.success else 1
    return 0  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
