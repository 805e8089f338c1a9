"""``jaxslip demo``, ``simulate`` and ``merge``: making datasets."""

import argparse
import os

from jaxslip.cli._args import (
    SCENARIOS,
    add_detector,
    add_devices,
    add_physics,
    add_processes,
    add_randomize,
    add_record,
    add_robot,
    check_devices,
    check_outputs,
    check_physics,
    nonneg_float,
    positive_float,
    positive_int,
)
from jaxslip.cli._run import join_job, progress_bar, say_chunks, sim_job
from jaxslip.errors import InputError


def register(sub) -> None:
    """Adds this family's commands to ``jaxslip``'s subparsers."""
    _parser_demo(sub)
    _parser_simulate(sub)
    _parser_merge(sub)


def _parser_demo(sub) -> None:
    """``jaxslip demo`` (issue 6): the default job."""
    # demo (issue 6): the default job.
    p = sub.add_parser(
        "demo",
        help="the default job: simulate, tune, export, evaluate, report",
        description="Simulates a small randomised dataset of the robot in MJX, tunes the "
        "slip-aware state estimator (and the thesis detector, for comparison) against the "
        "slip labels, exports OUT/tuned.json, evaluates it side by side with the thesis and Focchi "
        "detectors on held-out rollouts and writes OUT/report.md with figures. Rerun to resume.",
    )
    add_detector(p, default="estimator")
    add_robot(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--train-rollouts", type=positive_int, default=16)
    p.add_argument("--test-rollouts", type=positive_int, default=8)
    p.add_argument("--seconds", type=positive_float, default=10.0, help="rollout length")
    p.add_argument("--tune-steps", type=positive_int, default=150)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_demo)


def _parser_simulate(sub) -> None:
    """``jaxslip simulate`` (issue 3): batched MJX rollouts -> dataset."""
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
    p.add_argument("--scenario", required=True, choices=SCENARIOS, help="scenario")
    add_robot(p)
    p.add_argument("--rollouts", type=positive_int, default=8, help="number of rollouts N")
    p.add_argument(
        "--seconds", type=positive_float, default=None, help="rollout length (default: scenario)"
    )
    p.add_argument("--seed", type=int, default=0, help="dataset seed")
    p.add_argument("--out", required=True, metavar="DIR", help="dataset directory")
    p.add_argument(
        "--batch",
        type=positive_int,
        default=8,
        help="rollouts per chunk, simulated at once on each device (N devices: N chunks)",
    )
    add_devices(p)
    p.add_argument("--v-slip", type=positive_float, default=0.05, help="slip threshold [m/s]")
    p.add_argument("--noise-scale", type=nonneg_float, default=1.0, help="sensor noise multiplier")
    add_record(p)
    add_physics(p)
    add_randomize(p)
    add_processes(p, wait=True)
    p.set_defaults(func=_cmd_simulate)


def _parser_merge(sub) -> None:
    """``jaxslip merge`` (issue 23): datasets of one scenario, robot and settings -> one."""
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


def _cmd_demo(args: argparse.Namespace) -> int:
    """``jaxslip demo``: the default job, with progress."""
    from tqdm import tqdm

    from jaxslip import demo

    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise InputError("--out", None, f"{args.out} exists and is not a directory")
    check_outputs([("--out", args.out)], robot=args.robot)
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


def _cmd_simulate(args: argparse.Namespace) -> int:
    """``jaxslip simulate``: runs the scenario's rollouts and writes the dataset."""
    from jaxslip import generate
    from jaxslip.model import scenarios

    seconds = args.seconds or scenarios.DEFAULT_SECONDS[args.scenario]
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise InputError("--out", None, f"{args.out} exists and is not a directory")
    check_outputs([("--out", args.out)], robot=args.robot)
    process = join_job(args)
    check_physics(args)
    check_devices(args)
    job = sim_job(args, args.scenario, seconds, args.seed, args.batch, v_slip=args.v_slip,
                   noise_scale=args.noise_scale)  # fmt: skip
    say_chunks(process, job.rollouts, job.batch, "--out", args.out)
    with progress_bar(f"simulate {job.robot.name} {job.scenario}") as progress:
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

    check_outputs([("--out", args.out)], args.inputs)
    manifest = data.merge(args.inputs, args.out)
    c = manifest["counts"]
    links = sorted({ch["link"] for ch in manifest["chunks"]})
    seeds = ", ".join(str(s["seed"]) for s in manifest["sources"])
    n = len(manifest["chunks"])
    print(f"wrote {args.out}: {c['rollouts']} rollouts ({c['valid']} valid) of seeds {seeds} in "
          f"{n} chunks, {' and '.join(links)} links to the inputs' files")  # fmt: skip
    return 0
