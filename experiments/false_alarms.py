"""Where are a config's false alarms? (SPEC §9 false alarms, placed against contact and labels.)

Runs CONFIG on the valid rollouts of DATA as the evaluation does (float64, contact
estimated from torques) and takes every false-alarm rise exactly as the metrics count it
(``metrics.event_detection``: a rise in true stance outside every SPEC §8 event that is
not an event's early detection). Each one is placed relative to

* the leg's true touchdown and lift-off (``contact_true``) and the estimated (torque)
  contact's, the detector's α;
* the leg's own labels (``slip_label``, raw per-step) and events (SPEC §8): the last
  label sample / event end before and the next label sample / event start after the
  rise [ms], and whether a label run too short to be an event (< 10 ms: a slide of a few
  ms, often at touchdown) lies within 30 ms;
* the other legs' labels: is another leg labelled slipping within ±20 ms (and is it the
  trot partner, LF+RH / RF+LH)?
* gait; the foot's true horizontal speed (``foot_vel_w``) and normal force
  (``contact_force_n``) at the rise, and the peak true speed while the flag is up;
* the flag's run length; the filter's horizontal base-velocity error at the rise
  (estimate in B rotated with the true attitude, against ``base_vel_w``) — the foot's
  slip speed is measured against that estimate, so an error there looks like a slip.

Each rise gets one category, the first that applies, in this order:
``early`` (an own event starts ≤ 30 ms after the rise: an early detection the 20 ms rule
does not reach, or one whose flag dropped before the event), ``re_rise`` (an own event
ended ≤ 50 ms before), ``short_label`` (an own label sample of no event within ±30 ms:
the foot did slide, for less than an event's minimum), ``transition`` (≤ 30 ms from a
true or estimated touchdown / lift-off), ``other_leg_slipping`` (another leg labelled
within ±20 ms), ``pre_slip`` (an own event starts 30–200 ms after: creep below the
0.05 m/s label threshold), ``mid_stance`` (none of these). Every test is also kept per
rise, so the categories can be crossed.

Writes ``OUT/<name>.json`` (SPEC §9 metrics per gait under the new and the old event
rule, counts per category per gait and per leg, false alarms per stance-minute per
category, and every rise) and ``OUT/false_alarms_<name>.png`` (histograms of the time to
the nearest own label and of the time since true touchdown, per gait, stacked by
category).

  python experiments/false_alarms.py CONFIG DATA [--out DIR] [--name NAME] [--debounce S]
"""

import argparse
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip import data, rotations
from jaxslip.detect import core, metrics, runtime
from jaxslip.schema import LEGS
from jaxslip.tune import dataset, evaluate
from jaxslip.tune import loss as loss_mod
from jaxslip.tune.tuner import to_float64

CATEGORIES = ("early", "re_rise", "short_label", "transition", "other_leg_slipping",
              "pre_slip", "mid_stance")  # fmt: skip
COLOURS = dict(zip(CATEGORIES, ("tab:green", "tab:olive", "tab:cyan", "tab:purple", "tab:red",
                                "tab:orange", "tab:grey"), strict=True))  # fmt: skip
EARLY_MS, RE_RISE_MS, TRANSITION_MS, OTHER_MS, PRE_SLIP_MS = 30.0, 50.0, 30.0, 20.0, 200.0
TD_MAX_MS = {"crawl": 4000.0, "trot": 800.0}  # histogram range of the time since touchdown
PARTNER = (3, 2, 1, 0)  # trot pairs: LF+RH, RF+LH
EXTRA = ("contact_force_n", "foot_vel_w", *evaluate.TRUTH_KEYS)


def _last_true(x):
    """(..., T) bool → index of the last True at or before each sample (−1: none)."""
    idx = np.arange(x.shape[-1])
    return np.maximum.accumulate(np.where(x, idx, -1), axis=-1)


def _next_true(x):
    """(..., T) bool → index of the next True at or after each sample (T: none)."""
    n = x.shape[-1]
    idx = np.arange(n)
    return np.minimum.accumulate(np.where(x, idx, n)[..., ::-1], axis=-1)[..., ::-1]


def _run_bounds(x):
    """(..., T) bool → (first index, one past the last) of the True run holding each sample."""
    n = x.shape[-1]
    start = _last_true(x & ~np.concatenate([np.zeros_like(x[..., :1]), x[..., :-1]], -1))
    stop = _next_true(x & ~np.concatenate([x[..., 1:], np.zeros_like(x[..., :1])], -1)) + 1
    return start, np.minimum(stop, n)


def detection(flags, label, dt):
    """``metrics.event_detection`` of every (rollout, leg) stream, as (N, 4, T) numpy arrays."""
    fn = jax.jit(jax.vmap(jax.vmap(lambda f, y: metrics.event_detection(f, y, dt), in_axes=1)))
    return jax.tree.map(np.asarray, fn(flags, label))


