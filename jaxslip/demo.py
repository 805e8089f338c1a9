"""The default job (``jaxslip demo``): simulate, tune, export, evaluate, report.

On the shipped defaults it runs on a 2-core CPU in minutes:

1. simulate a small ``random`` dataset for tuning (seed 0) and a held-out one
   (seed 1) in MJX;
2. tune the best detector, the slip-aware state estimator (SPEC §11), against
   the slip labels (``jaxslip tune --detector estimator``), with its report
   (loss and metric curves, precision-recall curve, comparison with the thesis
   defaults, the Focchi baselines and the untuned estimator, grid search) in
   ``OUT/tune_report``; and the thesis detector the same way, for comparison;
3. export ``OUT/tuned.json`` (SPEC §12) and ``OUT/tuned_thesis.json``;
4. evaluate side by side on the held-out rollouts: the tuned estimator, the
   robot's shipped config (``jaxslip.configs``, tuned on more data and set to an
   event-level operating point; HyQ and Go1), the
   untuned estimator (χ² gate 7.82), the tuned thesis detector, the thesis
   defaults (offline percentile), Focchi's one-leg and multi-leg rules, per
   gait too, and the base-velocity error of the estimator and of plain leg
   odometry;
5. write ``OUT/report.md`` with the figures (PNG) and numbers.

Each stage resumes: datasets already on disk are completed, not redone.
"""

import pathlib
import time

import numpy as np

from jaxslip import data, files, robots, schema
from jaxslip.errors import InputError
from jaxslip.tune.contact import ContactTunerConfig

DEFAULTS = {
    "train_rollouts": 16,
    "test_rollouts": 8,
    "seconds": 10.0,
    "batch": 8,
    "chunk_steps": 1000,
    "tune_steps": 150,
    "batch_rollouts": 4,  # training rollouts per tuner step
    "seed": 0,
    "grid": "default",  # grid search in the tuning report: "default" (the detector's) or None
    "detector": "estimator",  # the detector tuned and exported to tuned.json
    "compare_thesis": True,  # also tune the thesis detector for the held-out table
    "robot": robots.DEFAULT,  # a shipped robot's name or a robot spec file
}

#: The contact estimate's tuning in the demo (``jaxslip.tune.contact``), CPU-sized.
CONTACT_TUNER = ContactTunerConfig(steps=20, eval_every=10, batch_rollouts=2)

SMALL_GRIDS = {  # grid searches small enough for a CPU demo
    "thesis": {"margin_m": (0.1, 0.3, 1.0), "eps_v_percentile": (90.0, 95.0, 99.0),
               "eps_p": (0.0, 0.005, 0.03), "lowpass_cutoff_hz": (10.0, 40.0)},
    "estimator": {"gate": (7.82, 16.0), "lowpass_cutoff_hz": (50.0, 100.0, 200.0),
                  "hysteresis": (0.6, 1.0)},
}  # fmt: skip


