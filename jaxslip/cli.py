"""Command line: ``jaxslip <command> ...``.

The only module that parses arguments, prints and exits. Every command is a
function ``_cmd_<name>(args)`` registered in ``_build_parser``; library errors
of type ``InputError`` become one line on stderr and exit status 2.
"""

import argparse
import contextlib
import os
import sys
import threading
import time

from jaxslip import __version__, compile_cache
from jaxslip.errors import InputError

EXIT_USER_ERROR = 2
#: Packages a command may need that a lean install (e.g. a robot's runtime venv,
#: ``pip install --no-deps``) can lack, and how to get them: exit 2, not a traceback.
OPTIONAL_PACKAGES = {
    "mujoco": "pip install 'mujoco>=3.3,<4' 'mujoco-mjx>=3.3,<4' (simulation, robot specs, "
    "and configs that record no robot's chain)",
    "warp": "pip install jaxslip[warp] (--physics warp)",
    "rosbags": "pip install jaxslip[ros] (ROS bag logs)",
    "jax": "pip install jaxslip",
    "optax": "pip install jaxslip",
    "matplotlib": "pip install jaxslip",
    "tqdm": "pip install jaxslip",
}


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxslip", description="Slip detection for quadruped robots (MuJoCo MJX, JAX)."
    )
    parser.add_argument("--version", action="version", version=f"jaxslip {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    # Commands register themselves below, one block each.

    # demo (issue 6): the default job.
    p = sub.add_parser(
        "demo",
        help="the default job: simulate, tune, export, evaluate, report",
        description="Simulates a small randomised dataset of the robot in MJX, tunes the "
        "slip-aware state estimator (and the thesis detector, for comparison) against the "
        "slip labels, exports OUT/tuned.json, evaluates it side by side with the thesis and Focchi "
        "detectors on held-out rollouts and writes OUT/report.md with figures. Rerun to resume.",
    )
    _add_detector(p, default="estimator")
    _add_robot(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--train-rollouts", type=_positive_int, default=16)
    p.add_argument("--test-rollouts", type=_positive_int, default=8)
    p.add_argument("--seconds", type=_positive_float, default=10.0, help="rollout length")
    p.add_argument("--tune-steps", type=_positive_int, default=150)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_demo)

    # simulate (issue 3): batched MJX rollouts -> dataset.
    p = sub.add_parser(
        "simulate",
        help="simulate rollouts of a robot in MJX (or MuJoCo Warp) and write a dataset",
        description="Simulates a robot (--robot; default HyQ) walking (crawl/trot) over ground "
        "with ice patches in "
        "MuJoCo MJX (--physics warp: MuJoCo Warp) and writes sensor logs and ground-truth "
        "slip labels to DIR (manifest.json + chunk_*.npz). Rerun with the same arguments to "
        "resume.",
    )
    p.add_argument("--scenario", required=True, choices=_scenario_names(), help="scenario")
    _add_robot(p)
    p.add_argument("--rollouts", type=_positive_int, default=8, help="number of rollouts N")
    p.add_argument(
        "--seconds", type=_positive_float, default=None, help="rollout length (default: scenario)"
    )
    p.add_argument("--seed", type=int, default=0, help="dataset seed")
    p.add_argument("--out", required=True, metavar="DIR", help="dataset directory")
    p.add_argument(
        "--batch",
        type=_positive_int,
        default=8,
        help="rollouts per chunk, simulated at once on each device (N devices: N chunks)",
    )
    _add_devices(p)
    p.add_argument("--v-slip", type=_positive_float, default=0.05, help="slip threshold [m/s]")
    p.add_argument("--noise-scale", type=_nonneg_float, default=1.0, help="sensor noise multiplier")
    _add_record(p)
    _add_physics(p)
    _add_randomize(p)
    _add_processes(p, wait=True)
    p.set_defaults(func=_cmd_simulate)

    # merge (issue 23): datasets of one scenario, robot and settings -> one dataset.
    p = sub.add_parser(
        "merge",
        help="merge datasets of one scenario, robot and settings (other seeds) into one",
        description="Merges complete datasets (jaxslip simulate, other seeds) of one scenario, "
        "robot and settings into a new dataset folder OUT, without copying: its chunks are hard "
        "links to the inputs' chunk files (symbolic links across filesystems). Rollouts keep "
        "their index within their seed; the manifest lists the seeds. A field that differs is "
        "refused, by name.",
    )
    p.add_argument("inputs", nargs="+", metavar="DIR", help="datasets to merge (two or more)")
    p.add_argument("--out", required=True, metavar="DIR", help="new dataset (must not exist)")
    p.set_defaults(func=_cmd_merge)

    # detect (issue 4): hard-threshold thesis detector on a robot log.
    p = sub.add_parser(
        "detect",
        help="flag foot slips in a robot log (NPZ, CSV, ROS bag)",
        description="Runs the config's slip detector (hard thresholds; the config names the "
        "detector, SPEC §12) on a robot log and writes slip flags, contact, the detector's "
        "signals (thesis: filtered ΔV̄, ΔP) and calibrated thresholds (thesis: ε_v) to an NPZ.",
    )
    p.add_argument("--config", required=True, metavar="C.json|NAME", help=_config_help())
    p.add_argument("log", metavar="LOG", help="robot log: .npz, .csv, ROS1 .bag or ROS2 bag folder")
    p.add_argument("--out", required=True, metavar="OUT.npz", help="output (written atomically)")
    p.add_argument(
        "--eps-v-mode",
        choices=("config", "percentile"),
        default="config",
        help="calibrated thresholds from the config (default), or recomputed from this log "
        "(thesis: ε_v as the config's percentile of this log's stance ΔV̄)",
    )
    p.add_argument("--plot", metavar="OUT.png", help="also draw ΔV̄, ΔP, contact and flags per leg")
    p.add_argument("--joint-states-topic", default="/joint_states", help="ROS bags: measured")
    p.add_argument(
        "--joint-states-des-topic", default="/joint_states_des", help="ROS bags: desired"
    )
    p.add_argument("--imu-topic", default="/imu", help="ROS bags: sensor_msgs/Imu (optional)")
    p.add_argument(
        "--robot",
        metavar="NAME|SPEC",
        default=None,
        help="the robot of a config that records none (older configs; default: hyq); a "
        "config that records its robot uses that one",
    )
    _add_mismatch(p)
    p.set_defaults(func=_cmd_detect)

    # tune (issue 5): optax tuning of the soft detector against slip labels -> config.
    p = sub.add_parser(
        "tune",
        help="tune a detector on a dataset and export a config",
        description="Tunes a detector's parameters (soft form, optax; thesis: m, p, ε_p and "
        "the low-pass cut-off) against the dataset's slip labels on training rollouts, with "
        "early stopping on the validation F1 of the hard detector (ties broken by the "
        "validation loss); exports the SPEC §12 config with calibrated thresholds (thesis: "
        "ε_v) from the training rollouts, and says when no check beat the starting point "
        "(the config then equals it).",
    )
    _add_detector(p)
    _add_source(p, rollouts=4096)
    p.add_argument("--out", required=True, metavar="TUNED.json", help="config to write")
    p.add_argument("--report", metavar="DIR", help="also write report (figures, comparisons)")
    p.add_argument("--steps", type=_positive_int, default=200, help="maximum optimiser steps")
    p.add_argument("--lr", type=_positive_float, default=0.05, help="Adam learning rate")
    p.add_argument("--loss", choices=("soft_f1", "weighted_ce"), default="soft_f1")
    p.add_argument("--batch-rollouts", type=_positive_int, default=8, help="rollouts per step")
    p.add_argument(
        "--window-s",
        type=_positive_float,
        default=None,
        help="train on windows of this length [s], warm-started from the hard detector "
        "(default: whole rollouts); --batch-rollouts then counts windows",
    )
    p.add_argument("--burn-in-s", type=_nonneg_float, default=0.2, help="window burn-in [s]")
    p.add_argument(
        "--per-leg",
        action="store_true",
        help="tune per-leg fields (estimator: threshold_mps) leg by leg "
        "(default: the four legs move together)",
    )
    p.add_argument("--eval-every", type=_positive_int, default=10, help="steps between checks")
    p.add_argument("--patience", type=_positive_int, default=6, help="checks without gain")
    p.add_argument("--seed", type=int, default=0, help="tuner seed (minibatches)")
    p.add_argument("--split-seed", type=int, default=0, help="train/validation split seed")
    p.add_argument("--val-fraction", type=_fraction, default=0.25, help="validation share")
    p.add_argument(
        "--contact",
        choices=("estimated", "true", "planned", "fused"),
        default="estimated",
        help="detector contact input (default: estimated from torques, SPEC §3; fused: that "
        "estimate told the gait's planned stance, as from a controller that publishes it)",
    )
    p.add_argument(
        "--contact-f-min",
        type=_positive_float,
        default=None,
        help="F_min [N] of the quasi-static contact estimate of configs before 2026-12-23 "
        "(||F|| > F_min, zero joint accelerations); default: the dynamic estimate (SPEC §3: "
        "leg dynamics, foot height, hysteresis) with the robot's defaults",
    )
    p.add_argument(
        "--tune-contact",
        action="store_true",
        help="first tune the dynamic contact estimate against the simulator's contact on the "
        "same split (optax; jaxslip.tune.contact), then the detector on it",
    )
    p.add_argument("--no-grid", action="store_true", help="report: skip the grid search")
    p.add_argument(
        "--allow-zero-f1",
        action="store_true",
        help="write the config even when the validation F1 is 0 at every check although the "
        "validation rollouts hold slips (refused by default: exit 2, no config)",
    )
    p.add_argument("--gait", choices=("crawl", "trot"), help="tune on this gait's rollouts only")
    p.add_argument(
        "--operating-point",
        choices=("tuned", "events"),
        default="tuned",
        help="tuned (default): the parameters as gradient tuning leaves them; events: then "
        "choose the detector's operating-point fields (estimator: threshold, debounce, flag "
        "gate) on the validation rollouts, per gait: the highest event recall with <= 1 false "
        "alarm per leg-minute (swing included) and an F1 kept >= 0.9 x as tuned, else the "
        "least shortfall from the targets (recorded in the config's provenance)",
    )
    _add_devices(p)
    _add_processes(p, wait=True)
    p.set_defaults(func=_cmd_tune)

    # evaluate (issue 5): SPEC §9 metrics of a config on a dataset.
    p = sub.add_parser(
        "evaluate",
        help="metrics of a detector config on a dataset",
        description="Runs the hard detector of a config on a dataset's valid rollouts and "
        "writes SPEC §9 metrics (pooled and per leg) as JSON.",
    )
    p.add_argument("--config", required=True, metavar="C.json|NAME", help=_config_help())
    _add_source(p, rollouts=256)
    p.add_argument("--json", required=True, metavar="OUT.json", help="metrics to write")
    p.add_argument("--eps-v-mode", choices=("config", "percentile"), default="config")
    p.add_argument("--contact", choices=("estimated", "true", "planned", "fused"),
                   default="estimated")  # fmt: skip
    p.add_argument("--gait", choices=("crawl", "trot"), help="only this gait's rollouts")
    _add_mismatch(p)
    p.set_defaults(func=_cmd_evaluate)

    # sweep (issue 5): hard detector over a parameter grid and scenario factors.
    p = sub.add_parser(
        "sweep",
        help="evaluate a detector over a parameter grid and scenario factors",
        description="Evaluates a detector's hard form at every point of a grid over its "
        "scalar parameters (--param NAME=v1,v2,...; thesis also --margin, --percentile, "
        "--eps-p, --cutoff), in vmapped blocks, on a dataset, pooled and per factor bin "
        "(gait, speed, ice μ); writes OUT/results.csv and heatmaps. Resumable: rerun the "
        "same command.",
    )
    _add_detector(p, default=None)
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=V1,V2",
        type=_param_values,
        help="values of one scalar parameter of the detector (repeat for several)",
    )
    _add_source(p, rollouts=256)
    p.add_argument("--out", required=True, metavar="DIR", help="sweep directory")
    p.add_argument("--config", metavar="C.json|NAME",
                   help=_config_help("fixed parameters (default: thesis)"))  # fmt: skip
    p.add_argument("--margin", type=_float_list, help="thesis: m values, e.g. 0.1,0.3,1")
    p.add_argument("--percentile", type=_float_list, help="thesis: p values")
    p.add_argument("--eps-p", type=_float_list, help="thesis: ε_p values [m]")
    p.add_argument("--cutoff", type=_float_list, help="thesis: cut-off values [Hz]")
    p.add_argument(
        "--factors",
        type=lambda s: tuple(x for x in s.split(",") if x),
        default=(),
        help="comma list of gait,speed,ice_mu",
    )
    p.add_argument(
        "--eps-v-mode", choices=("calibrated", "percentile", "config"), default="calibrated"
    )
    p.add_argument("--contact", choices=("estimated", "true", "planned", "fused"),
                   default="estimated")  # fmt: skip
    p.add_argument("--block", type=_positive_int, default=8, help="grid points per vmap block")
    _add_devices(p)
    _add_processes(p)
    _add_mismatch(p)
    p.set_defaults(func=_cmd_sweep)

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
    c.add_argument("--seconds", type=_positive_float, default=4.0, help="walk length per gait")
    c.add_argument("--no-walk", action="store_true", help="skip the stand and walks (no MJX)")
    c.set_defaults(func=_cmd_robot_check)

    # export (issue 20): a config's hard detector as C++ for the robot's control loop.
    p = sub.add_parser(
        "export",
        help="export a config's detector as C++17 (header + CSV driver)",
        description="Writes DIR/jaxslip_detector.hpp, the config's detector as a header-only "
        "C++17 class (the flags of jaxslip's runtime, from foot- or joint-level samples, "
        "contact given or from torques), and DIR/detect_csv.cpp, a driver: g++ -O2 "
        "-std=c++17 DIR/detect_csv.cpp -o detect_csv; ./detect_csv LOG.csv FLAGS.csv.",
    )
    p.add_argument(
        "--cpp",
        required=True,
        metavar="CONFIG",
        help=_config_help("config to export (thesis or estimator)"),
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    p.set_defaults(func=_cmd_export)
    return parser


def _config_help(what: str = "detector config (SPEC §12)") -> str:
    from jaxslip import configs  # light: the standard library only

    return (f"{what}: a config file, or a shipped config's name ({', '.join(configs.shipped())}: "
            "the robot's recommended detector)")  # fmt: skip


def _add_robot(p: argparse.ArgumentParser, what: str = "the robot") -> None:
    from jaxslip import robots  # light: numpy and the spec reader, no JAX or MuJoCo

    p.add_argument(
        "--robot",
        metavar="NAME|SPEC",
        default=robots.DEFAULT,
        help=f"{what}: a shipped robot ({', '.join(robots.shipped())}) or a robot spec file "
        f'(README "Your robot"; default: {robots.DEFAULT})',
    )


def _add_physics(p: argparse.ArgumentParser, what: str = "") -> None:
    # kept in sync with jaxslip.model.physics.IMPLEMENTATIONS (checked by a test)
    p.add_argument(
        "--physics",
        choices=("mjx", "warp"),
        default="mjx",
        help=f"{what}the physics implementation: mjx (MJX's JAX implementation, default) or "
        "warp (MuJoCo Warp; needs warp-lang: pip install jaxslip[warp]; one device)",
    )
    p.add_argument(
        "--deterministic",
        action="store_true",
        help=f"{what}the same seed gives the same rollouts bit for bit on a GPU too (XLA's "
        "deterministic ops; mjx only; recorded in the manifest; costs time on a GPU)",
    )


def _add_randomize(p: argparse.ArgumentParser, what: str = "") -> None:
    from jaxslip.model import randomize

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = (
        (p.epilog or "")
        + "sim-to-real factors (--randomize, --shift; SPEC §14):\n"
        + ("\n".join("  " + line for line in randomize.describe().splitlines()))
    )
    p.add_argument(
        "--randomize",
        metavar="GROUPS|NAME=LOW:HIGH,...",
        default=None,
        help=f"{what}draw sim-to-real factors per rollout: groups "
        f"{', '.join(g for g in randomize.GROUPS if g != 'timing')} or all (their default "
        "ranges, listed below), or NAME=LOW:HIGH items (default: none, the nominal robot)",
    )
    p.add_argument(
        "--shift",
        metavar="NAME=VALUE",
        action="append",
        default=[],
        help=f"{what}fix a factor for every rollout (a test condition; repeatable), "
        "e.g. --shift mass_scale=1.15 --shift log_rate_hz=500",
    )


def _randomization(args: argparse.Namespace):
    from jaxslip.model import randomize

    return randomize.parse(args.randomize, tuple(args.shift))


def _check_physics(args: argparse.Namespace, devices: bool = True) -> None:
    """Refuses a --physics this process cannot run, before any output starts.

    That is warp without warp-lang, and (with ``devices``) warp on several devices.
    """
    from jaxslip.model import physics

    physics.check(args.physics)
    if devices:
        physics.rollout_devices(args.physics, args.devices)


def _add_mismatch(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--allow-robot-mismatch",
        action="store_true",
        help="run a config tuned for one robot on data of another (refused otherwise)",
    )


def _add_detector(p: argparse.ArgumentParser, default: str | None = "thesis") -> None:
    # validated by jaxslip.detect.registry (an unknown name exits 2 listing the known
    # ones); importing the registry here would load JAX for every --help
    p.add_argument(
        "--detector",
        metavar="NAME",
        default=default,
        help="registered detector: thesis, focchi_one_leg, focchi_multi_leg, ... "
        f"(default: {default or 'the config’s, else thesis'})",
    )


def _add_devices(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--devices",
        type=_positive_int,
        default=None,
        metavar="N",
        help="split the rollouts over the first N local JAX devices (default: all)",
    )


def _add_source(p: argparse.ArgumentParser, rollouts: int) -> None:
    """--data DIR or --simulate SCENARIO, and the simulation's flags (``_simulate_in_process``)."""
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", metavar="DIR", help="dataset (jaxslip simulate)")
    src.add_argument(
        "--simulate",
        choices=_scenario_names(),
        metavar="SCENARIO",
        help="simulate this scenario in this process instead of reading --data "
        "(see --rollouts, --seconds, --sim-seed, --sim-batch, --save-data)",
    )
    p.add_argument("--rollouts", type=_positive_int, default=rollouts, help="--simulate: rollouts")
    p.add_argument(
        "--seconds", type=_positive_float, default=None, help="--simulate: rollout length"
    )
    p.add_argument("--sim-seed", type=int, default=0, help="--simulate: dataset seed")
    p.add_argument(
        "--sim-batch", type=_positive_int, default=4096, help="--simulate: rollouts at once"
    )
    p.add_argument("--save-data", metavar="DIR", help="--simulate: also write the dataset here")
    _add_robot(p, "--simulate: the robot (--data: the dataset's)")
    _add_record(p)
    _add_physics(p, "--simulate: ")
    _add_randomize(p, "--simulate: ")


def _add_processes(p: argparse.ArgumentParser, wait: bool = False) -> None:
    g = p.add_argument_group(
        'several processes (one job over several hosts; README "Several hosts")',
        "give all three to every process of the job, or none: under SLURM (srun) or Open "
        "MPI (mpirun) with several tasks they are detected; else one process",
    )
    g.add_argument("--coordinator", metavar="HOST:PORT", help="address of process 0")
    g.add_argument("--num-processes", type=_positive_int, metavar="N", help="processes in the job")
    g.add_argument("--process-id", type=int, metavar="K", help="this process, 0 <= K < N")
    if wait:
        g.add_argument(
            "--wait-s",
            type=_positive_float,
            default=1800.0,
            metavar="S",
            help="how long a process waits for the others to join the job, and for another's "
            "next chunk, before giving up (exit 2 naming the missing processes; default "
            "%(default)g)",
        )


def _check_outputs(outputs, inputs=(), configs=(), robot=None) -> None:
    """The output rule (``files.check_outputs``), before any work starts.

    Args:
      outputs: ``(option, path)`` of each output file or folder.
      inputs: input files and folders (logs, datasets).
      configs: config arguments (a file, or a shipped config's name).
      robot: a ``--robot`` argument (a spec file, or a shipped robot's name), or None.
    """
    from jaxslip import configs as shipped_configs
    from jaxslip import files
    from jaxslip.robots import robot as robot_spec

    named = []
    for name in configs:
        if name is not None:
            try:
                named.append(shipped_configs.resolve(name))
            except InputError:  # reported when it is read
                pass
    if robot is not None:
        try:
            named.append(robot_spec.spec_path(robot))
        except InputError:
            pass
    files.check_outputs(outputs, [*inputs, *named])


def _join(args: argparse.Namespace) -> tuple[int, int]:
    """Joins the job of several processes the flags (or the launcher) ask for, before any JAX work.

    Returns:
      (process index, process count); (0, 1) for one process.
    """
    from jaxslip import sharding

    wait_s = getattr(args, "wait_s", None) or sharding.JOIN_TIMEOUT_S
    if not (args.coordinator and args.num_processes and args.num_processes > 1):
        return sharding.initialize(args.coordinator, args.num_processes, args.process_id)
    sharding.check_processes(args.coordinator, args.num_processes, args.process_id)
    print(
        f"process {args.process_id} of {args.num_processes}: joining the job at "
        f"{args.coordinator} (waiting up to {wait_s:g} s for every process)",
        flush=True,
    )
    message = sharding.join_timeout_message(args.coordinator, args.num_processes,
                                            args.process_id, wait_s)  # fmt: skip

    def give_up():  # before JAX's own timeout, which aborts the process with a stack trace
        print(f"jaxslip {args.command}: error: {message}", file=sys.stderr, flush=True)
        os._exit(EXIT_USER_ERROR)

    watchdog = threading.Timer(wait_s, give_up)
    watchdog.daemon = True
    watchdog.start()
    try:
        return sharding.initialize(args.coordinator, args.num_processes, args.process_id,
                                   wait_s + 60.0)  # fmt: skip
    finally:
        watchdog.cancel()


def _say(process: tuple[int, int], text: str) -> None:
    """One line about this process's share of a job of several processes (nothing alone)."""
    if process[1] > 1:
        print(f"process {process[0]} of {process[1]}: {text}", flush=True)


def _ranges(pairs) -> str:
    """``[(0, 2), (4, 6)]`` as ``0-1, 4-5`` (half-open ranges, shown inclusive)."""
    return ", ".join(f"{a}-{b - 1}" if b - a > 1 else f"{a}" for a, b in pairs) or "none"


def _check_devices(args: argparse.Namespace) -> None:
    """Refuses a --devices count the process lacks before any output starts."""
    from jaxslip import sharding

    sharding.local_devices(args.devices)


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


def _fraction(text: str) -> float:
    value = _nonneg_float(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got {text!r}")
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


def _cmd_demo(args: argparse.Namespace) -> int:
    """``jaxslip demo``: the default job, with progress."""
    from tqdm import tqdm

    from jaxslip import demo

    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise InputError("--out", None, f"{args.out} exists and is not a directory")
    _check_outputs([("--out", args.out)], robot=args.robot)
    settings = {
        "train_rollouts": args.train_rollouts,
        "test_rollouts": args.test_rollouts,
        "seconds": args.seconds,
        "tune_steps": args.tune_steps,
        "seed": args.seed,
        "detector": args.detector,
        "robot": args.robot,
    }
    bar = None

    def on_stage(text):
        nonlocal bar
        if bar is not None:
            bar.close()
        bar = tqdm(desc=text, unit="it", unit_scale=True)

    def on_progress(done, total):
        bar.total = total
        bar.update(done - bar.n)

    try:
        summary = demo.run_demo(args.out, settings, on_stage, on_progress)
    finally:
        if bar is not None:
            bar.close()
    for name, m in summary["held_out"].items():
        print(f"held-out {name}: F1 {m['f1'] or 0:.3f}, event recall {m['event_recall'] or 0:.3f}")
    print(f"wrote {args.out}/tuned.json and {args.out}/report.md")
    return 0


def _add_record(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--record",
        default="default",
        metavar="WHAT",
        help="time series to keep: 'default' (what the detectors, tuner and evaluation "
        "read), 'all' (also the raw label quantities contact_force_n and foot_vel_w, "
        "q_des, qd_des, base_pos_w) or comma-separated names",
    )
    p.add_argument(
        "--compress",
        action="store_true",
        help="store the dataset's chunks deflate-compressed (about 22 %% smaller, slower to "
        "write; readers need nothing)",
    )


def _cmd_simulate(args: argparse.Namespace) -> int:
    """``jaxslip simulate``: runs the scenario's rollouts and writes the dataset."""
    from jaxslip import generate
    from jaxslip.model import scenarios

    seconds = args.seconds or scenarios.DEFAULT_SECONDS[args.scenario]
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise InputError("--out", None, f"{args.out} exists and is not a directory")
    _check_outputs([("--out", args.out)], robot=args.robot)
    process = _join(args)
    _check_physics(args)
    _check_devices(args)
    job = _sim_job(args, args.scenario, seconds, args.seed, args.batch, v_slip=args.v_slip,
                   noise_scale=args.noise_scale)  # fmt: skip
    _say_chunks(process, job.rollouts, job.batch, "--out", args.out)
    with _progress_bar(f"simulate {job.robot.name} {job.scenario}") as progress:
        manifest = generate.write_job(job, args.out, progress, args.devices, args.wait_s)
    for r in manifest.get("regenerated", []):
        print(f"{args.out}: regenerated {r['file']} ({r['problem']})")
    c = manifest["counts"]
    print(
        f"wrote {args.out}: {c['rollouts']} rollouts x {seconds:g} s, "
        f"{c['valid']} valid, {c['invalid']} invalid (fallen or diverged)"
    )
    return 0


def _cmd_merge(args: argparse.Namespace) -> int:
    """``jaxslip merge DIR... --out DIR``: one dataset of several, by links."""
    from jaxslip import data

    _check_outputs([("--out", args.out)], args.inputs)
    manifest = data.merge(args.inputs, args.out)
    c = manifest["counts"]
    links = sorted({ch["link"] for ch in manifest["chunks"]})
    seeds = ", ".join(str(s["seed"]) for s in manifest["sources"])
    n = len(manifest["chunks"])
    print(f"wrote {args.out}: {c['rollouts']} rollouts ({c['valid']} valid) of seeds {seeds} in "
          f"{n} chunks, {' and '.join(links)} links to the inputs' files")  # fmt: skip
    return 0


def _say_chunks(process, rollouts: int, batch: int, option: str, folder: str) -> None:
    """Prints which chunks and rollouts this process of a job simulates (nothing alone)."""
    from jaxslip import generate

    share = generate.chunk_share(rollouts, batch, *process)
    chunks = ", ".join(str(c) for c, _, _ in share) or "none"
    rows = _ranges([(a, b) for _, a, b in share])
    _say(process, f"simulates chunks {chunks} (rollouts {rows} of {rollouts}) into {folder} "
         f"({option}); process 0 writes the manifest when every chunk exists")  # fmt: skip


def _cmd_detect(args: argparse.Namespace) -> int:
    """``jaxslip detect``: reads config and log, detects, writes OUT.npz (and the plot)."""
    import io

    import numpy as np

    from jaxslip import files, logs, schema
    from jaxslip.detect import plot, runtime

    files.writable_file(args.out, "--out")
    if args.plot:
        files.writable_file(args.plot, "--plot")
    _check_outputs([("--out", args.out), ("--plot", args.plot)], [args.log], [args.config],
                   args.robot)  # fmt: skip
    config = runtime.load_config(args.config)
    robot = config.robot
    if robot is None and args.robot is not None:
        from jaxslip import robots

        robot = robots.load(args.robot)
    elif robot is not None and args.robot is not None:
        raise InputError("--robot", None, f"the config records its robot ({robot.name}); "
                         "--robot is for configs that record none")  # fmt: skip
    topics = logs.RosTopics(args.joint_states_topic, args.joint_states_des_topic, args.imu_topic)
    notes = []
    log = logs.read_log(args.log, topics=topics, robot=robot,
                        contact_f_min=config.contact_model, notes=notes)  # fmt: skip
    runtime.check_robot(config, log, args.log, args.allow_robot_mismatch, robot, notes)
    for note in notes:
        print(f"{args.log}: note: {note}")
    calibration = "log" if args.eps_v_mode == "percentile" else "config"
    result = runtime.detect_log(log, config, calibration, source=args.log)
    png = None
    if args.plot:
        buf = io.BytesIO()
        panels = plot.panels_of(config.det, config.params, result)
        plot.detection_figure(log["t"], result, panels).savefig(buf, format="png", dpi=110)
        png = buf.getvalue()
    files.atomic_write_bytes(args.out, lambda f: np.savez(f, **result))
    if png is not None:
        files.atomic_write_bytes(args.plot, lambda f: f.write(png))
    n_t = result["slip"].shape[0]
    flagged = ", ".join(
        f"{leg} {int(n)}" for leg, n in zip(schema.LEGS, result["slip"].sum(0), strict=True)
    )
    print(
        f"{args.log}: {n_t} samples, detector {config.detector}; flagged samples per leg: "
        f"{flagged}; wrote {args.out}"
    )
    if "filter_reset" in result:
        _say_filter(args.log, log["t"], result)
    return 0


def _say_filter(source: str, t, result: dict) -> None:
    """One line where the estimator's filter rejected samples or reset (nothing otherwise)."""
    import numpy as np

    resets = np.flatnonzero(result["filter_reset"])
    imu = int(np.sum(result["filter_imu_rejected"]))
    legs = int(np.sum(result["filter_rejected"]))
    if not (resets.size or imu or legs):
        return
    where = ", ".join(f"{t[k]:.3f} s" for k in resets[:5]) + (" ..." if resets.size > 5 else "")
    print(f"{source}: note: the filter rejected {imu} IMU samples and {legs} leg innovations "
          f"(non-finite or absurd) and reset {resets.size} times" + (f", at t = {where}"
          if resets.size else ""))  # fmt: skip


def _float_list(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers separated by commas, got {text!r}"
        ) from None
    if not values or not all(v == v and abs(v) != float("inf") for v in values):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return values


def _param_values(text: str) -> tuple[str, tuple[float, ...]]:
    name, sep, values = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=V1,V2,..., got {text!r}")
    return name.strip(), _float_list(values)


def _cmd_tune(args: argparse.Namespace) -> int:
    """``jaxslip tune``: tunes on a dataset, writes the config (and the report)."""
    from tqdm import tqdm

    from jaxslip import files, generate
    from jaxslip.tune import pipeline

    config = tuner_config(args)
    process = _join(args)
    _check_devices(args)
    from jaxslip.detect import registry

    det = registry.get(args.detector, "--detector")  # before any simulation
    if args.operating_point == "events":
        from jaxslip.tune import operating

        operating.grid_fields(det)  # a detector without operating-point fields: exit 2
    out = files.writable_file(args.out, "--out")
    _check_outputs([("--out", out), ("--report", args.report), ("--save-data", args.save_data)],
                   [args.data], robot=args.robot if args.simulate else None)  # fmt: skip
    t0 = time.perf_counter()
    source = _source(args, process)
    on_device = isinstance(source, generate.Simulation)  # simulated as the tune reads it
    sim_s = None if args.simulate is None or on_device else time.perf_counter() - t0
    what = ("tunes on every training rollout (each process loads them all); the minibatches, "
            "calibration and validation are split over")  # fmt: skip
    _say_rows(process, args.devices, what, "config")
    with tqdm(total=args.steps, unit="step", desc="tune") as bar:

        def on_step(info):
            bar.update(info["step"] - bar.n)
            post = {"loss": f"{info['loss']:.4f}", "T": f"{info['temperature']:.3g}"}
            if "best_val_f1" in info:
                post["val_F1"] = f"{info['best_val_f1']:.3f}"
            bar.set_postfix(post)

        summary = pipeline.tune_dataset(
            source, out, args.report, config, args.contact, args.contact_f_min,
            args.val_fraction, args.split_seed, grid=None if args.no_grid else "default",
            on_step=on_step,
            on_stage=lambda s: bar.set_description(s), devices=args.devices, gait=args.gait,
            detector=args.detector, operating_point=args.operating_point,
            tune_contact=args.tune_contact, allow_zero_f1=args.allow_zero_f1,
        )  # fmt: skip
    m = summary["tuned"]
    print(f"{summary['split']}")
    timing = summary["timing_s"] if sim_s is None else {"simulate": sim_s, **summary["timing_s"]}
    print("time: " + ", ".join(f"{k.replace('_', ' ')} {v:.1f} s" for k, v in timing.items())
          + (" (load: simulated and reduced on the device)" if on_device else ""))  # fmt: skip
    print(f"tuned {m['detector']}: {_format_params(m['params'])}")
    if m.get("contact"):
        print(f"contact estimate: {_format_params(m['contact'])}")
    print(summary["outcome"])
    if summary.get("operating_point"):
        print(summary["operating_point"])
    if "comparison" in summary:
        for name, r in summary["comparison"]["methods"].items():
            print(f"  {name}: F1 {r['f1'] or 0:.3f}, event recall {r['event_recall'] or 0:.3f}")
    if process[0] == 0:
        print(f"wrote {args.out}" + (f" and report in {args.report}" if args.report else ""))
    return 0


def _say_rows(process, devices, what: str, output: str) -> None:
    """Prints how a job of several processes splits the rollout axis (nothing alone)."""
    if process[1] == 1:
        return
    from jaxslip import sharding

    mesh = sharding.job_mesh(devices)
    mine = sum(d.process_index == process[0] for d in mesh.devices.flat)
    _say(process, f"{what} the job's {mesh.devices.size} devices ({mine} here: block "
         f"{process[0] + 1} of {process[1]} of each padded rollout axis); process 0 writes the "
         f"{output}")  # fmt: skip


def tuner_config(args: argparse.Namespace):
    """The ``tuner.TunerConfig`` of parsed ``jaxslip tune`` arguments (bad values: exit 2)."""
    from jaxslip.tune import tuner

    try:
        return tuner.TunerConfig(
            steps=args.steps, learning_rate=args.lr, loss=args.loss, eval_every=args.eval_every,
            patience=args.patience, batch_rollouts=args.batch_rollouts, seed=args.seed,
            window_s=args.window_s, burn_in_s=args.burn_in_s, per_leg=args.per_leg,
        )  # fmt: skip
    except ValueError as err:
        raise InputError("jaxslip tune", None, str(err)) from None


def _format_params(params: dict) -> str:
    """A config's ``params`` in one line (4 significant digits)."""

    def fmt(v):
        if v is None:
            return "none"
        if isinstance(v, list):
            return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"
        return f"{v:.4g}"

    return ", ".join(f"{k} {fmt(v)}" for k, v in params.items())


def _source(args: argparse.Namespace, process: tuple[int, int] = (0, 1)):
    """What ``--data`` / ``--simulate`` name: the dataset folder, or the rollouts simulated."""
    return args.data if args.simulate is None else _simulate_in_process(args, process)


def _simulate_in_process(args: argparse.Namespace, process: tuple[int, int] = (0, 1)):
    """``--simulate``: the rollouts in memory (``--save-data``: also on disk).

    Several processes: each simulates its chunks into ``--save-data`` (needed:
    shared storage), then every process reads the whole dataset from it.
    """
    from jaxslip import data, generate
    from jaxslip.model import scenarios

    _check_physics(args, devices=False)
    # MuJoCo Warp simulates on one device; --devices is then the tuner's alone
    sim_devices = 1 if args.physics == "warp" else getattr(args, "devices", None)
    if process[1] > 1 and args.save_data is None:
        raise InputError("--save-data", None, f"{process[1]} processes simulate into one dataset "
                         "folder on storage they all see; name it (--save-data DIR)")  # fmt: skip
    seconds = args.seconds or scenarios.DEFAULT_SECONDS[args.simulate]
    job = _sim_job(args, args.simulate, seconds, args.sim_seed, args.sim_batch)
    if args.save_data is None and process[1] == 1 and generate.Simulation.on_device(job):
        # simulated when the stage reads it, each chunk reduced on the device
        return generate.Simulation(job, _StepBar(f"simulate {job.robot.name} {job.scenario}"),
                                   sim_devices)  # fmt: skip
    _say_chunks(process, job.rollouts, job.batch, "--save-data", args.save_data)
    with _progress_bar(f"simulate {job.robot.name} {job.scenario}") as progress:
        wait_s = getattr(args, "wait_s", data.WAIT_S)
        return generate.simulate_job(job, args.save_data, progress, sim_devices, wait_s)


def _sim_job(args: argparse.Namespace, scenario: str, seconds: float, seed: int, batch: int,
             **settings):  # fmt: skip
    """The ``generate.SimJob`` of a command's simulation flags (bad values: exit 2)."""
    from jaxslip import generate, robots
    from jaxslip.model import randomize

    randomization = _randomization(args)
    robot = robots.load(args.robot)
    randomize.check_rate(randomization, robot.timestep_s)
    return generate.SimJob.make(
        scenario, args.rollouts, seconds, seed, batch=min(batch, args.rollouts),
        record=args.record, robot=robot, physics=args.physics, randomization=randomization,
        deterministic=args.deterministic, compress=args.compress, **settings,
    )  # fmt: skip


class _StepBar:
    """A ``generate.Simulation``'s ``on_progress(done, total)``: a tqdm bar of steps.

    Opened on first use (the simulation runs when a stage reads it), closed when done.
    """

    def __init__(self, desc: str):
        self.desc, self.bar = desc, None

    def __call__(self, done: int, total: int) -> None:
        from tqdm import tqdm

        if self.bar is None:
            self.bar = tqdm(unit="step", unit_scale=True, desc=self.desc, total=total)
        self.bar.update(done - self.bar.n)
        if done >= total:
            self.bar.close()


@contextlib.contextmanager
def _progress_bar(desc: str):
    """A tqdm bar of simulated steps; yields the ``on_progress(done, total)`` callback."""
    from tqdm import tqdm

    with tqdm(unit="step", unit_scale=True, desc=desc) as bar:

        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)

        yield progress


def _cmd_evaluate(args: argparse.Namespace) -> int:
    """``jaxslip evaluate``: metrics of a config on a dataset, as JSON."""
    import pathlib

    from jaxslip import files
    from jaxslip.tune import pipeline

    files.writable_file(args.json, "--json")
    _check_outputs([("--json", args.json), ("--save-data", args.save_data)], [args.data],
                   [args.config], robot=args.robot if args.simulate else None)  # fmt: skip
    source = _source(args)
    out = pipeline.evaluate_dataset(
        args.config, source, args.eps_v_mode, args.contact, args.gait,
        args.allow_robot_mismatch,
    )  # fmt: skip
    files.write_json(pathlib.Path(args.json), out)
    fa = " + ".join(f"{out[f'false_alarms_{k}_per_min'] or 0:.2f} {k}" for k in ("stance", "swing"))
    agree = out.get("contact_agreement") or {}
    contact = ", ".join(f"{100 * v:.2f} % of {k}" for k, v in agree.items() if v is not None)
    print(
        f"{source}: {out['n_rollouts']} valid rollouts ({out['n_invalid']} invalid skipped): "
        f"F1 {out['f1'] or 0:.3f}, event recall {out['event_recall'] or 0:.3f}, false alarms "
        f"per leg-minute {fa}, flags in true swing {100 * (out['swing_flag_fraction'] or 0):.1f} %"
        + (f"; contact estimate agrees in {contact}" if contact else "")
        + f"; wrote {args.json}"
    )
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    """``jaxslip sweep``: resumable grid/factor sweep -> results.csv + heatmaps."""
    from tqdm import tqdm

    from jaxslip.tune import pipeline

    grid = dict(args.param)
    thesis_flags = {"margin_m": args.margin, "eps_v_percentile": args.percentile,
                    "eps_p": args.eps_p, "lowpass_cutoff_hz": args.cutoff}  # fmt: skip
    for name, values in thesis_flags.items():
        if values is not None:
            if args.detector not in (None, "thesis"):
                raise InputError("--" + {"margin_m": "margin", "eps_v_percentile": "percentile",
                                         "eps_p": "eps-p", "lowpass_cutoff_hz": "cutoff"}[name],
                                 None, "is a thesis parameter; use --param NAME=...")  # fmt: skip
            grid[name] = values
    _check_outputs([("--out", args.out), ("--save-data", args.save_data)], [args.data],
                   [args.config], robot=args.robot if args.simulate else None)  # fmt: skip
    process = _join(args)
    _check_devices(args)
    source = _source(args, process)
    _say_rows(process, args.devices, "evaluates every grid block on rollouts split over",
              "sweep's files")  # fmt: skip
    with tqdm(unit="block", desc="sweep") as bar:

        def on_block(done, total):
            bar.total = total
            bar.update(done - bar.n)

        path = pipeline.sweep_dataset(
            source, args.out, grid, args.factors, args.eps_v_mode, args.config, args.contact,
            args.block, on_block, args.devices, args.detector, args.allow_robot_mismatch,
        )  # fmt: skip
    if process[0] == 0:
        print(f"wrote {path}")
    return 0


def _cmd_robot_check(args: argparse.Namespace) -> int:
    """``jaxslip robot check``: loads a spec, prints it, checks it; exit 1 if a check fails."""
    from jaxslip import robot_check

    ok = robot_check.check(args.spec, seconds=args.seconds, walk=not args.no_walk, out=print)
    return 0 if ok else 1


def _cmd_export(args: argparse.Namespace) -> int:
    """``jaxslip export --cpp CONFIG --out DIR``: the C++ header and driver, written atomically."""
    from jaxslip.detect import export_cpp, runtime

    out = os.path.abspath(args.out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError("--out", None, f"{args.out} is not a folder")
    if not os.path.isdir(os.path.dirname(out)):
        raise InputError("--out", None, f"folder {os.path.dirname(out)} does not exist")
    _check_outputs([("--out", os.path.join(out, name)) for name in (export_cpp.HEADER,
                   export_cpp.DRIVER)], configs=[args.cpp])  # fmt: skip
    config = runtime.load_config(args.cpp)
    robot = config.robot
    if robot is None:  # a config written before robots were recorded: HyQ's, as then
        from jaxslip import robots

        robot = robots.load(robots.DEFAULT)
        print(f"{args.cpp}: note: the config records no robot; exporting with {robot.name}'s")
    header, driver = export_cpp.export(
        config, out, robot.chain, robot.gravity_mps2, foot_radius_m=robot.foot_radius_m
    )
    print(
        f"wrote {header} and {driver} (detector {config.detector}); "
        f"build: g++ -O2 -std=c++17 {driver} -o detect_csv"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``jaxslip`` console script."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    compile_cache.enable()  # JAXSLIP_CACHE_DIR; before the first compile
    try:
        if getattr(args, "deterministic", False):  # before JAX starts its backends
            from jaxslip.model import physics

            physics.set_deterministic(args.physics)
        return int(args.func(args) or 0)
    except InputError as err:
        print(f"jaxslip {args.command}: error: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    except ModuleNotFoundError as err:
        package = (err.name or "").split(".")[0]
        if package not in OPTIONAL_PACKAGES:
            raise
        print(
            f"jaxslip {args.command}: error: this needs the Python package {package!r}, "
            f"which is not installed here: {OPTIONAL_PACKAGES[package]}",
            file=sys.stderr,
        )
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(f"jaxslip {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
