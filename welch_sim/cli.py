"""Command-line interface: ``welch-sim {run,list,info,view,sweep}``.

Exit codes: 0 success; 2 bad input (one line on stderr naming the file, key and the
allowed values); 3 a run finished but the robot fell, detached from the wall or
violated a joint limit, or its MPC fell back on more than ``run.max_fallback_share`` of
the ticks (outputs are written); 130 interrupted (partial outputs); 141
stdout's reader closed it early (``welch-sim list | head -2``: no traceback, as a
program killed by SIGPIPE).

This module imports only the standard library at its top: the rest (numpy, MuJoCo,
the controllers) is imported inside :func:`main`, where a Ctrl-C during those imports
ends with one line and exit code 130 rather than a traceback.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import sys

from welch_sim import __version__
from welch_sim.interrupts import DEFER, RAISE, Guard

#: exit code when stdout's reader closed it early (a shell's 128 + SIGPIPE)
EXIT_BROKEN_PIPE = 141


def build_parser() -> argparse.ArgumentParser:
    from welch_sim.app import add_list_parser, add_run_parser, add_view_parser
    from welch_sim.info import add_info_parser
    from welch_sim.sweep import add_sweep_parser, list_sweeps

    parser = argparse.ArgumentParser(
        prog="welch-sim",
        description="MuJoCo testbed for the WelCH hexapod and its constrained predictive "
        "tracking controller (Drones 2022, 6(9), 246).",
        epilog="Run 'welch-sim COMMAND --help' for the flags of a command.",
    )
    parser.add_argument("--version", action="version", version=f"welch-sim {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_run_parser(subparsers)
    add_list_parser(subparsers, list_sweeps)
    add_info_parser(subparsers)
    add_view_parser(subparsers)
    add_sweep_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``welch-sim`` with ``argv`` (default: the command line); returns the exit code.

    Without ``argv`` this is the program itself, which then leaves with SIGINT ignored:
    a Ctrl-C while the interpreter shuts down cannot turn the exit code into a traceback.
    """
    try:
        code = _main(argv)
        sys.stdout.flush()  # a reader gone (``| head``) shows here, not at the exit
    except BrokenPipeError:
        if not _stdout_reader_gone():
            raise  # a pipe of something else: a real error
        # The reader of stdout closed it early: what it wanted it has, so no traceback.
        # stdout goes to devnull, where the interpreter's last flush cannot fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        code = EXIT_BROKEN_PIPE
    if argv is None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


def _stdout_reader_gone() -> bool:
    """Whether stdout is a pipe whose reader has closed it (its write end polls as an
    error); False for anything that is not such a pipe."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return False
    poller = select.poll()
    poller.register(fd, select.POLLOUT)
    return any(event & select.POLLERR for _, event in poller.poll(0))


def _main(argv: list[str] | None) -> int:
    try:
        with Guard(DEFER) as guard:  # imports: a Ctrl-C waits for them (see interrupts)
            from welch_sim.exceptions import WelchSimError
            from welch_sim.video import use_offscreen_gl, use_viewer_gl

            parser = build_parser()
            guard.check()
            guard.set(RAISE)
            args = parser.parse_args(argv)
            if args.command is None:
                parser.print_help()
                return 0
            if args.command == "view":
                use_viewer_gl()  # the interactive viewer's own GLFW context
            else:
                use_offscreen_gl()  # before any command imports mujoco (it reads MUJOCO_GL)
            try:
                return int(args.func(args))
            except WelchSimError as exc:
                if guard.requested:
                    raise KeyboardInterrupt from exc
                print(f"welch-sim: {exc}", file=sys.stderr)
                return 2
    except KeyboardInterrupt:
        # A Ctrl-C outside a run's own handling (start-up, imports): one line, no
        # traceback, and no second Ctrl-C breaking this line.
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            print("welch-sim: interrupted", file=sys.stderr)
        finally:
            signal.signal(signal.SIGINT, previous)
        return 130


if __name__ == "__main__":
    sys.exit(main())
