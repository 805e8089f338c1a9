"""The large GPU run of issues 12 and 13: simulate, tune the estimator and the thesis detector,
compare every detector on held-out rollouts. One process, so compiled functions are shared.

Stages (wall clock of each in ``timings.json``):

1. ``random`` train rollouts (seed 0) simulated in memory (``generate.simulate_scenario``;
   nothing written to disk);
2. the estimator detector tuned on them (``pipeline.tune_dataset``: soft-F1, Adam,
   windowed training with warm-started filters), exported to ``OUT/tuned_estimator.json``;
   stages 1-2 are the "simulate, tune and export" time of issue 13;
3. the thesis detector tuned on the same rollouts (``OUT/tuned_thesis.json``);
4. held-out ``random`` rollouts (seed 1) simulated in memory;
5. on them, side by side (``OUT/comparison.json``, per gait too): thesis defaults
   (offline percentile), thesis tuned, Focchi one-leg and multi-leg, the estimator untuned
   (χ² gate 7.82) and tuned, and each debounce D of the tuned estimator chosen on the
   *validation* rollouts of the tuning split (F1 at ≤ 1 false alarm per stance-minute);
   base-velocity horizontal RMSE of the estimator and of plain leg odometry.

Usage (GPU): ``python experiments/gpu_estimator.py --train 4096 --test 1024 --out OUT``;
``--quick`` runs a tiny version on the CPU (checks the script). ``--robot NAME|SPEC``
(default hyq): the robot simulated; every config records it (and its contact F_min, the
tuned config's, is the robot's default).
"""

import argparse
import json
import os
import pathlib
import sys
import time

import numpy as np

METRICS = ("f1", "precision", "recall", "event_recall", "latency_ms_median",
           "latency_ms_p95", "false_alarms_per_min")  # fmt: skip
DURATIONS_S = (0.0, 0.004, 0.008, 0.012)


