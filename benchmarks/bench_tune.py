"""Tuning speed of the estimator against its scans' unroll factor (issue 13), one process.

Simulates ``random`` ``--rollouts`` x ``--seconds`` in memory once, then runs the
library's tune path (``pipeline.tune_dataset``: split, tune, float64 calibration and
validation, export) on it once per unroll factor in ``--unroll``
(``detect.estimator.SCAN_UNROLL`` for this backend; compiled programs cleared
between factors). Per run: wall time of the whole path, of the first step (its
compiles), the median plain step and the median validation step after the first,
and the tuned values, so the factors can be checked to tune the same thing.

    python benchmarks/bench_tune.py --rollouts 1024 --unroll 1 8 32 --out bench_tune.json \
        [--robot go1] [-- --window-s 1 --batch-rollouts 128 --steps 40]

Arguments after ``--`` are ``jaxslip tune`` settings (``--steps``, ``--window-s``, ...).
``--robot NAME|SPEC`` (default hyq): the robot simulated (the tune path reads it from
the simulated dataset's manifest, as ``jaxslip tune`` does).
"""

import argparse
import dataclasses
import json
import os
import tempfile
import time

import jax
import numpy as np

from jaxslip import cli, data, generate
from jaxslip.detect import estimator
from jaxslip.tune import pipeline, tuner


def tuner_config(extra: list[str]) -> tuner.TunerConfig:
    """``jaxslip tune``'s settings from ``extra`` (after this benchmark's defaults); every
    step runs (no early stop)."""
    defaults = ["--steps", "40", "--window-s", "1", "--batch-rollouts", "128"]
    argv = ["tune", "--data", "-", "--out", "-", *defaults, *extra]
    config = cli.tuner_config(cli._build_parser().parse_args(argv))
    return dataclasses.replace(config, patience=10**6)


def timed_tune(source, config: tuner.TunerConfig) -> dict:
    marks = []

    def on_step(info):
        marks.append((time.perf_counter(), info["step"], "val_f1" in info, info))

    out = os.path.join(tempfile.mkdtemp(prefix="bench_tune_"), "tuned.json")
    t0 = time.perf_counter()
    summary = pipeline.tune_dataset(source, out, config=config, on_step=on_step,
                                    grid=None, detector="estimator")  # fmt: skip
    wall = time.perf_counter() - t0
    times = np.diff([t0] + [m[0] for m in marks])
    evals = np.array([m[2] for m in marks])
    plain = times[1:][~evals[1:]]
    later_evals = times[1:][evals[1:]]
    return {
        "wall_s": wall,
        "first_step_s": float(times[0]),
        "steps": len(marks),
        "step_s_median": float(np.median(plain)) if plain.size else None,
        "eval_step_s_median": float(np.median(later_evals)) if later_evals.size else None,
        "after_tuning_s": wall - float(marks[-1][0] - t0),
        "tuned": summary["tuned"]["params"],
        "best_val_f1": marks[-1][3].get("best_val_f1"),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    ap.add_argument("--rollouts", type=int, default=1024)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--unroll", type=int, nargs="+", default=[1, 8, 32])
    ap.add_argument("--out", default=None)
    ap.add_argument("extra", nargs="*", help="tune settings (after --)")
    args = ap.parse_args()
    config = tuner_config(args.extra)
    backend = jax.default_backend()
    result = {"date": time.strftime("%Y-%m-%d %H:%M:%S"), "argv": vars(args),
              "versions": data.versions(), "device": data.device_info(),
              "tuner": config.__dict__ | {}, "runs": []}  # fmt: skip
    t0 = time.perf_counter()
    source = generate.simulate_scenario("random", args.rollouts, args.seconds, args.seed,
                                        batch=args.rollouts, robot=args.robot)  # fmt: skip
    result["simulate_s"] = time.perf_counter() - t0
    print(f"simulated {args.rollouts} x {args.seconds} s in {result['simulate_s']:.1f} s",
          flush=True)  # fmt: skip
    for u in args.unroll:
        estimator.SCAN_UNROLL[backend] = u
        jax.clear_caches()
        r = {"unroll": u, **timed_tune(source, config)}
        result["runs"].append(r)
        print(json.dumps({k: v for k, v in r.items() if k != "tuned"}), flush=True)
        if args.out:
            with open(args.out, "w") as f:
                json.dump(result, f, indent=2, default=str)
    print("unroll  wall_s  first_step_s  step_s  eval_step_s")
    for r in result["runs"]:
        step, ev = (r[k] or float("nan") for k in ("step_s_median", "eval_step_s_median"))
        print(f"{r['unroll']:6d} {r['wall_s']:7.1f} {r['first_step_s']:12.1f} "
              f"{step:8.4f} {ev:8.3f}")  # fmt: skip


if __name__ == "__main__":
    main()
