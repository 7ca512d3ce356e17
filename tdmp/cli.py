"""The ``tdmp`` command line.

Every user-facing failure is a :class:`tdmp.TdmpError`; :func:`main` prints its one-line
message to stderr and exits with status 2, and no command leaves a partial output file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .validation import TdmpError

__all__ = ["main"]


def _demo(args) -> None:
    from .demo import run_demo

    run_demo(Path(args.out))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tdmp", description="Task-oriented generalization of Dynamic Movement Primitives.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = commands.add_parser(
        "demo", help="run the singular-obstacle scenario and write its figure",
        description="Imitate the singular-obstacle scenario's demonstrations, print the "
                    "reproduction errors and write a figure of demonstrations vs DMPs.")
    demo.add_argument("--out", default="tdmp-demo", help="output directory (default: %(default)s)")
    demo.set_defaults(run=_demo)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.run(args)
    except TdmpError as exc:
        print(f"tdmp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tdmp {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
