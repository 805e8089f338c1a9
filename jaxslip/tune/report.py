"""The tuning report: comparisons on validation rollouts, figures, tables.

``compare`` evaluates, on the validation rollouts, the tuned config, the
thesis defaults (m 0.3, p 99 % / 95 %, ε_p 0.03, ε_v calibrated on the
training rollouts, and the thesis's offline per-rollout percentile), the
Focchi baseline (one-leg median rule ε 0.4 and 0.04 where >= 3 legs stand,
multi-leg world-frame rule ε 1.0) and the best point of an exhaustive grid
search (chosen by validation F1, the same information the tuner's early
stopping uses); it times the grid search against gradient tuning.
``write_report`` writes ``report.json``, ``report.md`` and PNG figures
(loss and metric curves, precision–recall curve, per-leg table) atomically.
"""

import io
import json
import os
import pathlib
import time

import numpy as np

from jaxslip import data
from jaxslip.detect import runtime
from jaxslip.tune import evaluate, sweep, tuner
from jaxslip.tune.loss import Batch
from jaxslip.tune.params import Tunable

DEFAULT_GRID = {
    "margin_m": (0.05, 0.1, 0.2, 0.3, 0.5, 1.0),
    "eps_v_percentile": (80.0, 85.0, 90.0, 93.0, 95.0, 97.0, 99.0),
    "eps_p": (0.0, 0.002, 0.005, 0.01, 0.02, 0.03),
    "lowpass_cutoff_hz": (5.0, 10.0, 20.0, 40.0, 100.0),
}
PR_PERCENTILES = (50.0, 70.0, 80.0, 85.0, 88.0, 90.0, 92.0, 94.0, 95.0, 96.0, 97.0, 98.0,
                  99.0, 99.5, 99.9)  # fmt: skip


def _config(tunable: Tunable, eps_v, f_min: float) -> runtime.Config:
    return tuner.to_config(tunable, eps_v, f_min, {})


def grid_search(
    train: Batch, val: Batch, grid: dict, block_size: int = 16, mesh=None
) -> dict:
    """Exhaustive grid search: ε_v calibrated on ``train``, scored on ``val`` (hard F1).

    ``mesh``: rollout mesh ``val`` is split over (``sweep.grid_metrics``).

    Returns:
      dict with ``points`` (G, 4), ``val_f1`` (G,), ``best`` index, ``best_params``,
      ``seconds`` (wall time including compilation).
    """
    points = sweep.parameter_grid(**grid)
    start = time.perf_counter()
    val, masks = sweep.place_rollouts(val, None, mesh)
    f1 = []
    for first in range(0, points.shape[0], block_size):
        block = points[first : first + block_size]
        size = block.shape[0]
        if size < block_size:
            block = np.concatenate([block, np.repeat(block[-1:], block_size - size, 0)])
        m = sweep.grid_metrics(block, val, calib=train, bin_masks=masks, mesh=mesh)
        f1.append(np.asarray(m.f1)[:size, 0])
    f1 = np.concatenate(f1)
    seconds = time.perf_counter() - start
    best = sweep.best_point(points, f1)
    return {
        "points": points,
        "val_f1": f1,
        "best": best,
        "best_params": dict(zip(sweep.PARAM_NAMES, points[best].tolist(), strict=True)),
        "seconds": seconds,
        "n_points": int(points.shape[0]),
    }