def walking_quality(ds, skip_s: float = 2.0) -> dict:
    """Trunk attitude and speed per gait on the held-out rollouts (after the 2 s start).

    |roll|, |pitch| 99th percentiles [deg] of the deviation from each rollout's mean,
    roll-rate std [rad/s] (from the true attitude), crawl horizontal trunk speed 99th
    percentile [m/s], and the share of rollouts that stayed up. These rollouts have ice.
    """
    from jaxslip import rotations

    a = ds.arrays
    valid = np.asarray(a["valid"], bool)
    t = np.asarray(a["t"], np.float64)
    dt = float(t[1] - t[0])
    skip = int(round(skip_s / dt))
    out = {}
    for g in ("crawl", "trot"):
        sel = np.asarray(a["gait"]).astype(str) == g
        if not sel.any():
            continue
        q = np.asarray(a["base_quat_w"][sel & valid][:, skip:], np.float64)
        r = rotations.quat_to_mat(q)
        roll = np.arctan2(r[..., 2, 1], r[..., 2, 2])
        pitch = np.arcsin(np.clip(-r[..., 2, 0], -1, 1))
        dev = lambda x: np.abs(x - x.mean(axis=1, keepdims=True))  # noqa: E731
        rate = np.diff(roll, axis=1) / dt
        speed = np.linalg.norm(np.asarray(a["base_vel_w"][sel & valid][:, skip:, :2]), axis=-1)
        out[g] = {
            "rollouts": int(sel.sum()), "valid": int((sel & valid).sum()),
            "roll_p99_deg": float(np.degrees(np.percentile(dev(roll), 99))),
            "pitch_p99_deg": float(np.degrees(np.percentile(dev(pitch), 99))),
            "roll_rate_std_rps": float(rate.std()),
            "speed_p99_mps": float(np.percentile(speed, 99)),
        }  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    ap.add_argument("--train", type=int, default=4096)
    ap.add_argument("--test", type=int, default=1024)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--batch", type=int, default=4096, help="rollouts simulated at once")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--windows", type=int, default=128, help="estimator: windows per step")
    ap.add_argument("--window-s", type=float, default=1.0)
    ap.add_argument("--thesis-steps", type=int, default=200)
    ap.add_argument("--out", required=True)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    if args.quick:
        args.train, args.test, args.seconds, args.batch = 8, 4, 3.0, 4
        args.steps = args.thesis_steps = 6
        args.windows = 4
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from jaxslip import data, files, generate
    from jaxslip.detect import core, estimator, focchi, registry, runtime, thesis
    from jaxslip.tune import dataset, evaluate, pipeline, sweep, tuner

    timings: dict = {}

    def stage(name, fn):
        print(f"== {name}", flush=True)
        t0 = time.perf_counter()
        value = fn()
        timings[name] = round(time.perf_counter() - t0, 1)
        print(f"== {name}: {timings[name]} s", flush=True)
        (out / "timings.json").write_text(json.dumps(timings, indent=1))
        return value

    t_start = time.perf_counter()
    train = stage("simulate_train", lambda: generate.simulate_scenario(
        "random", args.train, args.seconds, 0, batch=min(args.batch, args.train),
        robot=args.robot))  # fmt: skip
    est_cfg = tuner.TunerConfig(steps=args.steps, batch_rollouts=args.windows,
                                window_s=args.window_s, eval_every=10, patience=8)  # fmt: skip
    est_summary = stage(
        "tune_estimator",
        lambda: pipeline.tune_dataset(
            train, str(out / "tuned_estimator.json"), config=est_cfg, detector="estimator"
        ),
    )
    timings["simulate_tune_export_estimator"] = round(time.perf_counter() - t_start, 1)
    th_cfg = tuner.TunerConfig(steps=args.thesis_steps, batch_rollouts=8)
    stage(
        "tune_thesis",
        lambda: pipeline.tune_dataset(
            train, str(out / "tuned_thesis.json"), config=th_cfg, detector="thesis"
        ),
    )
    tuned = runtime.load_config(out / "tuned_estimator.json")
    tuned_thesis = runtime.load_config(out / "tuned_thesis.json")

    # the debounce D, chosen on the tuning split's validation rollouts
    det = estimator.DETECTOR
    loaded = dataset.load(train, det.inputs)
    _, va = dataset.split_rollouts(dataset.n_rollouts(loaded.batch), 0.25, 0)
    val = dataset.take(loaded.batch, va)
    grid = sweep.parameter_grid(det, tuned.params, min_duration_s=DURATIONS_S)
    m = sweep.grid_metrics(grid, grid.points, val, eps_v_mode="config")
    choice = []
    for i, d in enumerate(DURATIONS_S):
        row = {"min_duration_s": d, "f1": float(m.f1[i, 0]),
               "false_alarms_per_min": float(m.false_alarms_per_min[i, 0]),
               "event_recall": float(m.event_recall[i, 0])}  # fmt: skip
        choice.append(row)
    ok = [r for r in choice if r["false_alarms_per_min"] <= 1.0] or choice
    best_d = max(ok, key=lambda r: r["f1"])["min_duration_s"]
    debounced = runtime.make_config(det, tuned.params._replace(min_duration_s=np.float64(best_d)),
                                    tuned.contact_f_min, tuned.provenance,
                                    robot=tuned.robot)  # fmt: skip
    runtime.save_config(debounced, out / "tuned_estimator_debounced.json")
    loaded = val = train = None  # frees host memory for the held-out rollouts

    test = stage("simulate_test", lambda: generate.simulate_scenario(
        "random", args.test, args.seconds, 1, batch=min(args.batch, args.test),
        robot=args.robot))  # fmt: skip
    f_min = tuned.contact_f_min

    def cfg(det, values):
        return runtime.make_config(det, core.make_params(det, **values), f_min,
                                   robot=tuned.robot)  # fmt: skip

    methods = {
        "thesis defaults (trot, p 95, per-rollout)": (cfg(thesis.DETECTOR, thesis.DEFAULTS["trot"]),
                                                      "percentile"),
        "thesis defaults (crawl, p 99, per-rollout)": (
            cfg(thesis.DETECTOR, thesis.DEFAULTS["crawl"]), "percentile"),
        "thesis tuned": (tuned_thesis, "config"),
        "Focchi one-leg (eps 0.04 m/s)": (cfg(focchi.ONE_LEG, {"eps": 0.04}), "config"),
        "Focchi multi-leg (eps 1 m/s)": (cfg(focchi.MULTI_LEG, {"eps": 1.0}), "config"),
        "estimator untuned (chi2 gate 7.82)": (cfg(det, estimator.UNTUNED), "config"),
        "estimator tuned": (tuned, "config"),
        f"estimator tuned, debounce {best_d * 1e3:g} ms (chosen on validation)": (debounced,
                                                                                 "config"),
    }  # fmt: skip

    def compare():
        inputs = tuple(dict.fromkeys(k for c, _ in methods.values() for k in c.det.inputs))
        held = dataset.load(test, (*inputs, "imu_gyro_b"), "estimated", f_min,
                            evaluate.TRUTH_KEYS)  # fmt: skip
        gaits = {g: held.factors["gait"] == g for g in ("crawl", "trot")}
        res = {
            "n_rollouts": dataset.n_rollouts(held.batch),
            "n_invalid": held.n_invalid,
            "n_per_gait": {g: int(v.sum()) for g, v in gaits.items()},
            "methods": {},
        }
        for name, (c, mode) in methods.items():
            calibration = "log" if mode == "percentile" else "config"
            flags = evaluate.detector_flags(c.det, c.params, held.batch, calibration)
            row = {k: v for k, v in evaluate.flag_metrics(flags, held.batch).items()}
            row["per_gait"] = {}
            for g, sel in gaits.items():
                if sel.any():
                    mg = evaluate.flag_metrics(
                        flags[sel], dataset.take(held.batch, np.where(sel)[0])
                    )
                    row["per_gait"][g] = {k: mg[k] for k in METRICS}
            if evaluate.estimates_base_velocity(c.det):
                row |= evaluate.base_velocity_errors(c.det, c.params, held.batch, held.extra,
                                                     held.factors["ice_fraction"] > 0)  # fmt: skip
            res["methods"][name] = row
            print(
                name,
                {k: row[k] for k in ("f1", "event_recall", "false_alarms_per_min")},
                {g: round(v["f1"] or 0, 3) for g, v in row["per_gait"].items()},
                flush=True,
            )
        return res

    res = stage("compare_heldout", compare)
    res["walking_heldout"] = walking_quality(test)
    res["debounce_choice_on_validation"] = choice
    res["tuned_estimator"] = json.loads((out / "tuned_estimator.json").read_text())["params"]
    res["tuned_thesis"] = json.loads((out / "tuned_thesis.json").read_text())["params"]
    res["tune_history_estimator"] = {k: est_summary["history"][k] for k in ("eval_step", "val_f1")}
    res["robot"] = tuned.robot.ref if tuned.robot is not None else args.robot
    res["versions"] = data.versions()
    res["device"] = data.device_info()
    res["date"] = time.strftime("%Y-%m-%d")
    res["command"] = " ".join(sys.argv)
    res["timings_s"] = timings
    files.write_json(out / "comparison.json", pipeline._sanitize(res))
    del registry
    print(json.dumps(timings), flush=True)


if __name__ == "__main__":
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    main()