def filter_signals(cfg, batch):
    """The detector's signals in float64 (slip speed, base velocity), as the runtime has them."""
    with jax.enable_x64(True):
        p64 = core.astype(cfg.params, jnp.float64)
        sig = jax.jit(loss_mod.signals, static_argnums=0)(cfg.det, to_float64(batch), p64)
        return jax.tree.map(np.asarray, sig)


def per_gait_metrics(flags, batch, gait, events):
    """SPEC §9 metrics (pooled) for all rollouts and per gait, under the new and the old rule.

    ``events``: (N, 4, T) event masks (``detection``), for the stance time outside events.
    """
    dt = evaluate.sample_interval(batch.t)
    outside = np.asarray(batch.stance) & ~np.asarray(events).transpose(0, 2, 1)
    out = {}
    for name in ("all", "crawl", "trot"):
        sel = np.ones(len(gait), bool) if name == "all" else gait == name
        if not sel.any():
            continue
        b = dataset.take(batch, np.nonzero(sel)[0])
        new = evaluate.flag_metrics(flags[sel], b)
        old = metrics.detection_metrics(flags[sel], b.label, b.stance, dt, metrics.MERGE_GAP_S,
                                        metrics.MIN_DURATION_S, 0.0)[1]  # fmt: skip
        stance_outside_min = float(np.sum(outside[sel]) * dt / 60)
        out[name] = {"rollouts": int(sel.sum()), "stance_outside_events_min": stance_outside_min,
                     **{k: new[k] for k in (*evaluate.METRIC_KEYS, "n_events")},
                     "old_rule": {k: v for k, v in evaluate.metrics_dict(old).items()
                                  if k in evaluate.METRIC_KEYS}}  # fmt: skip
    return out


def place(flags, batch, extra, gait, sig, det_out, dt):
    """One record per false-alarm rise (module docstring)."""
    stance = np.asarray(batch.stance).transpose(0, 2, 1)  # (N, 4, T)
    alpha = np.asarray(batch.log["contact"]).transpose(0, 2, 1)
    label = np.asarray(batch.label).transpose(0, 2, 1)
    fa = det_out.outside_rise & stance
    td, lo = _run_bounds(stance)
    etd, elo = _run_bounds(alpha)
    _, flag_stop = _run_bounds(np.asarray(flags).transpose(0, 2, 1))
    events = np.asarray(det_out.events)
    t_len = label.shape[-1]

    def strictly(x):  # last True strictly before, next True strictly after each sample
        last, nxt = _last_true(x), _next_true(x)
        pad = np.full(x.shape[:-1] + (1,), -1), np.full(x.shape[:-1] + (1,), t_len)
        return (np.concatenate([pad[0], last[..., :-1]], -1),
                np.concatenate([nxt[..., 1:], pad[1]], -1))  # fmt: skip

    before, after = strictly(label)
    ev_before, ev_after = strictly(events)
    short = label & ~events  # label samples of runs too short to be events
    near_short = int(round(EARLY_MS * 1e-3 / dt))
    speed_w = np.linalg.norm(np.asarray(extra["foot_vel_w"])[..., :2], axis=-1)  # (N, T, 4)
    force = np.asarray(extra["contact_force_n"])
    rot = rotations.quat_to_mat(np.asarray(extra["base_quat_w"], np.float64))
    vel_w = np.einsum("ntij,ntj->nti", rot, sig.base_vel_b)[..., :2]
    vel_err = np.linalg.norm(vel_w - np.asarray(extra["base_vel_w"], np.float64)[..., :2], axis=-1)
    rows = []
    for n, leg, k in zip(*np.nonzero(fa), strict=True):
        ms = lambda i: float(i * dt * 1e3)  # noqa: E731
        b, a = before[n, leg, k], after[n, leg, k]
        lo_k, elo_k = lo[n, leg, k], elo[n, leg, k]
        win = slice(max(0, k - int(round(OTHER_MS * 1e-3 / dt))),
                    k + int(round(OTHER_MS * 1e-3 / dt)) + 1)  # fmt: skip
        others = [j for j in range(4) if j != leg and label[n, j, win].any()]
        stop = flag_stop[n, leg, k]
        r = {
            "rollout": int(n),
            "leg": LEGS[leg],
            "t_s": ms(k) / 1e3,
            "gait": str(gait[n]),
            "since_touchdown_ms": ms(k - td[n, leg, k]),
            "to_liftoff_ms": ms(lo_k - k) if lo_k < t_len else None,
            "since_est_touchdown_ms": ms(k - etd[n, leg, k]),
            "to_est_liftoff_ms": ms(elo_k - k) if elo_k < t_len else None,
            "touchdown_at_log_start": bool(td[n, leg, k] == 0),
            "since_own_label_ms": ms(k - b) if b >= 0 else None,
            "to_own_label_ms": ms(a - k) if a < t_len else None,
            "since_own_event_ms": ms(k - ev_before[n, leg, k])
            if ev_before[n, leg, k] >= 0
            else None,
            "to_own_event_ms": ms(ev_after[n, leg, k] - k) if ev_after[n, leg, k] < t_len else None,
            "on_short_label": bool(short[n, leg, k]),
            "short_label_within_30ms": bool(
                short[n, leg, max(0, k - near_short) : k + near_short + 1].any()
            ),
            "other_legs_slipping": [LEGS[j] for j in others],
            "partner_slipping": bool(PARTNER[leg] in others),
            "foot_speed_mps": float(speed_w[n, k, leg]),
            "foot_speed_max_in_run_mps": float(speed_w[n, k:stop, leg].max()),
            "normal_force_n": float(force[n, k, leg]),
            "run_ms": ms(stop - k),
            "slip_speed_mps": float(sig.slip_speed[n, k, leg]),
            "base_vel_err_mps": float(vel_err[n, k]),
        }
        r["category"] = category(r)
        rows.append(r)
    return rows


