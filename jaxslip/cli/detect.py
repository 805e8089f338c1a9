"""``jaxslip detect`` and ``export``: a tuned config on a robot log, and as C++."""

import argparse
import os

from jaxslip.cli._args import add_mismatch, check_outputs, config_help
from jaxslip.errors import InputError


def register(sub) -> None:
    """Adds this family's commands to ``jaxslip``'s subparsers."""
    _parser_detect(sub)
    _parser_export(sub)


def _parser_detect(sub) -> None:
    """``jaxslip detect`` (issue 4): a config's hard detector on a robot log."""
    # detect (issue 4): hard-threshold thesis detector on a robot log.
    p = sub.add_parser(
        "detect",
        help="flag foot slips in a robot log (NPZ, CSV, ROS bag)",
        description="Runs the config's slip detector (hard thresholds; the config names the "
        "detector, SPEC §12) on a robot log and writes slip flags, contact, the detector's "
        "signals (thesis: filtered ΔV̄, ΔP) and calibrated thresholds (thesis: ε_v) to an NPZ.",
    )
    p.add_argument("--config", required=True, metavar="C.json|NAME", help=config_help())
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
    add_mismatch(p)
    p.set_defaults(func=_cmd_detect)


def _parser_export(sub) -> None:
    """``jaxslip export`` (issue 20): a config's hard detector as C++ for the control loop."""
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
        help=config_help(
            "config to export (its detector must have a C++ twin: "
            "jaxslip.detect.registry.exportable())"
        ),
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    p.set_defaults(func=_cmd_export)


def _cmd_detect(args: argparse.Namespace) -> int:
    """``jaxslip detect``: reads config and log, detects, writes OUT.npz (and the plot)."""
    import io

    import numpy as np

    from jaxslip import files, logs, schema
    from jaxslip.detect import config as detect_config
    from jaxslip.detect import plot, runtime

    files.writable_file(args.out, "--out")
    if args.plot:
        files.writable_file(args.plot, "--plot")
    check_outputs([("--out", args.out), ("--plot", args.plot)], [args.log], [args.config],
                   args.robot)  # fmt: skip
    config = detect_config.load_config(args.config)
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


def _cmd_export(args: argparse.Namespace) -> int:
    """``jaxslip export --cpp CONFIG --out DIR``: the C++ header and driver, written atomically."""
    from jaxslip.detect import config as detect_config
    from jaxslip.detect import export_cpp

    out = os.path.abspath(args.out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError("--out", None, f"{args.out} is not a folder")
    if not os.path.isdir(os.path.dirname(out)):
        raise InputError("--out", None, f"folder {os.path.dirname(out)} does not exist")
    check_outputs([("--out", os.path.join(out, name)) for name in (export_cpp.HEADER,
                   export_cpp.DRIVER)], configs=[args.cpp])  # fmt: skip
    config = detect_config.load_config(args.cpp)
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
