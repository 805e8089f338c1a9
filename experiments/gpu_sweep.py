"""The large GPU run (issue 6): simulate, tune, export, evaluate, and sweep quality.

Stages, each through the public command line and timed (wall clock):

1. ``jaxslip simulate --scenario random --rollouts N --seconds S --seed 0`` (train);
2. ``jaxslip tune`` on it, exporting ``tuned.json`` (with ``--report``);
3. held-out rollouts (seed 1; in this process, so that one compiled rollout
   serves every held-out set) and the metrics of ``jaxslip evaluate`` for the
   tuned config and the thesis defaults on them;
4. quality of the tuned config over ice μ × trunk speed, per gait (heatmaps),
   on the held-out rollouts;
5. quality vs sensor noise: held-out sets (same seed) at other ``--noise-scale`` values.

Writes ``OUT/timings.json``, ``OUT/summary.json``, ``OUT/heatmap_ice_speed.png``,
``OUT/noise.png``, the tuned config and the tune report; datasets go to
``--work`` (large: 0.6 kB per rollout-step, 6 GB per 1000 rollouts of 10 s).

``--robot NAME|SPEC`` (default hyq): the robot simulated (``jaxslip simulate --robot``;
tune and evaluate read it from the datasets); the heatmap's speed bins are HyQ's,
Froude-scaled to the robot (``speed_edges``).

Usage (GPU): ``python experiments/gpu_sweep.py --train 4096 --test 1024 --out OUT --work /tmp/w``
"""

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import time

import numpy as np

METRIC_KEYS = ("f1", "event_recall", "precision", "recall")
ICE_EDGES = (0.03, 0.06, 0.09, 0.12, 0.15)
# mean trunk speed |v_xy| (``dataset.rollout_factors``) of HyQ: in crawl it is dominated
# by the sideways shifts between support triangles (0.09-0.13 m/s measured), not by
# the commanded 0.01-0.04 m/s forward speed; ``speed_edges`` scales them to a robot
SPEED_EDGES = {"crawl": (0.08, 0.095, 0.11, 0.13), "trot": (0.1, 0.2, 0.3, 0.45)}


def speed_edges(robot) -> dict:
    """``SPEED_EDGES`` for ``robot``: times its speed scale over HyQ's (the Froude ratio of
    their default trot speed ranges, ``robot.defaults.trot_speed_mps``; 1 for HyQ)."""
    from jaxslip import robots

    scale = robot.defaults.trot_speed_mps[1] / robots.load("hyq").defaults.trot_speed_mps[1]
    return {g: tuple(float(f"{e * scale:.3g}") for e in edges) for g, edges in SPEED_EDGES.items()}


def run_stage(name: str, args: list[str], timings: dict) -> None:
    t0 = time.perf_counter()
    print(f"== {name}: jaxslip {' '.join(args)}", flush=True)
    proc = subprocess.run([sys.executable, "-m", "jaxslip.cli", *args], check=False)
    timings[name] = round(time.perf_counter() - t0, 1)
    print(f"== {name}: {timings[name]} s (exit {proc.returncode})", flush=True)
    if proc.returncode != 0:
        raise SystemExit(f"stage {name} failed with exit {proc.returncode}")


def thesis_config(path: pathlib.Path, tuned_path: pathlib.Path) -> None:
    """Thesis trot defaults (m 0.3, p 95 %, ε_p 0.03) with the tuned run's contact input
    and robot."""
    from jaxslip.detect import core, runtime, thesis

    tuned = runtime.load_config(tuned_path)
    params = core.make_params(thesis.DETECTOR, **thesis.DEFAULTS["trot"])
    note = {"note": "thesis defaults; eps_v recomputed per log (percentile mode)"}
    cfg = runtime.make_config(thesis.DETECTOR, params, tuned.contact_f_min, note, tuned.robot)
    runtime.save_config(cfg, path)


def binned_quality(cfg_path: pathlib.Path, data_dir: pathlib.Path, edges=None) -> dict:
    """F1 and event recall of a config per (gait, ice μ bin, speed bin) of the rollouts."""
    from jaxslip.detect import runtime
    from jaxslip.tune import dataset, evaluate

    cfg = runtime.load_config(cfg_path)
    loaded = dataset.load(data_dir, cfg.det.inputs, "estimated", cfg.contact_f_min)
    flags = evaluate.detector_flags(cfg.det, cfg.params, loaded.batch)
    f = loaded.factors
    out = {"speed_edges": edges or SPEED_EDGES}
    for gait_name, speed_edges in (edges or SPEED_EDGES).items():
        cells = []
        for i in range(len(ICE_EDGES) - 1):
            row = []
            for j in range(len(speed_edges) - 1):
                mask = (
                    (f["gait"] == gait_name)
                    & (f["ice_mu"] >= ICE_EDGES[i])
                    & (f["ice_mu"] < ICE_EDGES[i + 1])
                    & (f["speed_mps"] >= speed_edges[j])
                    & (f["speed_mps"] < speed_edges[j + 1])
                )
                if mask.sum() == 0:
                    row.append({"n": 0})
                    continue
                m = evaluate.flag_metrics(
                    flags[mask], dataset.take(loaded.batch, np.where(mask)[0])
                )
                row.append({"n": int(mask.sum()), "f1": m["f1"], "event_recall": m["event_recall"]})
            cells.append(row)
        out[gait_name] = cells
    return out


