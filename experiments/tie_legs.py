"""Tuned estimator with the four legs' thresholds tied (the default) or free (``--per-leg``).

Tunes the estimator on TRAIN (windows of 1 s, 32 per step, up to 100 steps, as
``jaxslip tune --detector estimator --window-s 1 --batch-rollouts 32 --steps 100``)
both ways and prints the held-out F1, event recall, false alarms and per-leg F1 on
HELD_OUT, pooled and per gait. Results (2026-12-15, CPU):
``results/cpu_estimator_grid/tuned48_*`` (TRAIN runs/train48, HELD_OUT runs/heldout64);
BENCHMARKS.md.

  python experiments/tie_legs.py TRAIN HELD_OUT [--out DIR]
"""

import argparse
import json
import pathlib

from jaxslip.schema import LEGS
from jaxslip.tune import pipeline, tuner


def _round(x):
    return None if x is None else round(x, 3)  # None: no event (e.g. a leg that never slipped)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("train")
    ap.add_argument("held_out")
    ap.add_argument("--out", default="runs", help="folder of the tuned configs (made if absent)")
    args = ap.parse_args()
    pathlib.Path(args.out).mkdir(parents=True, exist_ok=True)
    for name, per_leg in (("tied", False), ("per_leg", True)):
        cfg = tuner.TunerConfig(steps=100, batch_rollouts=32, window_s=1.0, eval_every=10,
                                patience=6, per_leg=per_leg)  # fmt: skip
        out = pathlib.Path(args.out) / f"tuned_{name}.json"
        pipeline.tune_dataset(args.train, str(out), config=cfg, detector="estimator")
        print(name, json.loads(out.read_text())["params"], flush=True)
        for g in (None, "crawl", "trot"):
            m = pipeline.evaluate_dataset(str(out), args.held_out, gait=g)
            row = {k: _round(m[k]) for k in ("f1", "event_recall", "false_alarms_per_min")}
            legs = [_round(m["per_leg"][leg]["f1"]) for leg in LEGS]
            print(name, g or "all", row, "per-leg F1", legs, flush=True)


if __name__ == "__main__":
    main()
