"""The tuning report: comparisons on validation rollouts, figures, tables.

``compare`` evaluates, on the validation rollouts, the tuned config and the
reference methods of ``REFERENCES`` — the thesis defaults (m 0.3, p 99 % /
95 %, ε_p 0.03, ε_v calibrated on the training rollouts, and the thesis's
offline per-rollout percentile), the Focchi baseline (one-leg median rule ε
0.4 and 0.04 where >= 3 legs stand, multi-leg world-frame rule ε 1.0) — and
the best point of an exhaustive grid search over the tuned detector's
``grid`` (chosen by validation F1, the same information the tuner's early
stopping uses); it times the grid search against gradient tuning. Every
method runs through the detector protocol, as the runtime runs it.
``write_report`` writes ``report.json``, ``report.md`` and PNG figures
(loss and metric curves, precision–recall curve, per-leg table) atomically.
"""

import io
import json
import os
import pathlib
import time

import numpy as np

from jaxslip import files
from jaxslip.detect import config as detect_config
from jaxslip.detect import core, estimator, registry, thesis
from jaxslip.tune import evaluate, sweep, tuner
from jaxslip.tune.dataset import Batch

# (name, detector, parameters, calibration: "pooled" on the training rollouts,
# "log" per rollout, or "config" as given)
REFERENCES = (
    ("thesis crawl defaults (p 99, calibrated)", "thesis", thesis.DEFAULTS["crawl"], "pooled"),
    ("thesis crawl defaults (p 99, per-rollout)", "thesis", thesis.DEFAULTS["crawl"], "log"),
    ("thesis trot defaults (p 95, calibrated)", "thesis", thesis.DEFAULTS["trot"], "pooled"),
    ("thesis trot defaults (p 95, per-rollout)", "thesis", thesis.DEFAULTS["trot"], "log"),
    ("Focchi one-leg (eps 0.4 m/s, >= 3 stance legs only)", "focchi_one_leg", {"eps": 0.4},
     "config"),
    ("Focchi one-leg (eps 0.04 m/s, >= 3 stance legs only)", "focchi_one_leg", {"eps": 0.04},
     "config"),
    ("Focchi multi-leg (eps 1 m/s)", "focchi_multi_leg", {"eps": 1.0}, "config"),
    ("estimator untuned (chi2 gate 7.82)", "estimator", estimator.UNTUNED, "config"),
)  # fmt: skip


def reference_inputs() -> tuple[str, ...]:
    """Every log input the reference methods read (load these for a full report)."""
    keys = []
    for _, name, _, _ in REFERENCES:
        keys += [k for k in registry.get(name).inputs if k not in keys]
    return tuple(keys)


def grid_search(
    det: core.Detector, base, train: Batch, val: Batch, grid: dict, block_size: int = 16,
    mesh=None,
) -> dict:  # fmt: skip
    """Exhaustive grid search: calibrated on ``train``, scored on ``val`` (hard F1).

    ``mesh``: rollout mesh ``val`` is split over (``sweep.grid_metrics``).

    Returns:
      dict with ``points`` (G, F), ``names``, ``val_f1`` (G,), ``best`` index,
      ``best_params``, ``seconds`` (wall time including compilation).
    """
    g = sweep.parameter_grid(det, base, **grid)
    start = time.perf_counter()
    val, masks = sweep.place_rollouts(val, None, mesh)
    f1 = []
    for first in range(0, g.points.shape[0], block_size):
        block = g.points[first : first + block_size]
        size = block.shape[0]
        if size < block_size:
            block = np.concatenate([block, np.repeat(block[-1:], block_size - size, 0)])
        m = sweep.grid_metrics(g, block, val, calib=train, bin_masks=masks, mesh=mesh)
        f1.append(np.asarray(m.f1)[:size, 0])
    f1 = np.concatenate(f1)
    seconds = time.perf_counter() - start
    best = sweep.best_point(g.points, f1)
    return {
        "points": g.points,
        "names": g.names,
        "val_f1": f1,
        "best": best,
        "best_params": dict(zip(g.names, g.points[best].tolist(), strict=True)),
        "seconds": seconds,
        "n_points": int(g.points.shape[0]),
    }


def _pooled_config(det: core.Detector, params, train: Batch, f_min: float,
                   robot=None) -> detect_config.Config:  # fmt: skip
    """The config of ``params`` with calibrated fields from ``train`` (float64), as exported."""
    return tuner.to_config(det, tuner.calibrate_float64(det, params, train), f_min, {}, robot)


