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

    # simulate (issue 3): batched MJX rollouts -> dataset.
    p = sub.add_parser(
        "simulate",
        help="simulate HyQ rollouts in MJX and write a dataset",
        description="Simulates HyQ walking (crawl/trot) over ground with ice patches in "
        "MuJoCo MJX and writes sensor logs and ground-truth slip labels to DIR "
        "(manifest.json + chunk_*.npz). Rerun with the same arguments to resume.",
    )
    p.add_argument("--scenario", required=True, choices=_scenario_names(), help="scenario")
    p.add_argument("--rollouts", type=_positive_int, default=8, help="number of rollouts N")
    p.add_argument(
        "--seconds", type=_positive_float, default=None, help="rollout length (default: scenario)"
    )
    p.add_argument("--seed", type=int, default=0, help="dataset seed")
    p.add_argument("--out", required=True, metavar="DIR", help="dataset directory")
    p.add_argument("--batch", type=_positive_int, default=8, help="rollouts simulated at once")
    p.add_argument("--v-slip", type=_positive_float, default=0.05, help="slip threshold [m/s]")
    p.add_argument(
        "--noise-scale", type=_nonneg_float, default=1.0, help="presets: sensor noise multiplier"
    )
    p.set_defaults(func=_cmd_simulate)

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


def _scenario_names() -> tuple[str, ...]:
    # kept in sync with jaxslip.model.scenarios.SCENARIOS (checked by a test);
    # importing it here would load JAX for every --help
    return ("crawl-one", "crawl-multi", "trot-one", "trot-multi", "random")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    value = _nonneg_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _nonneg_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def _cmd_simulate(args: argparse.Namespace) -> int:
    """``jaxslip simulate``: runs the scenario's rollouts and writes the dataset."""
    from tqdm import tqdm

    from jaxslip.model import scenarios, simulate

    seconds = args.seconds or scenarios.DEFAULT_SECONDS[args.scenario]
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise InputError("--out", None, f"{args.out} exists and is not a directory")
    total = args.rollouts * int(round(seconds * 1000))
    with tqdm(total=total, unit="step", unit_scale=True, desc=f"simulate {args.scenario}") as bar:

        def progress(done, _total):
            bar.update(done - bar.n)

        manifest = simulate.generate_dataset(
            args.out,
            args.scenario,
            args.rollouts,
            seconds,
            args.seed,
            batch=min(args.batch, args.rollouts),
            v_slip=args.v_slip,
            noise_scale=args.noise_scale,
            on_progress=progress,
        )
    c = manifest["counts"]
    print(
        f"wrote {args.out}: {c['rollouts']} rollouts x {seconds:g} s, "
        f"{c['valid']} valid, {c['invalid']} invalid (fallen or diverged)"
    )
    return 0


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
