"""Command-line interface: ``welch-sim {run,list,info,view,...}``."""

from __future__ import annotations

import argparse
import sys

from welch_sim import __version__
from welch_sim.info import add_info_parser


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="welch-sim",
        description="MuJoCo testbed for the WelCH hexapod and its constrained predictive "
        "tracking controller.",
    )
    parser.add_argument("--version", action="version", version=f"welch-sim {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_info_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    if hasattr(args, "func"):
        return args.func(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