def category(r) -> str:
    """The first category of ``CATEGORIES`` whose test holds for a rise's record."""
    near = lambda x, lim: x is not None and x <= lim  # noqa: E731
    if near(r["to_own_event_ms"], EARLY_MS):
        return "early"
    if near(r["since_own_event_ms"], RE_RISE_MS):
        return "re_rise"
    if r["short_label_within_30ms"]:
        return "short_label"
    if any(
        near(r[k], TRANSITION_MS)
        for k in (
            "since_touchdown_ms",
            "to_liftoff_ms",
            "since_est_touchdown_ms",
            "to_est_liftoff_ms",
        )
    ):
        return "transition"
    if r["other_legs_slipping"]:
        return "other_leg_slipping"
    if near(r["to_own_event_ms"], PRE_SLIP_MS):
        return "pre_slip"
    return "mid_stance"


def summarise(rows, gait_metrics):
    """Counts per category per gait (and per leg), rates per stance-minute, medians."""
    out = {}
    for g in ("crawl", "trot"):
        sel = [r for r in rows if r["gait"] == g]
        if g not in gait_metrics:
            continue
        minutes = gait_metrics[g]["stance_outside_events_min"]
        counts = {c: sum(r["category"] == c for r in sel) for c in CATEGORIES}
        med = lambda key, rs: float(np.median([r[key] for r in rs])) if rs else None  # noqa: E731
        mid = [r for r in sel if r["category"] in ("other_leg_slipping", "pre_slip", "mid_stance")]
        out[g] = {
            "false_alarms": len(sel),
            "stance_outside_events_min": minutes,
            "per_stance_min": len(sel) / minutes if minutes else None,
            "counts": counts,
            "per_stance_min_by_category": {c: v / minutes for c, v in counts.items()},
            "per_leg": {leg: sum(r["leg"] == leg for r in sel) for leg in LEGS},
            "any_other_leg_slipping_20ms": sum(bool(r["other_legs_slipping"]) for r in sel),
            "partner_slipping_20ms": sum(r["partner_slipping"] for r in sel),
            "own_label_within_30ms": sum(
                (r["to_own_label_ms"] is not None and r["to_own_label_ms"] <= 30)
                or (r["since_own_label_ms"] is not None and r["since_own_label_ms"] <= 30)
                for r in sel
            ),  # fmt: skip
            "within_30ms_of_true_transition": sum(
                r["since_touchdown_ms"] <= 30 or (r["to_liftoff_ms"] or 1e9) <= 30 for r in sel
            ),
            "median_run_ms": med("run_ms", sel),
            "median_since_touchdown_ms": med("since_touchdown_ms", sel),
            "mid_stance_group": {  # other_leg_slipping + pre_slip + mid_stance
                "n": len(mid),
                "since_touchdown_ms_p10_p50_p90": np.percentile(
                    [r["since_touchdown_ms"] for r in mid], [10, 50, 90]
                ).tolist()
                if mid
                else None,
                "median_run_ms": med("run_ms", mid),
                "median_foot_speed_mps": med("foot_speed_mps", mid),
                "median_foot_speed_max_in_run_mps": med("foot_speed_max_in_run_mps", mid),
                "median_base_vel_err_mps": med("base_vel_err_mps", mid),
                "median_normal_force_n": med("normal_force_n", mid),
            },
            "pre_slip_to_own_event_ms": sorted(
                r["to_own_label_ms"] for r in sel if r["category"] == "pre_slip"
            ),  # fmt: skip
        }
    return out


