"""``jaxslip tune``, ``evaluate`` and ``sweep``: a detector against the slip labels."""

import argparse
import time

from jaxslip.cli._args import (
    add_detector,
    add_devices,
    add_mismatch,
    add_processes,
    add_source,
    check_devices,
    check_outputs,
    config_help,
    float_list,
    fraction,
    nonneg_float,
    param_values,
    positive_float,
    positive_int,
)
from jaxslip.cli._run import data_source, format_params, join_job, say_rows
from jaxslip.errors import InputError


def register(sub) -> None:
    """Adds this family's commands to ``jaxslip``'s subparsers."""
    _parser_tune(sub)
    _parser_evaluate(sub)
    _parser_sweep(sub)


def _parser_tune(sub) -> None:
    """``jaxslip tune`` (issue 5): optax tuning of the soft detector -> config."""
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
    add_detector(p)
    add_source(p, rollouts=4096)
    p.add_argument("--out", required=True, metavar="TUNED.json", help="config to write")
    p.add_argument("--report", metavar="DIR", help="also write report (figures, comparisons)")
    p.add_argument("--steps", type=positive_int, default=200, help="maximum optimiser steps")
    p.add_argument("--lr", type=positive_float, default=0.05, help="Adam learning rate")
    p.add_argument("--loss", choices=("soft_f1", "weighted_ce"), default="soft_f1")
    p.add_argument("--batch-rollouts", type=positive_int, default=8, help="rollouts per step")
    p.add_argument(
        "--window-s",
        type=positive_float,
        default=None,
        help="train on windows of this length [s], warm-started from the hard detector "
        "(default: whole rollouts); --batch-rollouts then counts windows",
    )
    p.add_argument("--burn-in-s", type=nonneg_float, default=0.2, help="window burn-in [s]")
    p.add_argument(
        "--per-leg",
        action="store_true",
        help="tune per-leg fields (estimator: threshold_mps) leg by leg "
        "(default: the four legs move together)",
    )
    p.add_argument("--eval-every", type=positive_int, default=10, help="steps between checks")
    p.add_argument("--patience", type=positive_int, default=6, help="checks without gain")
    p.add_argument("--seed", type=int, default=0, help="tuner seed (minibatches)")
    p.add_argument("--split-seed", type=int, default=0, help="train/validation split seed")
    p.add_argument("--val-fraction", type=fraction, default=0.25, help="validation share")
    p.add_argument(
        "--contact",
        choices=("estimated", "true", "planned", "fused"),
        default="estimated",
        help="detector contact input (default: estimated from torques, SPEC §3; fused: that "
        "estimate told the gait's planned stance, as from a controller that publishes it)",
    )
    p.add_argument(
        "--contact-f-min",
        type=positive_float,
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
    add_devices(p)
    add_processes(p, wait=True)
    p.set_defaults(func=_cmd_tune)


def _parser_evaluate(sub) -> None:
    """``jaxslip evaluate`` (issue 5): SPEC §9 metrics of a config on a dataset."""
    # evaluate (issue 5): SPEC §9 metrics of a config on a dataset.
    p = sub.add_parser(
        "evaluate",
        help="metrics of a detector config on a dataset",
        description="Runs the hard detector of a config on a dataset's valid rollouts and "
        "writes SPEC §9 metrics (pooled and per leg) as JSON.",
    )
    p.add_argument("--config", required=True, metavar="C.json|NAME", help=config_help())
    add_source(p, rollouts=256)
    p.add_argument("--json", required=True, metavar="OUT.json", help="metrics to write")
    p.add_argument("--eps-v-mode", choices=("config", "percentile"), default="config")
    p.add_argument("--contact", choices=("estimated", "true", "planned", "fused"),
                   default="estimated")  # fmt: skip
    p.add_argument("--gait", choices=("crawl", "trot"), help="only this gait's rollouts")
    add_mismatch(p)
    p.set_defaults(func=_cmd_evaluate)


def _parser_sweep(sub) -> None:
    """``jaxslip sweep`` (issue 5): the hard detector over a grid and scenario factors."""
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
    add_detector(p, default=None)
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=V1,V2",
        type=param_values,
        help="values of one scalar parameter of the detector (repeat for several)",
    )
    add_source(p, rollouts=256)
    p.add_argument("--out", required=True, metavar="DIR", help="sweep directory")
    p.add_argument("--config", metavar="C.json|NAME",
                   help=config_help("fixed parameters (default: thesis)"))  # fmt: skip
    p.add_argument("--margin", type=float_list, help="thesis: m values, e.g. 0.1,0.3,1")
    p.add_argument("--percentile", type=float_list, help="thesis: p values")
    p.add_argument("--eps-p", type=float_list, help="thesis: ε_p values [m]")
    p.add_argument("--cutoff", type=float_list, help="thesis: cut-off values [Hz]")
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
    p.add_argument("--block", type=positive_int, default=8, help="grid points per vmap block")
    add_devices(p)
    add_processes(p)
    add_mismatch(p)
    p.set_defaults(func=_cmd_sweep)


