"""How far does a tuned config hold when the robot is not the simulated one? (SPEC §14, issue 22)

Simulates held-out ``random`` rollouts of one seed, unshifted and shifted along one
sim-to-real factor at a time (``SHIFTS``: three magnitudes each, the issue's target the
largest for most), and evaluates each config on each set (SPEC §9, contact from
torques). Every set but the timing ones runs in one compiled program: every factor of
the matrix is active in all of them (``--shift`` values, nominal where not shifted), so
one MJX compile serves the whole matrix and the unshifted set is the same program.

Writes ``OUT/robustness.json`` (every cell: F1, event recall, false alarms per
stance-minute, per gait too; the drop against the config's unshifted cell; whether it
meets the issue's target: ΔF1 ≥ -0.03 and false alarms at most doubled),
``OUT/robustness.md`` (the table) and ``OUT/robustness.png`` (heat map: config × shift,
panels F1, event recall, false alarms per stance-minute). Held-out datasets are kept in
``OUT/data/<set>/`` (resumable; a rerun reuses them).

  python experiments/robustness.py --config nominal=CFG --config randomized=CFG2 \\
      [--robot hyq] [--rollouts 16] [--seconds 8] [--seed 101] [--levels all|target] \\
      [--only mass_scale,slope_deg] [--out DIR]
"""

import argparse
import pathlib
import sys
import time

import numpy as np

from jaxslip import files, generate
from jaxslip.model import randomize
from jaxslip.tune import pipeline

#: (factor, magnitudes): the last is the issue's target unless noted.
SHIFTS = (
    ("mass_scale", (1.05, 1.10, 1.15)),
    ("com_offset_m", (0.01, 0.02, 0.03)),
    ("torque_lag_s", (0.002, 0.0035, 0.005)),
    ("imu_delay_s", (0.001, 0.002, 0.003)),
    ("acc_bias_mps2", (0.05, 0.1, 0.2)),
    ("gyro_bias_radps", (0.005, 0.01, 0.02)),
    ("log_rate_hz", (500.0, 333.3333333333333, 250.0)),  # target: the first, 500 Hz
    ("slope_deg", (3.3333333, 6.6666667, 10.0)),
)
TARGET_INDEX = {"log_rate_hz": 0}  # else the last magnitude
#: The per-rollout factors every set of the matrix carries (one compiled program).
CARRIED = tuple(n for n, _ in SHIFTS if randomize.FACTORS[n].group != "timing")
METRICS = ("f1", "event_recall", "false_alarms_per_min")
F1_DROP_MAX, FA_RATIO_MAX = 0.03, 2.0


def sets(levels: str, only: tuple[str, ...]) -> list[tuple[str, str | None, float | None, bool]]:
    """(set name, factor, value, is the target magnitude), the unshifted set first."""
    out = [("unshifted", None, None, False)]
    for name, values in SHIFTS:
        if only and name not in only:
            continue
        target = TARGET_INDEX.get(name, len(values) - 1)
        for i, v in enumerate(values):
            if levels == "target" and i != target:
                continue
            out.append((f"{name}={v:.4g}", name, v, i == target))
    return out


def shift_args(factor: str | None, value: float | None) -> tuple[str, ...]:
    """``--shift`` items of one set: every carried factor nominal but ``factor``."""
    items = [f"{n}={randomize.FACTORS[n].nominal:g}" for n in CARRIED if n != factor]
    if factor is not None:
        items.append(f"{factor}={value!r}")
    return tuple(items)


def simulate_set(out: pathlib.Path, name, factor, value, args) -> pathlib.Path:
    """The held-out dataset of one set (resumed from ``out`` if already there)."""
    rand = randomize.parse(None, shift_args(factor, value))
    path = out / "data" / name
    generate.generate_dataset(
        path, "random", args.rollouts, args.seconds, args.seed, batch=args.batch,
        robot=args.robot, randomization=rand,
    )  # fmt: skip
    return path


def cell(config: str, data_dir: pathlib.Path) -> dict:
    """SPEC §9 metrics of one config on one set, pooled and per gait."""
    res = {"all": pipeline.evaluate_dataset(config, data_dir)}
    for g in ("crawl", "trot"):
        try:
            res[g] = pipeline.evaluate_dataset(config, data_dir, gait=g)
        except Exception as err:  # a tiny set may hold no rollout of a gait
            res[g] = {"error": str(err)}
    keep = ("n_rollouts", "n_invalid", "base_vel_rmse_mps", *METRICS, "latency_ms_median")
    return {g: {k: v for k, v in r.items() if k in keep or k == "error"} for g, r in res.items()}


def verdicts(table: dict) -> None:
    """Adds each cell's drop against its config's unshifted cell and the target verdict."""
    for row in table.values():
        base = row["unshifted"]["all"]
        for name, c in row.items():
            a = c["all"]
            df1 = None if a["f1"] is None or base["f1"] is None else a["f1"] - base["f1"]
            fa0, fa = base["false_alarms_per_min"], a["false_alarms_per_min"]
            ratio = None if fa is None or not fa0 else fa / fa0
            c["f1_drop"] = df1
            c["fa_ratio"] = ratio
            c["meets_target"] = (
                None
                if name == "unshifted" or df1 is None
                else bool(df1 >= -F1_DROP_MAX and (fa <= FA_RATIO_MAX * fa0 if fa0 else fa == 0))
            )