def figure(rows, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 7), constrained_layout=True)
    lim = 150.0
    for i, g in enumerate(("crawl", "trot")):
        sel = [r for r in rows if r["gait"] == g]

        def nearest(r):  # signed: < 0 the label comes after the rise
            cand = []
            if r["to_own_label_ms"] is not None:
                cand.append(-r["to_own_label_ms"])
            if r["since_own_label_ms"] is not None:
                cand.append(r["since_own_label_ms"])
            if r["on_short_label"]:
                cand.append(0.0)
            return min(cand, key=abs) if cand else np.inf

        for j, (fn, bins, xlabel) in enumerate((
            (nearest, np.linspace(-lim, lim, 61),
             "rise − nearest own label [ms] (< 0: label after; clipped ±150, none: +150)"),
            (lambda r: r["since_touchdown_ms"], np.linspace(0, TD_MAX_MS[g], 41),
             "time since true touchdown [ms] (clipped)"),
        )):  # fmt: skip
            ax = axes[i, j]
            vals = [[np.clip(fn(r), bins[0], bins[-1]) for r in sel if r["category"] == c]
                    for c in CATEGORIES]  # fmt: skip
            ax.hist(
                vals,
                bins=bins,
                stacked=True,
                color=[COLOURS[c] for c in CATEGORIES],
                label=[f"{c} ({len(v)})" for c, v in zip(CATEGORIES, vals, strict=True)],
            )
            ax.set_xlabel(xlabel, fontsize=8)
            ax.set_ylabel(f"{g}: false-alarm rises")
            if j == 0:
                ax.legend(fontsize=7, title=f"{g}, {len(sel)} rises", title_fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("data")
    ap.add_argument("--out", default="experiments/results/false_alarms")
    ap.add_argument("--name", help="result name (default: the config's file stem)")
    ap.add_argument("--debounce", type=float, help="override min_duration_s [s]")
    args = ap.parse_args()
    cfg = runtime.load_config(args.config)
    if args.debounce is not None:
        cfg = runtime.make_config(cfg.det, cfg.params._replace(min_duration_s=args.debounce),
                                  cfg.contact_f_min, cfg.provenance)  # fmt: skip
    name = args.name or pathlib.Path(args.config).stem + (
        f"_debounce{args.debounce * 1e3:g}ms" if args.debounce else ""
    )
    inputs = tuple(dict.fromkeys((*cfg.det.inputs, "imu_gyro_b")))
    loaded = dataset.load(args.data, inputs, "estimated", cfg.contact_f_min, EXTRA)
    batch, gait = loaded.batch, loaded.factors["gait"]
    dt = evaluate.sample_interval(batch.t)
    flags = np.asarray(evaluate.detector_flags(cfg.det, cfg.params, batch, "config"))
    sig = filter_signals(cfg, batch)
    det_out = detection(flags, batch.label, dt)
    gm = per_gait_metrics(flags, batch, gait, det_out.events)
    rows = place(flags, batch, loaded.extra, gait, sig, det_out, dt)
    manifest = loaded.manifest
    result = {
        "config": str(args.config),
        "params": core.as_floats(cfg.det, cfg.params),
        "data": {"path": str(args.data), "scenario": manifest.get("scenario"),
                 "seed": manifest.get("seed"), "rollouts": manifest.get("rollouts"),
                 "valid": int(len(gait)), "crawl": int(np.sum(gait == "crawl")),
                 "trot": int(np.sum(gait == "trot")), "seconds": manifest.get("seconds"),
                 "contact": "estimated from torques", "device": manifest.get("device")},
        "rules": {"early_s": metrics.EARLY_S, "categories_in_order": list(CATEGORIES),
                  "early_ms": EARLY_MS, "re_rise_ms": RE_RISE_MS,
                  "transition_ms": TRANSITION_MS, "other_leg_ms": OTHER_MS,
                  "pre_slip_ms": PRE_SLIP_MS},
        "metrics": gm,
        "false_alarms": summarise(rows, gm),
        "rises": rows,
        "versions": data.versions(),
    }  # fmt: skip
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data.write_json(out / f"{name}.json", result)
    figure(
        rows,
        out / f"false_alarms_{name}.png",
        f"{name} on {args.data} (seed {manifest.get('seed')}, {len(gait)} valid rollouts)",
    )
    for g, s in result["false_alarms"].items():
        m = gm[g]
        print(
            f"{g}: {m['rollouts']} rollouts, F1 {m['f1']:.3f}, event recall "
            f"{m['event_recall']:.3f}, {s['false_alarms']} false alarms "
            f"({s['per_stance_min']:.2f} per stance-min): {s['counts']}; other leg ±20 ms "
            f"{s['any_other_leg_slipping_20ms']}, partner {s['partner_slipping_20ms']}"
        )
    print(f"wrote {out / (name + '.json')}")


if __name__ == "__main__":
    main()
