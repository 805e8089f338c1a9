"""One thesis scenario (SPEC §7): simulate, detect (thesis + baseline), figures, claims.

Used by ``crawl_one.py``, ``crawl_multi.py``, ``trot_one.py``, ``trot_multi.py``.
For the scenario's preset it simulates one rollout in MJX, then runs

* the thesis detector with the thesis's parameters (offline percentile ε_v,
  as in the thesis);
* the slip-aware state estimator (SPEC §11) untuned (χ² gate 7.82), and any
  tuned configs given (``--tuned A.json B.json``: e.g. the tuned thesis
  detector and the tuned estimator, run as the runtime runs them);
* Focchi's one-leg median rule (ε 0.4 m/s in crawl; not applicable in trot,
  SPEC §5) and the multi-leg world-frame rule (ε 1 m/s);

with contact estimated from the joint torques (SPEC §3), and writes to
``experiments/results/<scenario>/``:

* ``signals.png``: ΔV̄ and ΔP per leg with thresholds, contact stripes, true
  slips and the thesis flag (Fig. 5.2/5.9/...);
* ``flags.png``: flags of the thesis detector (and tuned), the baselines and
  the true labels per leg (Fig. 5.3/5.10/...); ``flags_zoom.png``: the same
  around each slipping leg's slips;
* ``feet.png``: foot x/y positions in W per leg with slip and flag markers
  (Fig. 5.4/...);
* ``claims.json``: the measured numbers behind claims (a)–(d), SPEC §9
  metrics, which legs the labels land on, and per-leg signal diagnostics
  (each signal inside true slips vs the rest of stance).

Usage: ``python experiments/crawl_one.py [--robot NAME|SPEC] [--tuned A.json ...]
[--out DIR] [--seed N] [--seconds S] [--cache DIR]`` (``--robot``: default hyq; another
robot's results go to ``results/<scenario>-<robot>/`` unless ``--out``; ``--seconds``:
shorter than the preset's default for a quick check; ``--cache``: store / reuse the
simulated rollout, to redo detection and figures without simulating again). The
contact estimate's F_min is the robot's (``robot.contact_f_min_n``; HyQ 50 N); the
Focchi baselines' thresholds are the thesis's (HyQ) values.
"""

import argparse
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip.detect.thesis import DEFAULTS as THESIS_PARAMS  # SPEC §4 hand-tuned values
from jaxslip.schema import LEGS

SLIPPING_LEGS = {
    "crawl-one": (0,),
    "crawl-multi": (0, 1, 2, 3),
    "trot-one": (0,),
    "trot-multi": (0, 1),
}


def simulate(robot, scenario: str, seed: int, seconds: float | None = None):
    from jaxslip.model import scenarios, simulate

    mx = simulate.make_model(robot)
    idx = np.array([0])
    seconds = scenarios.DEFAULT_SECONDS[scenario] if seconds is None else seconds
    params = scenarios.rollout_params(robot, scenario, seed, idx, seconds=seconds)
    n_steps = int(round(seconds / robot.timestep_s))
    out = simulate.simulate_batch(robot, mx, params, scenarios.sim_keys(seed, idx), n_steps)
    return {k: (v if k == "t" else v[0]) for k, v in out.items()}


def estimated_contact(robot, d, f_min):
    from jaxslip.model import contact

    _, est = contact.estimate_contact(robot, d["q"], d["qd"], d["tau"], d["gravity_b"], f_min)
    return np.asarray(est)


def run_thesis(d, cfg, calibration, contact=None):
    """A config's detector on the rollout as the runtime runs it (any registered detector)."""
    from jaxslip.detect import runtime

    log = {k: d[k] for k in ("t", *cfg.det.inputs)}
    log["contact"] = d["contact_est"] if contact is None else contact
    return {k: np.asarray(v) for k, v in runtime.detect_log(log, cfg, calibration).items()}