def _cmd_tune(args: argparse.Namespace) -> int:
    """``jaxslip tune``: tunes on a dataset, writes the config (and the report)."""
    from tqdm import tqdm

    from jaxslip import files
    from jaxslip.detect import registry
    from jaxslip.on_device import Simulation
    from jaxslip.tune import pipeline
    from jaxslip.tune.job import TuneJob

    config = tuner_config(args)
    process = join_job(args)
    check_devices(args)
    job = TuneJob.make(  # before any simulation: a bad detector or operating point exits 2
        registry.get(args.detector, "--detector"), config, args.contact, args.contact_f_min,
        args.val_fraction, args.split_seed, grid=None if args.no_grid else "default",
        gait=args.gait, operating_point=args.operating_point, tune_contact=args.tune_contact,
        allow_zero_f1=args.allow_zero_f1,
    )  # fmt: skip
    out = files.writable_file(args.out, "--out")
    check_outputs([("--out", out), ("--report", args.report), ("--save-data", args.save_data)],
                   [args.data], robot=args.robot if args.simulate else None)  # fmt: skip
    t0 = time.perf_counter()
    source = data_source(args, process)
    on_device = isinstance(source, Simulation)  # simulated as the tune reads it
    sim_s = None if args.simulate is None or on_device else time.perf_counter() - t0
    what = ("tunes on every training rollout (each process loads them all); the minibatches, "
            "calibration and validation are split over")  # fmt: skip
    say_rows(process, args.devices, what, "config")
    with tqdm(total=args.steps, unit="step", desc="tune") as bar:

        def on_step(info):
            bar.update(info["step"] - bar.n)
            post = {"loss": f"{info['loss']:.4f}", "T": f"{info['temperature']:.3g}"}
            if "best_val_f1" in info:
                post["val_F1"] = f"{info['best_val_f1']:.3f}"
            bar.set_postfix(post)

        summary = pipeline.tune_dataset(
            source, out, args.report, job=job, on_step=on_step,
            on_stage=lambda s: bar.set_description(s), devices=args.devices,
        )  # fmt: skip
    m = summary["tuned"]
    print(f"{summary['split']}")
    timing = summary["timing_s"] if sim_s is None else {"simulate": sim_s, **summary["timing_s"]}
    print("time: " + ", ".join(f"{k.replace('_', ' ')} {v:.1f} s" for k, v in timing.items())
          + (" (load: simulated and reduced on the device)" if on_device else ""))  # fmt: skip
    print(f"tuned {m['detector']}: {format_params(m['params'])}")
    if m.get("contact"):
        print(f"contact estimate: {format_params(m['contact'])}")
    print(summary["outcome"])
    if summary.get("operating_point"):
        print(summary["operating_point"])
    if "comparison" in summary:
        for name, r in summary["comparison"]["methods"].items():
            print(f"  {name}: F1 {r['f1'] or 0:.3f}, event recall {r['event_recall'] or 0:.3f}")
    if process[0] == 0:
        print(f"wrote {args.out}" + (f" and report in {args.report}" if args.report else ""))
    return 0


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


def _cmd_evaluate(args: argparse.Namespace) -> int:
    """``jaxslip evaluate``: metrics of a config on a dataset, as JSON."""
    import pathlib

    from jaxslip import files
    from jaxslip.tune import pipeline

    files.writable_file(args.json, "--json")
    check_outputs([("--json", args.json), ("--save-data", args.save_data)], [args.data],
                   [args.config], robot=args.robot if args.simulate else None)  # fmt: skip
    source = data_source(args)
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
    check_outputs([("--out", args.out), ("--save-data", args.save_data)], [args.data],
                   [args.config], robot=args.robot if args.simulate else None)  # fmt: skip
    process = join_job(args)
    check_devices(args)
    source = data_source(args, process)
    say_rows(process, args.devices, "evaluates every grid block on rollouts split over",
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
