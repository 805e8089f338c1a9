"""Issue 29: shipped configs on held-out robot-only rollouts, old vs dynamic contact (SPEC §3, §9).

For each robot: evaluates ``jaxslip/configs/<robot>.json``'s detector on a held-out
``random`` dataset (``jaxslip simulate --scenario random --seed 2323``) per gait, with
every metric over all samples (SPEC §9), once with the quasi-static torque contact of
the configs shipped before 2026-12-23 (||F|| > the robot's F_min) and once with the
dynamic contact estimate (``model.contact.dynamic_contact``, the robot's defaults),
and prints one markdown table. ``--write-configs`` also writes the configs with the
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


def quasi_static(cfg: runtime.Config, robot) -> runtime.Config:
    """``cfg`` with the contact estimate it had before 2026-12-23: ||F|| > the robot's F_min."""
    return dataclasses.replace(cfg, contact=None, contact_f_min=float(robot.contact_f_min_n))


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
    ap.add_argument(
        "--config",
        action="append",
        default=[],
        help="ROBOT=CONFIG: also evaluate this config as it is (e.g. a re-tuned one)",
    )
    ap.add_argument("--json", help="write the numbers here")
    ap.add_argument(
        "--fused",
        action="store_true",
        help="also the --config configs with the planned stance told to the contact "
        "estimate (contact source 'fused': a log that carries stance_planned)",
    )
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
        shipped = runtime.load_config(name)
        old = quasi_static(shipped, robot)
        new = with_dynamic_contact(shipped, robot)
        paths = {}
        for label, cfg in (("quasi-static contact", old), ("dynamic contact", new)):
            paths[label] = pathlib.Path(tempfile.mkdtemp()) / f"{name}.json"
            runtime.save_config(cfg, paths[label])
        fused = set()
        for item in args.config:
            robot_name, path = item.split("=", 1)
            if robot_name == name:
                paths[f"{pathlib.Path(path).stem} as given"] = path
                if args.fused:
                    label = f"{pathlib.Path(path).stem} with stance_planned"
                    paths[label] = path
                    fused.add(label)
        for label, cfg in paths.items():
            for gait in ("crawl", "trot"):
                source = "fused" if label in fused else "estimated"
                rep = pipeline.evaluate_dataset(cfg, data_dir, contact_source=source, gait=gait)
                out[f"{name}/{label}/{gait}"] = rep
                print(row(f"{name} {label}", gait, rep), flush=True)
        if args.write_configs:
            path = pathlib.Path(configs.__file__).parent / f"{name}.json"
            runtime.save_config(new, path)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(out, indent=1, default=str))


if __name__ == "__main__":
    main()