def compare(
    result: tuner.TuneResult,
    config: runtime.Config,
    train: Batch,
    val: Batch,
    val_extra: dict | None,
    grid: dict | None = DEFAULT_GRID,
    mesh=None,
) -> dict:
    """All comparisons of the report on the validation rollouts (module docstring).

    Args:
      result: the tuning result.
      config: the exported config.
      train: training rollouts (calibration of ε_v for the alternatives).
      val: validation rollouts.
      val_extra: IMU / base arrays of the validation rollouts for the
        multi-leg baseline (``evaluate.baseline_flags``), or None to skip it.
      grid: grid for ``grid_search`` (None: no grid search).
      mesh: rollout mesh the grid search and the precision-recall curve
        split ``val`` over (``jaxslip.sharding``; None: unsharded).

    Returns:
      JSON-able dict: ``methods`` {name: metrics}, ``grid``, ``times_s``, ``pr_curve``.
    """
    f_min = config.contact_f_min
    methods = {"tuned": evaluate.evaluate_config(config, val)}
    for gait, p in tuner.THESIS_DEFAULTS.items():
        eps_v = tuner.calibrate_float64(p, train)
        cfg = _config(p, eps_v, f_min)
        methods[f"thesis {gait} defaults (p {float(p.eps_v_percentile):g}, calibrated)"] = (
            evaluate.evaluate_config(cfg, val)
        )
        methods[f"thesis {gait} defaults (p {float(p.eps_v_percentile):g}, per-rollout)"] = (
            evaluate.evaluate_config(cfg, val, "percentile")
        )
    for eps in (0.4, 0.04):
        flags = evaluate.baseline_flags({}, val, "one_leg", eps)
        methods[f"Focchi one-leg (eps {eps:g} m/s, >= 3 stance legs only)"] = evaluate.flag_metrics(
            flags, val
        )
    if val_extra is not None:
        flags = evaluate.baseline_flags(val_extra, val, "multi_leg", 1.0)
        methods["Focchi multi-leg (eps 1 m/s)"] = evaluate.flag_metrics(flags, val)
    out = {"methods": methods, "times_s": {"gradient_tuning": result.seconds}}
    if grid is not None:
        gs = grid_search(train, val, grid, mesh=mesh)
        best = Tunable(*(np.float32(v) for v in gs["points"][gs["best"]]))
        cfg = _config(best, tuner.calibrate_float64(best, train), f_min)
        methods["grid search best (by val F1)"] = evaluate.evaluate_config(cfg, val)
        out["grid"] = {
            "n_points": gs["n_points"],
            "values": {k: list(v) for k, v in grid.items()},
            "best_params": gs["best_params"],
            "best_val_f1": float(gs["val_f1"][gs["best"]]),
        }
        out["times_s"]["grid_search"] = gs["seconds"]
    # precision-recall curve: p swept at the tuned m, eps_p, f_c
    t = result.tunable
    pts = np.array(
        [[float(t.margin_m), p, float(t.eps_p), float(t.lowpass_cutoff_hz)] for p in PR_PERCENTILES]
    )
    m = sweep.grid_metrics(pts, val, calib=train, mesh=mesh)
    out["pr_curve"] = {
        "eps_v_percentile": list(PR_PERCENTILES),
        "precision": [evaluate._clean(x) for x in np.asarray(m.precision)[:, 0]],
        "recall": [evaluate._clean(x) for x in np.asarray(m.recall)[:, 0]],
    }
    return out


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def figures(result: tuner.TuneResult, comparison: dict) -> dict[str, bytes]:
    """PNG figures: ``curves.png`` (loss, temperature, validation metrics), ``pr_curve.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = result.history
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    axes[0].plot(h["step"], h["loss"], label="training loss")
    ax_t = axes[0].twinx()
    ax_t.semilogy(h["step"], h["temperature"], "k:", label="temperature")
    axes[0].set_xlabel("step")
    axes[0].set_ylabel("loss")
    ax_t.set_ylabel("temperature T")
    axes[0].legend(loc="upper right")
    for key in ("val_f1", "val_precision", "val_recall", "val_event_recall", "train_f1"):
        axes[1].plot(h["eval_step"], h[key], marker=".", label=key)
    axes[1].axvline(result.best_step, color="grey", ls="--", lw=0.8)
    axes[1].set_xlabel("step")
    axes[1].set_ylabel("hard detector")
    axes[1].legend(fontsize=8)
    out = {"curves.png": _png(fig)}
    plt.close(fig)
    pr = comparison["pr_curve"]
    fig, ax = plt.subplots(figsize=(4.8, 4.2))
    rec = [np.nan if x is None else x for x in pr["recall"]]
    prec = [np.nan if x is None else x for x in pr["precision"]]
    ax.plot(rec, prec, marker="o")
    for p, r_, q in zip(pr["eps_v_percentile"], rec, prec, strict=True):
        ax.annotate(f"{p:g}", (r_, q), fontsize=7)
    for name, m in comparison["methods"].items():
        if m["recall"] is not None and m["precision"] is not None:
            ax.plot(m["recall"], m["precision"], "x")
            ax.annotate(name.split(" (")[0], (m["recall"], m["precision"]), fontsize=6)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_title("validation, p swept at tuned m, ε_p, f_c")
    out["pr_curve.png"] = _png(fig)
    plt.close(fig)
    return out


def _fmt(x, digits=3) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def markdown(summary: dict) -> str:
    """The report as Markdown (comparison table, per-leg table, times)."""
    lines = ["# jaxslip tune report", ""]
    lines += [f"- data: `{summary['data']}`; {summary['split']}", ""]
    cols = ("f1", "precision", "recall", "event_recall", "latency_ms_median",
            "latency_ms_p95", "false_alarms_per_min")  # fmt: skip
    lines += ["## Validation rollouts", "", "| method | " + " | ".join(cols) + " |",
              "|---" * (len(cols) + 1) + "|"]  # fmt: skip
    for name, m in summary["comparison"]["methods"].items():
        lines.append(f"| {name} | " + " | ".join(_fmt(m[c]) for c in cols) + " |")
    lines += ["", "## Per leg (tuned, validation)", "", "| leg | " + " | ".join(cols) + " |",
              "|---" * (len(cols) + 1) + "|"]  # fmt: skip
    for leg, m in summary["comparison"]["methods"]["tuned"]["per_leg"].items():
        lines.append(f"| {leg} | " + " | ".join(_fmt(m[c]) for c in cols) + " |")
    lines += ["", "## Times", ""]
    for k, v in summary["comparison"]["times_s"].items():
        lines.append(f"- {k}: {v:.1f} s")
    if "grid" in summary["comparison"]:
        g = summary["comparison"]["grid"]
        lines.append(f"- grid: {g['n_points']} points, best {g['best_params']}")
    lines += ["", "## Tuned parameters", "", "```", json.dumps(summary["tuned"], indent=2), "```"]
    return "\n".join(lines) + "\n"


def write_report(out_dir: str | os.PathLike, summary: dict, pngs: dict[str, bytes]) -> None:
    """Writes ``report.json``, ``report.md`` and the figures into ``out_dir``, each atomically."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data.write_json(out / "report.json", summary)
    text = markdown(summary).encode()
    data.atomic_write_bytes(out / "report.md", lambda f: f.write(text))
    for name, png in pngs.items():
        data.atomic_write_bytes(out / name, lambda f, png=png: f.write(png))


