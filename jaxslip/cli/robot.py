"""``jaxslip robot check``: bring your own robot (SPEC §13)."""

import argparse

from jaxslip.cli._args import positive_float


def register(sub) -> None:
    """Adds this family's commands to ``jaxslip``'s subparsers."""
    _parser_robot(sub)


def _parser_robot(sub) -> None:
    """``jaxslip robot`` (issue 19): check a robot spec."""
    # robot (issue 19): bring your own robot.
    p = sub.add_parser(
        "robot",
        help='check a robot spec (README "Your robot")',
        description="Robot specs (SPEC §13). `jaxslip robot check SPEC` loads a spec file "
        "(or a shipped robot's name), prints its mass, nominal height, leg lengths and "
        "derived gains, compares its foot kinematics with MuJoCo's sites, stands it for 2 s "
        "and walks it a few seconds in each gait on uniform ground, and says what fails.",
    )
    rsub = p.add_subparsers(dest="robot_command", metavar="ACTION")
    rsub.required = True
    c = rsub.add_parser("check", help="load, print, check kinematics, stand and walk a robot")
    c.add_argument("spec", metavar="SPEC", help="robot spec file (TOML/JSON), or a shipped name")
    c.add_argument("--seconds", type=positive_float, default=4.0, help="walk length per gait")
    c.add_argument("--no-walk", action="store_true", help="skip the stand and walks (no MJX)")
    c.set_defaults(func=_cmd_robot_check)


def _cmd_robot_check(args: argparse.Namespace) -> int:
    """``jaxslip robot check``: loads a spec, prints it, checks it; exit 1 if a check fails."""
    from jaxslip import robot_check

    ok = robot_check.check(args.spec, seconds=args.seconds, walk=not args.no_walk, out=print)
    return 0 if ok else 1
