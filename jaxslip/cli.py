"""Command line: ``jaxslip <command> ...``.

The only module that parses arguments, prints and exits. Every command is a
function ``_cmd_<name>(args)`` registered in ``_build_parser``; library errors
of type ``InputError`` become one line on stderr and exit status 2.
"""

import argparse
import os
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

    # detect (issue 4): hard-threshold thesis detector on a robot log.
    p = sub.add_parser(
        "detect",
        help="flag foot slips in a robot log (NPZ, CSV, ROS bag)",
        description="Runs the thesis slip detector (SPEC §4, hard thresholds) on a robot log "
        "and writes slip flags, filtered ΔV̄ and ΔP, contact and ε_v to an NPZ (SPEC §10).",
    )
    p.add_argument("--config", required=True, metavar="C.json", help="detector config (SPEC §10)")
    p.add_argument("log", metavar="LOG", help="robot log: .npz, .csv, ROS1 .bag or ROS2 bag folder")
    p.add_argument("--out", required=True, metavar="OUT.npz", help="output (written atomically)")
    p.add_argument(
        "--eps-v-mode",
        choices=("config", "percentile"),
        default="config",
        help="ε_v from the config (default) or the config's percentile of this log's stance ΔV̄",
    )
    p.add_argument("--plot", metavar="OUT.png", help="also draw ΔV̄, ΔP, contact and flags per leg")
    p.add_argument("--joint-states-topic", default="/joint_states", help="ROS bags: measured")
    p.add_argument(
        "--joint-states-des-topic", default="/joint_states_des", help="ROS bags: desired"
    )
    p.set_defaults(func=_cmd_detect)
    return parser


def _writable(path: str, option: str) -> str:
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InputError(option, None, f"folder {folder} does not exist")
    if os.path.isdir(path):
        raise InputError(option, None, f"{path} is a folder")
    return path


def _cmd_detect(args: argparse.Namespace) -> int:
    """``jaxslip detect``: reads config and log, detects, writes OUT.npz (and the plot)."""
    import io

    import numpy as np

    from jaxslip import logs
    from jaxslip.detect import plot, runtime

    _writable(args.out, "--out")
    if args.plot:
        _writable(args.plot, "--plot")
    config = runtime.load_config(args.config)
    topics = logs.RosTopics(args.joint_states_topic, args.joint_states_des_topic)
    log = logs.read_log(args.log, topics=topics, contact_f_min=config.contact_f_min)
    result = runtime.detect_log(log, config, args.eps_v_mode, source=args.log)
    png = None
    if args.plot:
        buf = io.BytesIO()
        plot.detection_figure(log["t"], result, config.eps_p).savefig(buf, format="png", dpi=110)
        png = buf.getvalue()
    runtime.atomic_write(args.out, lambda f: np.savez(f, **result))
    if png is not None:
        runtime.atomic_write(args.plot, lambda f: f.write(png))
    n_t = result["slip"].shape[0]
    flagged = ", ".join(
        f"{leg} {int(n)}" for leg, n in zip(logs.LEGS, result["slip"].sum(0), strict=True)
    )
    print(f"{args.log}: {n_t} samples; flagged samples per leg: {flagged}; wrote {args.out}")
    return 0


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