def run_baselines(d, gait_name):
    from jaxslip.detect import focchi as baseline

    one_eps = 0.4 if gait_name == "crawl" else 0.04
    one = baseline.one_leg_median(d["foot_vel_b"], d["contact_est"], one_eps)
    rot = baseline.quat_to_rotmat(jnp.asarray(d["base_quat_w"]))  # attitude estimate
    multi = baseline.multi_leg_world(
        d["foot_pos_b"], d["foot_vel_b"], d["contact_est"], d["imu_gyro_b"], d["imu_acc_b"],
        rot, d["t"], eps=1.0,
    )  # fmt: skip
    # SPEC §5: the one-leg rule needs >= 3 stance legs; a trot has 2, so it is
    # reported as not applicable there (its flags in the brief 4-leg overlaps at
    # touchdown are kept in claims.json only, as "where_defined")
    na = gait_name == "trot"
    return {
        "one_leg": np.zeros_like(np.asarray(one.slip)) if na else np.asarray(one.slip),
        "one_leg_raw": np.asarray(one.slip),
        "one_leg_na": na,
        "one_leg_applicable": np.asarray(one.applicable),
        "one_leg_deviation": np.asarray(one.deviation),
        "multi_leg": np.asarray(multi.slip),
        "multi_leg_speed": np.asarray(multi.foot_speed_w),
        "one_leg_eps": one_eps,
        "multi_leg_eps": 1.0,
    }


def metrics(pred, d):
    from jaxslip.detect import metrics as m

    dt = float(d["t"][1] - d["t"][0])
    per_leg, pooled = m.detection_metrics(
        jnp.asarray(pred), jnp.asarray(d["slip_label"]), jnp.asarray(d["contact_true"]), dt
    )

    def clean(x):
        x = np.asarray(x, float)
        return [None if not np.isfinite(v) else float(v) for v in np.atleast_1d(x)]

    return {
        "f1": clean(pooled.f1)[0],
        "event_recall": clean(pooled.event_recall)[0],
        "flagged_fraction_of_events": clean(pooled.flagged_fraction)[0],
        "false_alarms_per_min": clean(pooled.false_alarms_per_min)[0],
        "latency_ms_median": (clean(pooled.latency_median_s)[0] or 0) * 1e3
        if clean(pooled.latency_median_s)[0] is not None
        else None,
        "per_leg_f1": clean(per_leg.f1),
        "per_leg_flagged_fraction": clean(per_leg.flagged_fraction),
        "n_events_per_leg": [int(v) for v in np.asarray(per_leg.n_events)],
    }


def transition_false_alarms(flags, d, window=30):
    """Flag rises outside true slips within ``window`` ms of a contact change (claim b)."""
    contact = d["contact_est"]
    change = np.zeros_like(contact)
    change[1:] = contact[1:] != contact[:-1]
    near = np.zeros_like(contact)
    for leg in range(4):
        idx = np.flatnonzero(change[:, leg])
        for i in idx:
            near[max(0, i - window) : i + window, leg] = True
    rises = np.zeros_like(flags)
    rises[1:] = flags[1:] & ~flags[:-1]
    false = rises & ~d["slip_label"]
    return int((false & near).sum()), int(false.sum())


def _nan_max(x):
    return float(np.nanmax(x)) if x.size and np.isfinite(x).any() else None


def _frac(x):
    return float(np.mean(x)) if x.size else None