def sweep_heatmaps(results: dict, values: dict) -> dict[str, bytes]:
    """Heatmaps of a sweep's F1 (``results.csv`` columns from ``sweep.read_results``).

    * ``heatmap_params.png``: for each pair of swept parameters, the best F1
      over the other parameters (rollouts: all);
    * ``heatmap_factors.png``: F1 of every grid point (columns) in every factor
      bin (rows), when factors were swept.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = {}
    swept = [k for k in sweep.PARAM_NAMES if len(values[k]) > 1]
    allrows = results["factor"] == "all"
    f1 = np.nan_to_num(results["f1"], nan=0.0)
    pairs = [(a, b) for i, a in enumerate(swept) for b in swept[i + 1 :]]
    if pairs:
        fig, axes = plt.subplots(1, len(pairs), figsize=(4.2 * len(pairs), 3.6), squeeze=False)
        for ax, (a, b) in zip(axes[0], pairs, strict=True):
            va, vb = list(values[a]), list(values[b])
            img = np.zeros((len(va), len(vb)))
            for i, x in enumerate(va):
                for j, y in enumerate(vb):
                    sel = allrows & np.isclose(results[a], x) & np.isclose(results[b], y)
                    img[i, j] = f1[sel].max() if sel.any() else np.nan
            im = ax.imshow(img, origin="lower", aspect="auto", vmin=0, vmax=max(f1.max(), 1e-3))
            ax.set_xticks(range(len(vb)), [f"{v:g}" for v in vb], fontsize=7)
            ax.set_yticks(range(len(va)), [f"{v:g}" for v in va], fontsize=7)
            ax.set_xlabel(b)
            ax.set_ylabel(a)
            fig.colorbar(im, ax=ax, label="best F1")
        out["heatmap_params.png"] = _png(fig)
        plt.close(fig)
    labels = [
        f"{f}={b}"
        for f, b in dict.fromkeys(zip(results["factor"], results["bin"], strict=True))
        if f != "all"
    ]
    if labels:
        n_points = int(np.nanmax(results["point"])) + 1
        img = np.full((len(labels), n_points), np.nan)
        for r, lab in enumerate(labels):
            f, b = lab.split("=", 1)
            sel = (results["factor"] == f) & (results["bin"] == b)
            img[r, results["point"][sel].astype(int)] = results["f1"][sel]
        fig, ax = plt.subplots(figsize=(min(2 + 0.25 * n_points, 16), 1 + 0.35 * len(labels)))
        im = ax.imshow(img, aspect="auto", vmin=0, vmax=1)
        ax.set_yticks(range(len(labels)), labels, fontsize=7)
        ax.set_xlabel("grid point")
        fig.colorbar(im, ax=ax, label="F1")
        out["heatmap_factors.png"] = _png(fig)
        plt.close(fig)
    return out