def heatmap_png(cells: dict, path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    edges = cells.get("speed_edges", SPEED_EDGES)
    grids = {k: v for k, v in cells.items() if k != "speed_edges"}
    for ax, (gait_name, rows) in zip(axes, grids.items(), strict=True):
        img = np.array(
            [[c.get("f1") if c.get("f1") is not None else np.nan for c in r] for r in rows]
        )
        im = ax.imshow(img, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="viridis")
        se = edges[gait_name]
        ax.set_xticks(
            range(len(se) - 1), [f"{a:g}–{b:g}" for a, b in zip(se, se[1:], strict=False)]
        )
        ax.set_yticks(
            range(len(ICE_EDGES) - 1),
            [f"{a:g}–{b:g}" for a, b in zip(ICE_EDGES, ICE_EDGES[1:], strict=False)],
        )
        for i, r in enumerate(rows):
            for j, c in enumerate(r):
                if c["n"]:
                    txt = "–" if c.get("f1") is None else f"{c['f1']:.2f}"
                    ax.text(
                        j, i, f"{txt}\nn={c['n']}", ha="center", va="center", fontsize=7, color="w"
                    )
        ax.set_xlabel("mean trunk speed |v_xy| [m/s]")
        ax.set_ylabel("lowest ice μ touched")
        ax.set_title(f"{gait_name}: tuned F1 (held-out)")
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def noise_png(points: list[dict], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.4))
    x = [p["noise_scale"] for p in points]
    for key in ("f1", "event_recall", "precision", "recall"):
        ax.plot(x, [p[key] if p[key] is not None else np.nan for p in points], "o-", label=key)
    ax.set_xlabel("sensor noise scale (1 = training distribution)")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    ax.set_title("tuned config vs sensor noise (held-out)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    parser.add_argument("--train", type=int, default=4096)
    parser.add_argument("--test", type=int, default=1024)
    parser.add_argument("--noise-scales", type=float, nargs="*", default=[0.0, 3.0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--batch", type=int, default=4096, help="train simulation batch")
    parser.add_argument("--test-batch", type=int, default=1024)
    parser.add_argument("--drop-train", action="store_true", help="delete train set after tuning")
    parser.add_argument("--tune-args", default="", help="extra jaxslip tune arguments")
    parser.add_argument("--out", required=True)
    parser.add_argument("--work", required=True, help="dataset directory (large)")
    args = parser.parse_args()
    out, work = pathlib.Path(args.out), pathlib.Path(args.work)
    out.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    timings: dict = {}
    sec = f"{args.seconds:g}"
    t_start = time.perf_counter()
    run_stage(
        "simulate_train",
        ["simulate", "--robot", args.robot, "--scenario", "random",
         "--rollouts", str(args.train), "--seconds", sec,
         "--seed", "0", "--batch", str(args.batch), "--out", str(work / "train")],
        timings,
    )  # fmt: skip
    run_stage(
        "tune_export",
        ["tune", "--data", str(work / "train"), "--out", str(out / "tuned.json"),
         "--report", str(out / "tune_report"), *args.tune_args.split()],
        timings,
    )  # fmt: skip
    timings["simulate_tune_export_total"] = round(time.perf_counter() - t_start, 1)
    if args.drop_train:
        shutil.rmtree(work / "train")  # frees disk for the held-out sets
    # held-out sets in this process: one compiled rollout for every set
    from jaxslip import generate
    from jaxslip.tune import pipeline

    sets = [("test", 1.0, args.test)] + [(f"noise_{x:g}", x, args.test) for x in args.noise_scales]
    noise_points = []
    for name, scale, n in sets:
        t0 = time.perf_counter()
        generate.generate_dataset(
            work / name, "random", n, args.seconds, seed=1, batch=args.test_batch,
            noise_scale=scale, robot=args.robot,
        )  # fmt: skip
        timings[f"simulate_{name}"] = round(time.perf_counter() - t0, 1)
        t0 = time.perf_counter()
        ev = pipeline.evaluate_dataset(str(out / "tuned.json"), str(work / name))
        (out / f"evaluation_{name}.json").write_text(json.dumps(ev, indent=1))
        timings[f"evaluate_{name}"] = round(time.perf_counter() - t0, 1)
        noise_points.append({"noise_scale": scale, **{k: ev[k] for k in METRIC_KEYS}})
        print(f"== {name}: F1 {ev['f1']} event recall {ev['event_recall']}", flush=True)
        (out / "timings.json").write_text(json.dumps(timings, indent=1))
    thesis_config(out / "thesis_trot_defaults.json", out / "tuned.json")
    ev = pipeline.evaluate_dataset(
        str(out / "thesis_trot_defaults.json"), str(work / "test"), eps_v_mode="percentile"
    )
    (out / "evaluation_thesis.json").write_text(json.dumps(ev, indent=1))
    t0 = time.perf_counter()
    from jaxslip import robots

    cells = binned_quality(out / "tuned.json", work / "test", speed_edges(robots.load(args.robot)))
    (out / "heatmap_ice_speed.json").write_text(json.dumps(cells, indent=1))
    heatmap_png(cells, out / "heatmap_ice_speed.png")
    timings["heatmap"] = round(time.perf_counter() - t0, 1)
    noise_points.sort(key=lambda p: p["noise_scale"])
    (out / "noise.json").write_text(json.dumps(noise_points, indent=1))
    noise_png(noise_points, out / "noise.png")
    from jaxslip import data

    timings["versions"] = data.versions()
    timings["device"] = data.device_info()
    timings["command"] = " ".join(sys.argv)
    timings["date"] = time.strftime("%Y-%m-%d")
    (out / "timings.json").write_text(json.dumps(timings, indent=1))
    print(json.dumps({k: v for k, v in timings.items() if isinstance(v, float)}), flush=True)


if __name__ == "__main__":
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    main()
