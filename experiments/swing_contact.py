"""Issue 29: shipped configs on held-out robot-only rollouts, old vs dynamic contact (SPEC §3, §9).

For each robot: evaluates ``jaxslip/configs/<robot>.json`` on a held-out ``random``
dataset (``jaxslip simulate --scenario random --seed 2323``) per gait, with every
metric over all samples (SPEC §9), once with the quasi-static torque contact of the
configs shipped before 2026-12-23 (``contact_f_min`` only) and once with the dynamic
contact estimate (``model.contact.dynamic_contact``, the robot's defaults), and
prints one markdown table. ``--write-configs`` also writes the configs with the
dynamic contact into ``jaxslip/configs`` (the re-shipped configs).

    python experiments/swing_contact.py --data hyq=DIR --data go1=DIR [--write-configs]
"""

import argparse
import dataclasses
import json
import pathlib
import tempfile

from jaxslip import configs, robots
from jaxslip.detect import runtime
from jaxslip.model import contact
from jaxslip.tune import pipeline


def with_dynamic_contact(cfg: runtime.Config, robot) -> runtime.Config:
    """``cfg`` with the dynamic contact estimate at the robot's defaults, its robot's joints."""
    params = contact.default_contact_params(robot)
    prov = dict(cfg.provenance)
    prov["contact"] = {
        "model": "dynamic (SPEC §3: leg dynamics with q̈, armature, damping, friction; "
        "foot height; hysteresis; learnt torque bias)",
        "params": "contact.default_contact_params (chosen on HyQ and Go1 random rollouts, "
        "2026-12-23); the detector's parameters unchanged from the shipped config",
    }
    out = dataclasses.replace(cfg, contact=params, contact_f_min=float(params.f_on_n),
                              robot=robots.from_config(robot.to_config(), robot.name),
                              provenance=prov)  # fmt: skip
    return runtime.validate_config(out.to_json(), f"{robot.name} config")


def row(name, gait, rep) -> str:
    m = rep
    ca = m.get("contact_agreement") or {}
    fmt = lambda x, f="{:.3f}": "n/a" if x is None else f.format(x)  # noqa: E731
    return (f"| {name} | {gait} | {fmt(m['swing_flag_fraction'], '{:.1%}')} | "
            f"{fmt(ca.get('stance'), '{:.2%}')} | {fmt(ca.get('swing'), '{:.2%}')} | "
            f"{fmt(m['false_alarms_stance_per_min'], '{:.2f}')} | "
            f"{fmt(m['false_alarms_swing_per_min'], '{:.2f}')} | {fmt(m['event_recall'])} | "
            f"{fmt(m['f1'])} | {fmt(m['latency_ms_median'], '{:.0f}')} | "
            f"{fmt((m.get('base_vel_rmse_mps') or {}).get('all'), '{:.4f}')} |")  # fmt: skip


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", action="append", required=True, help="ROBOT=DATASET_DIR")
    ap.add_argument("--write-configs", action="store_true")
    ap.add_argument("--json", help="write the numbers here")
    args = ap.parse_args()
    print(
        "| config | gait | flags in true swing | contact stance | contact swing | "
        "FA stance /leg-min | FA swing /leg-min | event recall | F1 | latency ms | "
        "v RMSE m/s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    out = {}
    for item in args.data:
        name, data_dir = item.split("=", 1)
        robot = robots.load(name)
        old = runtime.load_config(name)
        new = with_dynamic_contact(old, robot)
        new_path = pathlib.Path(tempfile.mkdtemp()) / f"{name}.json"
        runtime.save_config(new, new_path)
        old_path = configs.resolve(name)
        for label, cfg in (("shipped (quasi-static contact)", old_path),
                           ("dynamic contact", new_path)):  # fmt: skip
            for gait in ("crawl", "trot"):
                rep = pipeline.evaluate_dataset(cfg, data_dir, gait=gait)
                out[f"{name}/{label}/{gait}"] = rep
                print(row(f"{name} {label}", gait, rep), flush=True)
        if args.write_configs:
            path = pathlib.Path(configs.__file__).parent / f"{name}.json"
            runtime.save_config(new, path)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(out, indent=1, default=str))


if __name__ == "__main__":
    main()