def compare(
    result: tuner.TuneResult,
    config: detect_config.Config,
    train: Batch,
    val: Batch,
    grid: dict | None = None,
    mesh=None,
) -> dict:
    """All comparisons of the report on the validation rollouts (module docstring).

    Args:
      result: the tuning result.
      config: the exported config.
      train: training rollouts (calibration of the alternatives).
      val: validation rollouts; a reference method whose inputs they lack is skipped.
      grid: values per field for ``grid_search`` (None: no grid search).
      mesh: rollout mesh the grid search and the precision-recall curve
        split ``val`` over (``jaxslip.sharding``; None: unsharded).

    Returns:
      JSON-able dict: ``methods`` {name: metrics}, ``grid``, ``times_s``, ``pr_curve``.
    """
    det = config.det
    f_min = config.contact_model
    methods = {"tuned": evaluate.evaluate_config(config, val)}
    for name, det_name, values, calibration in REFERENCES:
        ref = registry.get(det_name)
        if any(k not in val.log for k in ref.inputs):
            continue
        params = core.make_params(ref, **values)
        flags = evaluate.detector_flags(ref, params, val, calibration, calib=train)
        methods[name] = evaluate.flag_metrics(flags, val)
    out = {"methods": methods, "times_s": {"gradient_tuning": result.seconds}}
    if grid:
        gs = grid_search(det, result.params, train, val, grid, mesh=mesh)
        g = sweep.parameter_grid(det, result.params, **grid)
        best = sweep.point_params(g, g.points[gs["best"]])
        cfg = _pooled_config(det, best, train, f_min, config.robot)
        methods["grid search best (by val F1)"] = evaluate.evaluate_config(cfg, val)
        out["grid"] = {
            "n_points": gs["n_points"],
            "values": {k: list(v) for k, v in grid.items()},
            "best_params": gs["best_params"],
            "best_val_f1": float(gs["val_f1"][gs["best"]]),
        }
        out["times_s"]["grid_search"] = gs["seconds"]
    if det.curve is not None:  # precision-recall curve along the detector's main threshold
        name, values = det.curve
        g = sweep.parameter_grid(det, result.params, **{name: values})
        m = sweep.grid_metrics(g, g.points, val, calib=train, mesh=mesh)
        out["pr_curve"] = {
            "field": name,
            "values": list(values),
            "precision": [evaluate._clean(x) for x in np.asarray(m.precision)[:, 0]],
            "recall": [evaluate._clean(x) for x in np.asarray(m.recall)[:, 0]],
        }
    return out


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def curves_figure(history: dict, best_step: int):
    """The ``curves.png`` figure: training loss and temperature (left), validation (right).

    Constrained layout gives the left panel's twin temperature axis (its label and
    log ticks) its own room; with a fixed layout they were drawn over the right
    panel's "hard detector" axis.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = history
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), layout="constrained")
    line = axes[0].plot(h["step"], h["loss"], label="training loss")
    ax_t = axes[0].twinx()
    line += ax_t.semilogy(h["step"], h["temperature"], "k:", label="temperature")
    axes[0].set_xlabel("step")
    axes[0].set_ylabel("loss")
    ax_t.set_ylabel("temperature T")
    axes[0].legend(line, [x.get_label() for x in line], loc="upper right")
    for key in ("val_f1", "val_precision", "val_recall", "val_event_recall", "train_f1"):
        axes[1].plot(h["eval_step"], h[key], marker=".", label=key)
    axes[1].axvline(best_step, color="grey", ls="--", lw=0.8)
    axes[1].set_xlabel("step")
    axes[1].set_ylabel("hard detector")
    axes[1].legend(fontsize=8)
    return fig


def figures(result: tuner.TuneResult, comparison: dict) -> dict[str, bytes]:
    """PNG figures: ``curves.png`` (loss, temperature, validation metrics), ``pr_curve.png``."""
    import matplotlib.pyplot as plt

    fig = curves_figure(result.history, result.best_step)
    out = {"curves.png": _png(fig)}
    plt.close(fig)
    pr = comparison.get("pr_curve", {"field": None, "values": [], "precision": [], "recall": []})
    fig, ax = plt.subplots(figsize=(4.8, 4.2))
    rec = [np.nan if x is None else x for x in pr["recall"]]
    prec = [np.nan if x is None else x for x in pr["precision"]]
    ax.plot(rec, prec, marker="o")
    for p, r_, q in zip(pr["values"], rec, prec, strict=True):
        ax.annotate(f"{p:g}", (r_, q), fontsize=7)
    for name, m in comparison["methods"].items():
        if m["recall"] is not None and m["precision"] is not None:
            ax.plot(m["recall"], m["precision"], "x")
            ax.annotate(name.split(" (")[0], (m["recall"], m["precision"]), fontsize=6)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_title(f"validation, {pr['field']} swept at the tuned parameters", fontsize=9)
    out["pr_curve.png"] = _png(fig)
    plt.close(fig)
    return out


def _fmt(x, digits=3) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def markdown(summary: dict) -> str:
    """The report as Markdown (comparison table, per-leg table, times)."""
    lines = ["# jaxslip tune report", ""]
    lines += [f"- data: `{summary['data']}`; {summary['split']}"]
    if "outcome" in summary:
        lines.append(f"- {summary['outcome']}")
    lines.append("")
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
    files.write_json(out / "report.json", summary)
    text = markdown(summary).encode()
    files.atomic_write_bytes(out / "report.md", lambda f: f.write(text))
    for name, png in pngs.items():
        files.atomic_write_bytes(out / name, lambda f, png=png: f.write(png))


def sweep_heatmaps(results: dict, values: dict) -> dict[str, bytes]:
    """Heatmaps of a sweep's F1 (``results.csv`` columns from ``sweep.read_results``).

    ``values``: the values of each swept field (fields with one value are fixed).

    * ``heatmap_params.png``: for each pair of swept parameters, the best F1
      over the other parameters (rollouts: all);
    * ``heatmap_factors.png``: F1 of every grid point (columns) in every factor
      bin (rows), when factors were swept.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = {}
    swept = [k for k, v in values.items() if len(v) > 1]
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
