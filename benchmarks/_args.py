"""The command line of the benchmark scripts that take no options."""

from __future__ import annotations

import argparse


def parse_no_options(doc: str, argv: list[str] | None = None) -> None:
    """Parse a benchmark's command line: ``--help`` prints ``doc`` (what it measures and
    which result it writes) and exits 0; any argument is refused (exit 2), so that
    nothing runs, and no committed result is rewritten, on a mistyped request."""
    argparse.ArgumentParser(
        description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    ).parse_args(argv)
