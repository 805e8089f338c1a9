"""The shipped configs (issue 21): a tuned estimator config at its event-level operating point.

Step 1 (``choose``): the source config's operating-point fields (θ_on, debounce D, flag gate
φ; ``jaxslip.tune.operating``) are chosen on a dataset the filter was not tuned on, with
contact estimated from the torques at the config's F_min; the config is written with the
source's provenance, the choice and the data it saw.

Step 2 (``held-out``): ``jaxslip evaluate`` outputs (pooled, crawl, trot) of the chosen config
on held-out rollouts of another seed are added to its provenance, and it is written where it
ships (``jaxslip/configs/NAME.json``).

  python experiments/ship_configs.py choose SOURCE.json DATA OUT.json [SOURCE2.json ...]
  python experiments/ship_configs.py held-out CONFIG.json DATA OUT.json ALL.json CRAWL.json TRT.json
      [--key held_out_2]

With several sources, each is chosen on DATA and the best by the same criterion (the
worst-gait event recall under the false-alarm target, ``operating.rank``) is written.
"""

import argparse
import datetime
import json
import pathlib

import numpy as np

from jaxslip import data
from jaxslip.detect import core, runtime
from jaxslip.tune import dataset, operating, pipeline


def _data_record(path, loaded):
    m = loaded.manifest
    g = loaded.factors["gait"]
    return {"path": str(path), "scenario": m.get("scenario"), "seed": m.get("seed"),
            "rollouts": m.get("rollouts"), "seconds": m.get("seconds"),
            "valid": int(len(g)), "crawl": int(np.sum(g == "crawl")),
            "trot": int(np.sum(g == "trot")), "robot": loaded.robot.ref,
            "contact_source": "estimated", "contact_f_min": loaded.contact_f_min}  # fmt: skip


def choose(sources, data_dir, out):
    results = []
    for src in sources:
        cfg = runtime.load_config(src)
        loaded = dataset.load(data_dir, core.all_inputs(cfg.det), "estimated", cfg.contact_f_min)
        runtime.check_dataset_robot(cfg, loaded.robot, str(data_dir))
        op = operating.choose(cfg.det, cfg.params, loaded.batch, loaded.factors["gait"])
        print(f"{src}: {operating.summary(op.record)}", flush=True)
        results.append((src, cfg, op, loaded))
    keys = ("event_recall", "false_alarms_per_min", "f1")
    metrics = {k: np.array([[v[k] if v[k] is not None else np.nan
                             for v in op.record["validation"].values()]
                            for _, _, op, _ in results]) for k in keys}  # fmt: skip
    best, rule, _ = operating.rank(*(metrics[k] for k in keys))
    src, cfg, op, loaded = results[best]
    print(f"best source ({rule}): {src}")
    record = dict(op.record)
    record["data"] = _data_record(data_dir, loaded)
    provenance = {
        "tool": "experiments/ship_configs.py (jaxslip.tune.operating.choose)",
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d"),
        "source_config": str(src),
        "sources_compared": [
            {"config": str(s), "chosen_values": o.record["chosen_values"], "rule": o.record["rule"],
             "validation": o.record["validation"]} for s, _, o, _ in results],
        "source_provenance": cfg.provenance,
        "operating_point": record,
        "versions": data.versions(),
        "device": data.device_info(),
    }  # fmt: skip
    robot = cfg.robot or loaded.robot  # an older source records none: the data's
    shipped = runtime.make_config(cfg.det, op.params, cfg.contact_f_min,
                                  pipeline._sanitize(provenance), robot)  # fmt: skip
    runtime.save_config(shipped, out)
    print(f"wrote {out}")


def _trimmed(prov):
    """The provenance without the source's lists of rollout indices (counts instead)."""
    prov = json.loads(json.dumps(prov))
    split = prov.get("source_provenance", {}).get("split", {})
    for k in ("train_rollouts", "val_rollouts"):
        if isinstance(split.get(k), list):
            split[k] = f"{len(split[k])} rollouts (listed in the source config)"
    return prov


def held_out(config, data_dir, out, jsons, key="held_out"):
    cfg = runtime.load_config(config)
    m = data.load_manifest(data_dir)
    keep = ("f1", "precision", "recall", "event_recall", "latency_ms_median", "latency_ms_p95",
            "false_alarms_per_min", "n_events", "n_rollouts", "base_vel_rmse_mps")  # fmt: skip
    results = {}
    for name, path in zip(("all", "crawl", "trot"), jsons, strict=True):
        ev = json.loads(pathlib.Path(path).read_text())
        results[name] = {k: ev[k] for k in keep if k in ev}
    prov = _trimmed(cfg.provenance)
    prov[key] = {
        "tool": "jaxslip evaluate --config CONFIG --data DATA [--gait crawl|trot]",
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d"),
        "data": {"path": str(data_dir), "scenario": m.get("scenario"), "seed": m.get("seed"),
                 "rollouts": m.get("rollouts"), "seconds": m.get("seconds"),
                 "counts": m.get("counts"), "robot": (m.get("robot") or {}).get("name"),
                 "simulated_on": "CPU (MJX, float32)"},
        "metrics": results,
        "device": data.device_info(),
    }  # fmt: skip
    runtime.save_config(runtime.Config(cfg.detector, cfg.params, cfg.contact_f_min,
                                       pipeline._sanitize(prov), cfg.robot), out)  # fmt: skip
    print(f"wrote {out}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("choose")
    c.add_argument("source")
    c.add_argument("data")
    c.add_argument("out")
    c.add_argument("more", nargs="*", help="further source configs")
    h = sub.add_parser("held-out")
    h.add_argument("config")
    h.add_argument("data")
    h.add_argument("out")
    h.add_argument("jsons", nargs=3, metavar="EVAL.json")
    h.add_argument("--key", default="held_out", help="provenance key (a second held-out set)")
    args = ap.parse_args()
    if args.cmd == "choose":
        choose([args.source, *args.more], args.data, args.out)
    else:
        held_out(args.config, args.data, args.out, args.jsons, args.key)


if __name__ == "__main__":
    main()