def signal_diagnostics(d, thesis, base, cfg):
    """Per leg: the detectors' signals inside true slips vs the rest of stance.

    Why a method does or does not flag a slip: how far each signal gets
    relative to its threshold inside the slip (``*_in_slip``) and in the rest
    of the (estimated) stance (``*_stance_no_slip``).
    """
    slip = d["slip_label"]
    rest = d["contact_est"] & ~slip
    tang = np.linalg.norm(d["foot_vel_w"][..., :2], axis=-1)
    rows = {}
    for leg in range(4):
        s, r = slip[:, leg], rest[:, leg]
        dv, dp = thesis["dv_bar"][:, leg], thesis["dp"][:, leg]
        dev, spd = base["one_leg_deviation"][:, leg], base["multi_leg_speed"][:, leg]
        row = {
            "slip_ms": int(s.sum()),
            "dp_max_stance_no_slip": _nan_max(dp[r]),
            "dv_over_eps_v_stance_no_slip": _frac(dv[r] > thesis["eps_v"][leg]),
        }
        if s.any():
            row |= {
                "true_tangential_speed_max": _nan_max(tang[s, leg]),
                "dp_max_in_slip": _nan_max(dp[s]),
                "dp_over_eps_p_in_slip": _frac(dp[s] > float(cfg.params.eps_p)),
                "dv_max_in_slip": _nan_max(dv[s]),
                "dv_over_eps_v_in_slip": _frac(dv[s] > thesis["eps_v"][leg]),
                "one_leg_deviation_max_in_slip": _nan_max(dev[s]),
                "multi_leg_speed_max_in_slip": _nan_max(spd[s]),
            }
        rows[LEGS[leg]] = row
    eps_v = [float(v) for v in thesis["eps_v"]]
    return {"eps_v": eps_v, "eps_p": float(cfg.params.eps_p), "per_leg": rows}


def claim_c(d, thesis, flags=None):
    """Legs in stance that do not slip while another leg does (claim c).

    Counts their samples, how many have ΔV̄ > ε_v, and how many the thesis
    detector flags; and their mean ΔV̄ then vs while no leg slips.
    """
    slip = d["slip_label"]
    stance = d["contact_est"]
    other = stance & ~slip & (slip.sum(1, keepdims=True) > 0)
    calm = stance & (slip.sum(1, keepdims=True) == 0)
    if flags is not None:  # another config's flags (tuned): only the flag counts
        return {
            "flagged_while_other_slips": int((flags & other).sum()),
            "samples_other_leg_slipping": int(other.sum()),
        }
    over = (thesis["dv_bar"] > thesis["eps_v"][None, :]) & stance
    dv = thesis["dv_bar"]
    return {
        "samples_other_leg_slipping": int(other.sum()),
        "dv_over_eps_while_other_slips": int((over & other).sum()),
        "flagged_while_other_slips": int((thesis["slip"] & other).sum()),
        "dv_mean_while_other_slips": float(dv[other].mean()) if other.any() else None,
        "dv_mean_while_none_slips": float(dv[calm].mean()),
        "dv_over_eps_samples_no_slip": int((over & ~slip).sum()),
        "flagged_samples_no_slip": int((thesis["slip"] & ~slip).sum()),
    }


def slip_events(d):
    """(T, 4) slip-event masks (SPEC §8: gaps < 5 ms merged, events < 10 ms dropped)."""
    from jaxslip.detect import metrics as m

    dt = float(d["t"][1] - d["t"][0])
    return np.stack([np.asarray(m.slip_events(d["slip_label"][:, i], dt)) for i in range(4)], 1)


def label_check(d, scenario):
    """Which legs the slip events land on, in which order, vs SPEC §7.

    Also the raw labels outside events (runs < 10 ms) per leg, and how many of
    them start within 5 ms of a true touchdown (foot impact, not a slide).
    """
    slip, events = d["slip_label"], d["slip_events"]
    t = d["t"]
    first = {LEGS[i]: float(t[np.argmax(events[:, i])]) for i in range(4) if events[:, i].any()}
    order = sorted(first, key=first.get)
    expected = [LEGS[i] for i in SLIPPING_LEGS[scenario]]
    contact = d["contact_true"]
    touchdown = np.zeros_like(contact)
    touchdown[1:] = contact[1:] & ~contact[:-1]
    near_td = np.zeros_like(contact)
    for k in range(6):  # touchdown at i: samples i .. i + 5
        near_td[k:] |= touchdown[: len(touchdown) - k]
    stray = slip & ~events
    stray_start = stray.copy()
    stray_start[1:] &= ~stray[:-1]
    return {
        "expected_legs": expected,
        "legs_with_events_in_order": order,
        "first_event_s": first,
        "event_ms_per_leg": events.sum(0).tolist(),
        "raw_label_ms_per_leg": slip.sum(0).tolist(),
        "stray_label_runs_per_leg": stray_start.sum(0).tolist(),
        "stray_runs_at_touchdown_per_leg": (stray_start & near_td).sum(0).tolist(),
        # crawl-multi: also in the order LF -> RF -> LH -> RH
        "as_expected": order == expected
        if scenario == "crawl-multi"
        else set(order) == set(expected),
    }


