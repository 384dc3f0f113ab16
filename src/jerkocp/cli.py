"""The ``jerkocp`` command."""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["main", "CommandError"]


from ._cli_more import CommandError


def _cmd_table1(args) -> int:
    from .paper import format_table1, table1

    tab = table1()
    if args.json:
        print(json.dumps(tab, indent=2))
    else:
        print(format_table1(tab, args.digits))
    return 0


def _cmd_demo(args) -> int:
    from .demo import run_demo

    return run_demo(args.out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jerkocp",
        description="Jerk-optimal robot joint motion planning (Lupu & Negroiu).",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"jerkocp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("table1", help="compute the paper's Table 1")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--digits", type=int, default=4, help="decimals in the text table")
    p.set_defaults(func=_cmd_table1)

    p = sub.add_parser("demo", help="Table 1, the paper's motion, and a limited robot plan")
    p.add_argument("--out", default="demo-output", help="folder for plots and CSV files")
    p.set_defaults(func=_cmd_demo)

    from . import _cli_more

    _cli_more.add_commands(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CommandError as exc:
        print(f"jerkocp {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
