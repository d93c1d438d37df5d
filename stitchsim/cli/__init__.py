"""Command-line interface: argument parsing, printing and exit codes; no physics.

One module per command family (``run``, ``studies``, ``plan``, ``robot``), each registering
its commands with ``common.command``; ``common`` holds what they share. Exit codes: 0
success, 1 a simulation or planner that did not converge (or an infeasible robot plan), 2
bad input (one line on stderr naming the file or argument, no traceback), 130 Ctrl-C or
SIGTERM. No other stitchsim module imports this package.
"""

from __future__ import annotations

import argparse
import sys
import warnings

from stitchsim import __version__
from stitchsim.cli import plan, robot, run, studies  # noqa: F401  (they register commands)
from stitchsim.cli.common import (
    COMMANDS,
    _Parser,
    check_options,
    check_paths,
    error_line,
    number_options,
)
from stitchsim.errors import ConvergenceError, InputError

#: the commands in the order ``--help`` lists them
ORDER = ("run", "calibrate", "table1", "converge", "table2", "robustness", "plan-stitch",
         "centre-verdict", "sweep", "feasibility", "render", "demo")

__all__ = ["COMMANDS", "build_parser", "check_paths", "error_line", "main", "number_options"]


def build_parser(commands: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser of every command, or (``commands``) with the options of those only: the
    others are listed with their help line, their options (and the modules their defaults
    come from) are not built.

    Args:
        commands: the command names whose options to build (None: all).

    Returns:
        The top-level parser; its ``commands`` maps each name to its subparser.
    """
    parser = _Parser(
        prog="stitchsim",
        description="Robot-assisted suturing simulator (RKPM tissue, curved needle, MuJoCo robot).",
    )
    parser.add_argument("--version", action="version", version=f"stitchsim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in sorted(COMMANDS, key=lambda n: (ORDER.index(n) if n in ORDER else len(ORDER), n)):
        help_text, setup, func = COMMANDS[name]
        p = sub.add_parser(name, help=help_text, description=help_text)
        if commands is None or name in commands:
            setup(p)
        p.set_defaults(func=func)
        parser.commands[name] = p
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run a subcommand; numpy floating-point warnings never reach the terminal (a run that
    diverges says so in its one error line).

    Args:
        argv: the words after ``stitchsim`` (None: ``sys.argv[1:]``).

    Returns:
        The exit code: the command's own (0 success), 1 did not converge, 2 bad input,
        130 Ctrl-C or SIGTERM.
    """
    words = sys.argv[1:] if argv is None else argv
    # the command is the first word that is not an option (the top level has only --help
    # and --version): only its options are built
    parser = build_parser([next((w for w in words if not w.startswith("-")), "")])
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    import numpy as np

    from stitchsim.pool import sigterm_as_interrupt

    try:
        # SIGTERM is Ctrl-C: one line, no partial file (atomic writes), no child left
        with sigterm_as_interrupt(), warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            check_options(parser.commands[args.command], args)
            check_paths(args.command, args)
            return int(args.func(args) or 0)
    except InputError as exc:
        print(f"stitchsim: error: {error_line(exc)}", file=sys.stderr)
        return 2
    except ConvergenceError as exc:
        print(f"stitchsim: did not converge: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("stitchsim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