def _spans(ax, t, mask, color, alpha, label=None, y=(0.0, 1.0)):
    """Shades the time spans where mask is true (y in axes fraction)."""
    mask = np.asarray(mask, bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    for k, (a, b) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        ax.axvspan(t[a], t[b - 1], *y, color=color, alpha=alpha, lw=0,
                   label=label if k == 0 else None)  # fmt: skip


COLORS = ("tab:brown", "tab:cyan", "tab:olive", "tab:pink")


def figures(robot, d, thesis, base, cfg, out, scenario, others=None):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    t = d["t"] - d["t"][0]
    stance, label = d["contact_est"], d["slip_label"]
    dpi = 90

    # signals.png (thesis Fig. 5.2/5.9): ΔV̄ and ΔP per leg with their thresholds,
    # contact stripes, true slips and the thesis flag
    fig = Figure(figsize=(12, 8), layout="constrained")
    axes = fig.subplots(4, 2, sharex=True)
    for leg in range(4):
        ax_v, ax_p = axes[leg]
        for ax in (ax_v, ax_p):
            _spans(ax, t, stance[:, leg], "tab:blue", 0.10, "stance (est.)")
            _spans(ax, t, label[:, leg], "tab:green", 0.45, "true slip", y=(0.0, 0.08))
            _spans(ax, t, thesis["slip"][:, leg], "tab:red", 0.7, "thesis flag", y=(0.92, 1.0))
            ax.grid(alpha=0.3, lw=0.5)
        dv = thesis["dv_bar"][:, leg]
        ax_v.plot(t, dv, lw=0.7, color="k", label="ΔV̄")
        eps_v = np.where(stance[:, leg], thesis["eps_v"][leg], np.nan)  # ∞ in swing
        p = float(cfg.params.eps_v_percentile)
        ax_v.plot(t, eps_v, color="tab:red", ls="--", lw=1.0,
                  label=f"ε_v (p {p:g} %, stance only)")  # fmt: skip
        top = np.nanpercentile(np.where(stance[:, leg], dv, np.nan), 99.9)
        ax_v.set_ylim(0, max(1.3 * top, 1.5 * thesis["eps_v"][leg]))
        ax_v.text(0.005, 0.83, f"ε_v = {thesis['eps_v'][leg]:.3f}", transform=ax_v.transAxes,
                  fontsize=8, color="tab:red")  # fmt: skip
        ax_p.plot(t, thesis["dp"][:, leg] * 100, lw=0.8, color="k", label="ΔP")
        eps_p = float(cfg.params.eps_p)
        ax_p.axhline(eps_p * 100, color="tab:red", ls="--", lw=1.0,
                     label=f"ε_p = {eps_p * 100:g} cm")  # fmt: skip
        ax_p.set_ylim(0, max(1.15 * np.nanmax(thesis["dp"][:, leg]), 1.25 * eps_p) * 100)
        ax_v.set_ylabel(f"{LEGS[leg]}\nΔV̄ (filtered)")
        ax_p.set_ylabel(f"{LEGS[leg]}\nΔP [cm]")
    axes[0, 0].set_title("scaled velocity deviation ΔV̄ (eq. 4.2.3), threshold ε_v (4.2.5)")
    axes[0, 1].set_title("position deviation ΔP (eq. 4.2.6), threshold ε_p")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    handles = {}
    for ax in axes[0]:
        for h, name in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(name, h)
    fig.legend(handles.values(), handles.keys(), loc="outside lower center", ncol=7, fontsize=8)
    fig.suptitle(f"{scenario}: detector signals (thesis parameters)")
    fig.savefig(out / "signals.png", dpi=dpi)

    # flags.png (thesis Fig. 5.3/5.10): flags of both methods per leg, side by side
    others = others or {}
    rows = [("true slip", label, "tab:green"), ("thesis", thesis["slip"], "tab:red")]
    rows += [(name, f, c) for (name, f), c in zip(others.items(), COLORS, strict=False)]
    rows += [("Focchi one-leg", base["one_leg"], "tab:orange"),
             ("Focchi multi-leg", base["multi_leg"], "tab:purple")]  # fmt: skip
    n = len(rows)
    fig = Figure(figsize=(12, 1.0 + 0.45 * n * 4), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    one_leg_na = base["one_leg_na"]
    for leg, ax in enumerate(axes):
        _spans(ax, t, stance[:, leg], "tab:blue", 0.12, "stance (est.)")
        for k, (name, flags, color) in enumerate(rows):
            y0 = n - 1 - k
            ax.fill_between(t, y0 + 0.1, y0 + 0.1 + 0.8 * flags[:, leg], color=color, lw=0,
                            step="post", label=name)  # fmt: skip
            ax.axhline(y0 + 0.1, color="0.6", lw=0.4)
            if name == "Focchi one-leg" and one_leg_na:
                ax.text(0.5, y0 + 0.5, "not applicable (trot: < 3 stance legs)", ha="center",
                        va="center", fontsize=8, color="0.3",
                        transform=ax.get_yaxis_transform())  # fmt: skip
        ax.set_ylim(0, n)
        ax.set_yticks([n - 0.5 - k for k in range(n)], [r[0] for r in rows], fontsize=8)
        ax.set_ylabel(LEGS[leg], rotation=0, ha="right", va="center", fontsize=11)
        ax.grid(axis="x", alpha=0.3, lw=0.5)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncol=n + 1, fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{scenario}: slip flags per leg (blue: stance, estimated from joint torques)")
    fig.savefig(out / "flags.png", dpi=dpi)

    # flags_zoom.png: the same around each slipping leg's slip events, one panel per leg
    legs = [leg for leg in range(4) if d["slip_events"][:, leg].any()]
    if legs:
        fig = Figure(figsize=(12, 1.2 + 0.35 * n * len(legs)), layout="constrained")
        axes = np.atleast_1d(fig.subplots(len(legs), 1))
        for ax, leg in zip(axes, legs, strict=True):
            # the events that start within 3 s of the leg's first one
            ev = d["slip_events"][:, leg]
            idx = np.flatnonzero(ev & (t <= t[np.argmax(ev)] + 3.0))
            lo = max(t[idx[0]] - 0.3, t[0])
            end = idx[-1] + np.argmin(ev[idx[-1] :])  # end of that event
            hi = min(t[min(end, len(t) - 1)] + 0.3, t[-1])
            w = (t >= lo) & (t <= hi)
            _spans(ax, t[w], stance[w, leg], "tab:blue", 0.12, "stance (est.)")
            for k, (name, flags, color) in enumerate(rows):
                y0 = n - 1 - k
                ax.fill_between(t[w], y0 + 0.1, y0 + 0.1 + 0.8 * flags[w, leg], color=color,
                                lw=0, step="post", label=name)  # fmt: skip
                ax.axhline(y0 + 0.1, color="0.6", lw=0.4)
                if name == "Focchi one-leg" and one_leg_na:
                    ax.text(0.5, y0 + 0.5, "not applicable (trot: < 3 stance legs)", ha="center",
                            va="center", fontsize=8, color="0.3",
                            transform=ax.get_yaxis_transform())  # fmt: skip
            ax.set_xlim(lo, hi)
            ax.set_ylim(0, n)
            ax.set_yticks([n - 0.5 - k for k in range(n)], [r[0] for r in rows], fontsize=8)
            ax.set_ylabel(LEGS[leg], rotation=0, ha="right", va="center", fontsize=11)
            ax.grid(axis="x", alpha=0.3, lw=0.5)
            ax.set_xlabel("t [s]", fontsize=8)
        handles, names = axes[0].get_legend_handles_labels()
        fig.legend(handles, names, loc="outside lower center", ncol=n + 1, fontsize=8)
        fig.suptitle(f"{scenario}: flags around each slipping leg's slips (first 3 s of them)")
        fig.savefig(out / "flags_zoom.png", dpi=dpi)

    # feet.png (thesis Fig. 5.4/5.11): foot x/y in W per leg with slip markers
    from jaxslip.model import controller, kinematics

    rot = jax.vmap(controller.quat_to_mat)(jnp.asarray(d["base_quat_w"]))
    feet_w = np.asarray(
        d["base_pos_w"][:, None, :] + jnp.einsum("tij,tlj->tli", rot, kinematics.foot_positions(
            robot, jnp.asarray(d["q"]))))  # fmt: skip
    fig = Figure(figsize=(12, 8), layout="constrained")
    axes = fig.subplots(4, 2, sharex=True)
    for leg in range(4):
        for k in range(2):
            ax = axes[leg, k]
            x = feet_w[:, leg, k] * 100
            _spans(ax, t, stance[:, leg], "tab:blue", 0.10, "stance (est.)")
            ax.plot(t, x, lw=0.8, color="k", label="foot")
            s = label[:, leg]
            ax.plot(t[s], x[s], ".", ms=3, color="tab:green", label="true slip")
            f = thesis["slip"][:, leg]
            ax.plot(t[f][::5], x[f][::5], "x", ms=4, color="tab:red", label="thesis flag")
            for (name, flags), c in zip(others.items(), COLORS, strict=False):
                g = flags[:, leg]
                ax.plot(t[g][::5], x[g][::5], "1", ms=6, color=c, label=f"{name} flag")
            b = base["multi_leg"][:, leg] | base["one_leg"][:, leg]
            ax.plot(t[b][::5], x[b][::5], "+", ms=5, color="tab:purple",
                    label="Focchi flag (either)")  # fmt: skip
            if k == 1:  # y: lateral slip, few cm; zoom on stance
                st = stance[:, leg]
                lo, hi = np.nanmin(x[st]), np.nanmax(x[st])
                pad = max(0.5, 0.15 * (hi - lo))
                ax.set_ylim(lo - pad, hi + pad)
            ax.set_ylabel(f"{LEGS[leg]} {'xy'[k]} [cm]")
            ax.grid(alpha=0.3, lw=0.5)
    axes[0, 0].set_title("foot x in W")
    axes[0, 1].set_title("foot y in W (zoomed to stance)")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncol=6, fontsize=8)
    fig.suptitle(f"{scenario}: foot positions with slips and flags (markers: every 5th sample)")
    fig.savefig(out / "feet.png", dpi=dpi)


def main(scenario: str, argv=None):
    parser = argparse.ArgumentParser(description=f"thesis scenario {scenario}")
    parser.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    parser.add_argument("--tuned", nargs="*", default=[],
                        help="tuned configs (jaxslip tune) to run as well")  # fmt: skip
    parser.add_argument("--out", default=None, help="output directory")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seconds", type=float, default=None,
                        help="rollout length (default: the preset's)")  # fmt: skip
    parser.add_argument("--cache", help="directory: reuse / store the simulated rollout (npz)")
    args = parser.parse_args(argv)
    from jaxslip import robots
    from jaxslip.detect import runtime

    robot = robots.load(args.robot)
    gait_name = scenario.split("-")[0]
    name = scenario if robot.name == robots.DEFAULT else f"{scenario}-{robot.name}"
    out = pathlib.Path(args.out or pathlib.Path(__file__).parent / "results" / name)
    out.mkdir(parents=True, exist_ok=True)
    length = "" if args.seconds is None else f"-{args.seconds:g}s"
    stem = f"{scenario}-{args.seed}{length}"
    stem = stem if robot.name == robots.DEFAULT else f"{robot.name}-{robot.digest}-{stem}"
    cache = pathlib.Path(args.cache) / f"{stem}.npz" if args.cache else None
    if cache is not None and cache.exists():
        with np.load(cache) as z:
            d = dict(z)
    else:
        d = simulate(robot, scenario, args.seed, args.seconds)
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            np.savez(cache, **d)
    if not d["valid"]:
        print(f"{scenario}: the rollout fell (invalid); results would be meaningless")
        return 1
    from jaxslip.detect import core
    from jaxslip.detect import thesis as thesis_mod

    f_min = robot.contact_f_min_n
    cfg = runtime.make_config(
        thesis_mod.DETECTOR, core.make_params(thesis_mod.DETECTOR, **THESIS_PARAMS[gait_name]),
        f_min, robot=robot,
    )  # fmt: skip
    d["contact_est"] = estimated_contact(robot, d, cfg.contact_f_min)
    d["slip_events"] = slip_events(d)
    thesis = run_thesis(d, cfg, "log")
    base = run_baselines(d, gait_name)
    results = {
        "scenario": scenario,
        "robot": robot.ref,
        "seed": args.seed,
        "seconds": float(d["t"][-1] - d["t"][0] + (d["t"][1] - d["t"][0])),
        "thesis_params": THESIS_PARAMS[gait_name],
        "slip_samples_per_leg": d["slip_label"].sum(0).tolist(),
        "thesis": metrics(thesis["slip"], d),
        "one_leg": {
            "applicable": False,
            "why": "trot: 2 stance legs (SPEC §5)",
            "applicable_fraction": float(base["one_leg_applicable"].mean()),
            "eps": base["one_leg_eps"],
            "where_defined": metrics(base["one_leg_raw"], d),
        }
        if base["one_leg_na"]
        else metrics(base["one_leg"], d)
        | {
            "applicable_fraction": float(base["one_leg_applicable"].mean()),
            "eps": base["one_leg_eps"],
        },  # fmt: skip
        "multi_leg": metrics(base["multi_leg"], d),
    }
    from jaxslip.detect import estimator

    est = estimator.DETECTOR
    configs = {
        "estimator (untuned)": (
            runtime.make_config(
                est, core.make_params(est, **estimator.UNTUNED), f_min, robot=robot
            ),  # fmt: skip
            "χ² gate 7.82, SPEC §11 noises",
        )
    }
    for path in args.tuned:
        c = runtime.load_config(path)
        configs[f"{c.detector} tuned"] = (c, path)
    others = {}
    results["configs"] = {}
    for name, (c, where) in configs.items():
        # the runtime estimates contact with the config's own GRF threshold
        contact = estimated_contact(robot, d, c.contact_f_min)
        others[name] = run_thesis(d, c, "config", contact)["slip"]
        results["configs"][name] = metrics(others[name], d) | {"config": where}
    # claim (b): baseline false rises near touchdown / lift-off, vs the thesis detector
    results["claim_b"] = {
        name: dict(zip(("near_transitions", "all"), transition_false_alarms(flags, d), strict=True))
        for name, flags in (("thesis", thesis["slip"]), ("one_leg", base["one_leg"]),
                            ("multi_leg", base["multi_leg"]), *others.items())
        if not (name == "one_leg" and base["one_leg_na"])
    }  # fmt: skip
    results["labels"] = label_check(d, scenario)
    # claim (c): legs in stance that do not slip while another leg slips: ΔV̄
    # rises, ΔP should keep their flags at 0
    results["claim_c"] = claim_c(d, thesis)
    results["claim_c_others"] = {name: claim_c(d, thesis, f) for name, f in others.items()}
    results["diagnostics"] = signal_diagnostics(d, thesis, base, cfg)
    with open(out / "claims.json", "w") as f:
        json.dump(results, f, indent=2)
    figures(robot, d, thesis, base, cfg, out, scenario, others)
    print(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "crawl-one", sys.argv[2:]))