def markdown(table: dict, targets: dict) -> str:
    lines = [
        "| config | set | target | F1 | ΔF1 | event recall | FA/stance-min | FA ratio | meets |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    fmt = lambda x, f="{:.3f}": "–" if x is None else f.format(x)  # noqa: E731
    for cfg, row in table.items():
        for name, c in row.items():
            a = c["all"]
            lines.append(
                f"| {cfg} | {name} | {'✓' if targets.get(name) else ''} | {fmt(a['f1'])} | "
                f"{fmt(c['f1_drop'], '{:+.3f}')} | {fmt(a['event_recall'])} | "
                f"{fmt(a['false_alarms_per_min'], '{:.2f}')} | {fmt(c['fa_ratio'], '{:.2f}')} | "
                f"{'' if c['meets_target'] is None else ('yes' if c['meets_target'] else 'no')} |"
            )
    return "\n".join(lines) + "\n"


def heatmap(table: dict, path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    configs = list(table)
    names = list(next(iter(table.values())))
    titles = {"f1": "F1", "event_recall": "event recall",
              "false_alarms_per_min": "false alarms / stance-min"}  # fmt: skip
    size = (1.0 + 0.62 * len(names), 1.0 + 2.1 * len(METRICS))
    fig, axes = plt.subplots(len(METRICS), 1, figsize=size, squeeze=False)
    for ax, m in zip(axes[:, 0], METRICS, strict=True):
        v = np.array([[np.nan if table[c][n]["all"][m] is None else table[c][n]["all"][m]
                       for n in names] for c in configs], float)  # fmt: skip
        cmap = "viridis_r" if m == "false_alarms_per_min" else "viridis"
        im = ax.imshow(v, aspect="auto", cmap=cmap)
        for i in range(v.shape[0]):
            for j in range(v.shape[1]):
                r, g, b, _ = im.cmap(im.norm(v[i, j]))
                ink = "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w"
                ax.text(j, i, "–" if np.isnan(v[i, j]) else f"{v[i, j]:.2f}", ha="center",
                        va="center", fontsize=7, color=ink)  # fmt: skip
        ax.set_yticks(range(len(configs)), configs)
        ax.set_xticks(range(len(names)), names, rotation=45, ha="right", fontsize=7)
        ax.set_title(titles[m], fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.03)
    fig.tight_layout()
    files.atomic_write_bytes(path, lambda f: fig.savefig(f, format="png", dpi=120))
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--config", action="append", required=True, metavar="NAME=CONFIG")
    p.add_argument("--robot", default="hyq")
    p.add_argument("--rollouts", type=int, default=16)
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--seed", type=int, default=101, help="held-out seed (no config tuned on it)")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--levels", choices=("all", "target"), default="all")
    p.add_argument("--only", default="", help="comma-separated factors of SHIFTS (default all)")
    p.add_argument("--out", default="experiments/results/robustness")
    args = p.parse_args(argv)
    configs = {}
    for item in args.config:
        name, sep, path = item.partition("=")
        if not sep:
            p.error(f"--config: expected NAME=CONFIG, got {item!r}")
        configs[name] = path
    only = tuple(x for x in args.only.split(",") if x)
    unknown = [x for x in only if x not in dict(SHIFTS)]
    if unknown:
        p.error(f"--only: unknown factors {unknown}; one of {[n for n, _ in SHIFTS]}")
    out = pathlib.Path(args.out)
    table = {c: {} for c in configs}
    targets = {}
    for name, factor, value, is_target in sets(args.levels, only):
        t0 = time.perf_counter()
        path = simulate_set(out, name, factor, value, args)
        targets[name] = is_target
        for c, cfg in configs.items():
            table[c][name] = cell(cfg, path)
        a = {c: table[c][name]["all"] for c in configs}
        summary = "  ".join(
            f"{c}: F1 {r['f1'] or 0:.3f} rec {r['event_recall'] or 0:.3f} "
            f"FA {r['false_alarms_per_min'] or 0:.2f}"
            for c, r in a.items()
        )
        print(f"{name:28s} {time.perf_counter() - t0:6.1f} s  {summary}", flush=True)
    verdicts(table)
    result = {
        "configs": configs,
        "robot": args.robot,
        "seed": args.seed,
        "rollouts": args.rollouts,
        "seconds": args.seconds,
        "shifts": {n: list(v) for n, v in SHIFTS},
        "targets": targets,
        "criteria": {"f1_drop_max": F1_DROP_MAX, "fa_ratio_max": FA_RATIO_MAX},
        "table": table,
        "command": " ".join(sys.argv),
    }
    files.write_json(out / "robustness.json", result)
    text = markdown(table, targets).encode()
    files.atomic_write_bytes(out / "robustness.md", lambda f: f.write(text))
    heatmap(table, out / "robustness.png")
    print(f"wrote {out}/robustness.json, robustness.md, robustness.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
