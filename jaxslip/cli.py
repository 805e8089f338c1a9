"""Command line: ``jaxslip <command> ...``.

The only module that parses arguments, prints and exits. Every command is a
function ``_cmd_<name>(args)`` registered in ``_build_parser``; library errors
of type ``InputError`` become one line on stderr and exit status 2.
"""

import argparse
import sys

from jaxslip import __version__
from jaxslip.errors import InputError

EXIT_USER_ERROR = 2


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxslip", description="Slip detection for quadruped robots (HyQ, MuJoCo MJX, JAX)."
    )
    parser.add_argument("--version", action="version", version=f"jaxslip {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    # Commands register themselves below, one block each.
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``jaxslip`` console script."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as err:
        print(f"jaxslip {args.command}: error: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(f"jaxslip {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