def _dataset_figure(d: dict) -> bytes:
    """Overview of a dataset: slip labels per leg over time, friction under the feet."""
    import io

    from matplotlib.figure import Figure

    legs = schema.LEGS
    fig = Figure(figsize=(11, 6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1)
    valid = d["valid"]
    slip = d["slip_label"][valid]
    contact = d["contact_true"][valid]
    frac = slip.sum((0, 1)) / np.maximum(contact.sum((0, 1)), 1)
    on_ice = (d["foot_mu"][valid] < 0.2) & contact
    ice_frac = (slip & on_ice).sum((0, 1)) / np.maximum(on_ice.sum((0, 1)), 1)
    x = np.arange(4)
    ax1.bar(x - 0.2, 100 * frac, 0.4, label="all stance samples")
    ax1.bar(x + 0.2, 100 * ice_frac, 0.4, label="stance on ice (mu < 0.2)")
    ax1.set_xticks(x, legs)
    ax1.set_ylabel("slip-labelled [%]")
    ax1.set_title(
        f"{int(valid.sum())} valid / {valid.size} rollouts: share of stance samples labelled slip"
    )
    ax1.legend()
    i = int(np.argmax(slip.sum((1, 2))))  # the rollout with the most slip
    t = d["t"]
    for leg in range(4):
        ax2.fill_between(
            t, leg, leg + 0.8 * contact[i, :, leg], color="tab:blue", alpha=0.3, lw=0,
            label="contact" if leg == 0 else None,
        )  # fmt: skip
        ax2.fill_between(
            t, leg, leg + 0.8 * slip[i, :, leg], color="tab:red", alpha=0.8, lw=0,
            label="slip label" if leg == 0 else None,
        )  # fmt: skip
        ax2.plot(t, leg + 0.8 * np.minimum(d["foot_mu"][valid][i, :, leg], 1.0), "k", lw=0.6)
    ax2.set_yticks(np.arange(4) + 0.4, legs)
    ax2.set_xlabel("t [s]")
    ax2.set_title(
        "rollout with the most slip: contact, slip labels, friction under the foot (line)"
    )
    ax2.legend(loc="upper right")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()


def _detection_png(d: dict, config, index: int) -> bytes:
    """Thesis-style detection figure (Fig. 5.2/5.3) of one held-out rollout."""
    import io

    from jaxslip.detect import plot, runtime
    from jaxslip.model import contact as contact_mod

    log = {k: d[k][index] for k in (
        "foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b")}  # fmt: skip
    log["t"] = d["t"]
    est, _ = contact_mod.estimate_log(
        config.robot, config.contact_model,
        {"t": d["t"], **{k: d[k][index] for k in ("q", "qd", "tau", "gravity_b")}},
    )  # fmt: skip
    log["contact"] = np.asarray(est)
    for key in config.det.inputs:
        log.setdefault(key, d[key][index])
    result = runtime.detect_log(log, config, "config", source="held-out rollout")
    result = {k: np.asarray(v) for k, v in result.items()}
    panels = plot.panels_of(config.det, config.params, result)
    fig = plot.detection_figure(d["t"], result, panels)
    axes = fig.axes
    columns = len(panels) + 1
    truth = d["slip_label"][index]
    for leg in range(4):
        ax = axes[columns * leg + columns - 1]
        ax.plot(d["t"] - d["t"][0], 0.5 * truth[:, leg], color="tab:green", lw=0.8,
                label="true slip (x0.5)")  # fmt: skip
    axes[columns - 1].legend(loc="upper right", fontsize=7)  # LF's flag panel
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    return buf.getvalue()


def run_demo(out_dir, settings: dict | None = None, on_stage=None, on_progress=None) -> dict:
    """Runs the default job into ``out_dir``; returns a summary dict.

    Args:
      out_dir: output directory (created).
      settings: overrides of ``DEFAULTS``.
      on_stage: callback ``on_stage(text)`` as each stage starts.
      on_progress: callback ``on_progress(done, total)`` during simulation and tuning.
    """
    from jaxslip import generate
    from jaxslip.detect import config as detect_config
    from jaxslip.tune import pipeline, tuner

    s = {**DEFAULTS, **(settings or {})}
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stage = on_stage or (lambda _t: None)
    times = {}
    # one batch size for both datasets: one MJX compile
    batch = min(s["batch"], max(s["train_rollouts"], s["test_rollouts"]))

    def timed(name, fn):
        stage(name)
        t0 = time.perf_counter()
        value = fn()
        times[name] = time.perf_counter() - t0
        return value

    for name, n, seed in (
        ("train", s["train_rollouts"], s["seed"]),
        ("test", s["test_rollouts"], s["seed"] + 1),
    ):
        timed(
            f"simulate {name} ({n} x {s['seconds']:g} s)",
            lambda n=n, seed=seed, name=name: generate.generate_dataset(
                out / f"data_{name}", "random", n, s["seconds"], seed, batch=batch,
                chunk_steps=s["chunk_steps"], on_progress=on_progress, robot=s["robot"],
            ),
        )  # fmt: skip

    def tune(detector, name, report):
        config = tuner.TunerConfig(
            steps=s["tune_steps"], seed=s["seed"], batch_rollouts=s["batch_rollouts"]
        )
        on_step = None
        if on_progress is not None:
            on_step = lambda info: on_progress(info["step"], s["tune_steps"])  # noqa: E731
        grid = SMALL_GRIDS.get(detector) if s["grid"] == "default" and report else None
        return pipeline.tune_dataset(
            str(out / "data_train"), str(out / name), str(out / report) if report else None,
            config, grid=grid, on_step=on_step, detector=detector,
            tune_contact=report is not None, contact_config=CONTACT_TUNER,
        )  # fmt: skip

    det = s["detector"]
    summary = timed(f"tune {det} and export", lambda: tune(det, "tuned.json", "tune_report"))
    tuned = detect_config.load_config(out / "tuned.json")
    configs = {f"{det} tuned": (tuned, "config")}
    if det != "thesis" and s["compare_thesis"]:
        timed("tune thesis (for comparison)", lambda: tune("thesis", "tuned_thesis.json", None))
    for name, cfg, mode in _references(tuned, out):
        configs[name] = (cfg, mode)

    def evaluate():
        results = {}
        for name, (cfg, mode) in configs.items():
            path = out / f"config_{_slug(name)}.json"
            if cfg is not tuned:
                detect_config.save_config(cfg, path)
            else:
                path = out / "tuned.json"
            row = pipeline.evaluate_dataset(str(path), str(out / "data_test"), mode)
            row["per_gait"] = {}
            for gait in ("crawl", "trot"):
                try:
                    m = pipeline.evaluate_dataset(
                        str(path), str(out / "data_test"), mode, gait=gait
                    )
                except InputError:  # no held-out rollout of that gait
                    continue
                row["per_gait"][gait] = {k: m.get(k) for k in ("f1", "event_recall", "n_rollouts")}
            results[name] = row
        return results

    held_out = timed("evaluate on held-out rollouts", evaluate)
    files.write_json(out / "evaluation.json", held_out)

    stage("report")
    test = data.load_rollouts(out / "data_test")
    pngs = {"dataset.png": _dataset_figure(test)}
    valid_idx = np.flatnonzero(test["valid"])
    if valid_idx.size:
        busiest = valid_idx[np.argmax(test["slip_label"][valid_idx].sum((1, 2)))]
        pngs["detection_heldout.png"] = _detection_png(test, tuned, int(busiest))
    for name, png in pngs.items():
        files.atomic_write_bytes(out / name, lambda f, png=png: f.write(png))
    report = _report_markdown(s, summary, held_out, times, test, list(pngs), out, det)
    files.atomic_write_bytes(out / "report.md", lambda f: f.write(report.encode()))
    return {"held_out": held_out, "times_s": times, "out": str(out)}


def _references(tuned, out) -> list:
    """(name, config, --eps-v-mode) of the methods the held-out table compares with."""
    from jaxslip.detect import config as detect_config
    from jaxslip.detect import core, estimator, focchi, thesis

    f_min, robot = tuned.contact_model, tuned.robot
    prov = {"tool": "jaxslip demo"}
    untuned = core.make_params(estimator.DETECTOR, **estimator.UNTUNED)
    refs = [
        (
            "estimator untuned (chi2 gate 7.82)",
            detect_config.make_config(estimator.DETECTOR, untuned, f_min, prov, robot),
            "config",
        )
    ]
    shipped = _shipped_config(robot)
    if shipped is not None:  # the robot's recommended detector, untouched by this run's data
        refs.append((f"estimator shipped ({shipped[0]})", shipped[1], "config"))
    if (out / "tuned_thesis.json").exists() and tuned.detector != "thesis":
        refs.append(
            ("thesis tuned", detect_config.load_config(out / "tuned_thesis.json"), "config")
        )
    # thesis defaults (crawl, sim), the thesis's offline way: each log's own percentile ε_v
    params = core.make_params(thesis.DETECTOR, **thesis.DEFAULTS["crawl"])
    refs.append(
        (
            "thesis defaults (p 99, per-rollout)",
            detect_config.make_config(thesis.DETECTOR, params, f_min, prov, robot),
            "percentile",
        )
    )
    for det, values, name in (
        (focchi.ONE_LEG, {"eps": 0.04}, "Focchi one-leg (eps 0.04 m/s)"),
        (focchi.MULTI_LEG, {"eps": 1.0}, "Focchi multi-leg (eps 1 m/s)"),
    ):
        refs.append(
            (
                name,
                detect_config.make_config(det, core.make_params(det, **values), f_min, prov, robot),
                "config",
            )
        )
    return refs


def _shipped_config(robot):
    """(name, config) of the shipped config of ``robot`` (``jaxslip.configs``), or None.

    Only where the config records this very robot (name and digest): a spec of another
    robot that borrows a shipped name gets none.
    """
    from jaxslip import configs
    from jaxslip.detect import config as detect_config

    if robot is None or robot.name not in configs.shipped():
        return None
    cfg = detect_config.load_config(robot.name)
    return (robot.name, cfg) if cfg.robot == robot else None


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_")


def _rounded(params: dict) -> dict:
    """Config parameters rounded to 4 significant digits, for the report."""

    def r(v):
        if isinstance(v, list):
            return [float(f"{x:.4g}") for x in v]
        return v if v is None else float(f"{v:.4g}")

    return {k: r(v) for k, v in params.items()}


def _fmt(x):
    return "–" if x is None else f"{x:.3f}"


def _report_markdown(s, summary, held_out, times, test, pngs, out, det) -> str:
    cols = ("f1", "precision", "recall", "event_recall", "latency_ms_median",
            "latency_ms_p95", "false_alarms_per_min", "false_alarms_swing_per_min",
            "swing_flag_fraction")  # fmt: skip
    lines = [
        "# jaxslip demo report",
        "",
        f"Simulated `random`: {s['train_rollouts']} tuning rollouts (seed {s['seed']}) and "
        f"{s['test_rollouts']} held-out rollouts (seed {s['seed'] + 1}), {s['seconds']:g} s each; "
        f"{int(test['valid'].sum())}/{test['valid'].size} held-out rollouts valid. Contact "
        "estimated from the joint torques by each config's contact estimate (SPEC §3; the "
        "tuned one's tuned against the simulator's contact first); metrics over every sample, "
        "swing included (SPEC §9): false alarms per leg-minute of walking, of them in swing, "
        "and the share of flags in true swing.",
        "",
        "## Held-out rollouts",
        "",
        "| method | " + " | ".join(cols) + " | F1 crawl | F1 trot |",
        "|---" * (len(cols) + 3) + "|",
    ]
    for name, m in held_out.items():
        gaits = [_fmt(m["per_gait"].get(g, {}).get("f1")) for g in ("crawl", "trot")]
        lines.append(f"| {name} | " + " | ".join([_fmt(m.get(c)) for c in cols] + gaits) + " |")
    agree = [(name, m["contact_agreement"]) for name, m in held_out.items()
             if m.get("contact_agreement")]  # fmt: skip
    if agree:
        lines += ["", "Contact estimate against the simulator's contact (share of true-stance "
                  "samples in contact / of true-swing samples in swing):", ""]  # fmt: skip
        seen = set()
        for name, a in agree:
            key = (a["stance"], a["swing"])
            if key not in seen:  # configs that share a contact estimate, once
                seen.add(key)
                lines.append(f"- {name}: {_fmt(a['stance'])} / {_fmt(a['swing'])}")
    rows = [(name, m) for name, m in held_out.items() if "base_vel_rmse_mps" in m]
    if rows:
        lines += ["", "Base-velocity horizontal RMSE [m/s] (all / rollouts with ice / without):",
                  ""]  # fmt: skip
        for name, m in rows:
            e = m["base_vel_rmse_mps"]
            lines.append(f"- {name}: {_fmt(e['all'])} / {_fmt(e['ice'])} / {_fmt(e['no_ice'])}")
        e = rows[0][1]["leg_odometry_rmse_mps"]
        lines.append(
            f"- plain leg odometry (mean over stance legs, no gate): {_fmt(e['all'])} / "
            f"{_fmt(e['ice'])} / {_fmt(e['no_ice'])}"
        )
    first = next(iter(held_out))
    lines += ["", f"## Per leg ({first}, held-out)", "", "| leg | " + " | ".join(cols) + " |",
              "|---" * (len(cols) + 1) + "|"]  # fmt: skip
    for leg, m in held_out[first]["per_leg"].items():
        lines.append(f"| {leg} | " + " | ".join(_fmt(m.get(c)) for c in cols) + " |")
    t = summary["tuned"]
    params = ", ".join(f"{k} {v}" for k, v in _rounded(t["params"]).items())
    lines += [
        "",
        "## Tuned config (`tuned.json`)",
        "",
        f"Detector `{t['detector']}`: {params}. "
        "Validation comparison with the thesis defaults, the Focchi baselines, the untuned "
        "estimator and a grid search: [tune_report/report.md](tune_report/report.md).",
        "",
        "## Figures",
        "",
    ]
    for name in pngs:
        lines.append(f"![{name}]({name})")
    for path in sorted((out / "tune_report").glob("*.png")):
        lines.append(f"![{path.name}](tune_report/{path.name})")
    lines += ["", "## Stage times", ""]
    lines += [f"- {k}: {v:.1f} s" for k, v in times.items()]
    return "\n".join(lines) + "\n"
