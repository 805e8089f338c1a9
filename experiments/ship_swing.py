"""Issue 29: writes ``jaxslip/configs/<robot>.json`` from a GPU-tuned config and its held-out run.

``benchmarks/swing_tune_device.sh`` tunes a robot's config on the GPU (the dynamic contact
estimate tuned first, then the estimator; every sample counted, SPEC §9) and evaluates it
on 256 held-out rollouts with ``experiments/swing_contact.py``; this script adds those
held-out numbers (per gait, the ones ``swing_contact.py`` prints) to the config's
provenance and ships it:

    python experiments/ship_swing.py --robot hyq --config results/swing_2026-12-23/hyq.json \\
        --held-out results/swing_2026-12-23/swing_hyq.json
"""

import argparse
import json
import pathlib

from jaxslip import configs
from jaxslip.detect import runtime

KEYS = ("f1", "event_recall", "latency_ms_median", "false_alarms_per_min",
        "false_alarms_stance_per_min", "false_alarms_swing_per_min", "short_slip_detections",
        "swing_flag_fraction", "contact_agreement", "base_vel_rmse_mps", "n_events",
        "n_rollouts", "n_invalid")  # fmt: skip


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", required=True)
    ap.add_argument("--config", required=True, help="the tuned config")
    ap.add_argument("--held-out", required=True, help="swing_contact.py --json output")
    ap.add_argument("--date", default="2026-12-23")
    ap.add_argument("--held-out-seed", type=int, default=2323)
    ap.add_argument("--held-out-rollouts", type=int, default=256)
    ap.add_argument("--held-out-seconds", type=float, default=6.0)
    args = ap.parse_args()
    cfg = runtime.load_config(args.config)
    runs = json.loads(pathlib.Path(args.held_out).read_text())
    held = {}
    for key, rep in runs.items():
        robot, label, gait = key.split("/")
        if robot == args.robot and label.endswith("as given"):
            held[gait] = {k: rep.get(k) for k in KEYS} | {"data": rep.get("data")}
    if not held:
        raise SystemExit(f"{args.held_out}: no 'as given' run of {args.robot}")
    prov = dict(cfg.provenance)
    prov["date"] = args.date
    prov["shipped_by"] = (
        "experiments/ship_swing.py (issue 29): tuned on the GPU by "
        "benchmarks/swing_tune_device.sh, held out by experiments/swing_contact.py"
    )
    prov["held_out"] = {
        "what": "random rollouts no one tuned on, robot-only inputs (contact from q, qd, tau, "
        "gravity_b); SPEC §9 over every sample; one device run (benchmarks/"
        "swing_tune_device.sh)",
        "data": {"scenario": "random", "seed": args.held_out_seed,
                 "rollouts": args.held_out_rollouts, "seconds": args.held_out_seconds},
        "per_gait": held,
    }  # fmt: skip
    out = pathlib.Path(configs.__file__).parent / f"{args.robot}.json"
    runtime.save_config(runtime.validate_config({**cfg.to_json(), "provenance": prov}, str(out)),
                        out)  # fmt: skip
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
