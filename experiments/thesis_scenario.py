"""One thesis scenario (SPEC §7): simulate, detect (thesis + baseline), figures, claims.

Used by ``crawl_one.py``, ``crawl_multi.py``, ``trot_one.py``, ``trot_multi.py``.
For the scenario's preset it simulates one rollout in MJX, then runs

* the thesis detector with the thesis's parameters (offline percentile ε_v,
  as in the thesis), and with a tuned config if one is given (``--tuned``);
* Focchi's one-leg median rule (ε 0.4 m/s in crawl; not applicable in trot)
  and the multi-leg world-frame rule (ε 1 m/s);

with contact estimated from the joint torques (SPEC §3), and writes to
``experiments/results/<scenario>/``:

* ``signals.png``: ΔV̄ and ΔP with thresholds and contact stripes (Fig. 5.2/5.9/...);
* ``flags.png``: flags of the thesis detector, the baselines and the true labels per leg
  (Fig. 5.3/5.10/...);
* ``feet.png``: foot x/y positions in W with slip markers (Fig. 5.4/...);
* ``claims.json``: the measured numbers behind claims (a)–(d) and SPEC §9 metrics.

Usage: ``python experiments/crawl_one.py [--tuned tuned.json] [--out DIR]``.
"""

import argparse
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

LEGS = ("LF", "RF", "LH", "RH")
THESIS_PARAMS = {  # SPEC §4: hand-tuned values in simulation
    "crawl": dict(margin_m=0.3, eps_v_percentile=99.0, eps_p=0.03),
    "trot": dict(margin_m=0.3, eps_v_percentile=95.0, eps_p=0.03),
}
SLIPPING_LEGS = {
    "crawl-one": (0,),
    "crawl-multi": (0, 1, 2, 3),
    "trot-one": (0,),
    "trot-multi": (0, 1),
}


def simulate(scenario: str, seed: int):
    from jaxslip.model import scenarios, simulate

    mx = simulate.make_model()
    idx = np.array([0])
    params = scenarios.rollout_params(scenario, seed, idx)
    n_steps = int(scenarios.DEFAULT_SECONDS[scenario] * 1000)
    out = simulate.simulate_batch(mx, params, scenarios.sim_keys(seed, idx), n_steps)
    return {k: (v if k == "t" else v[0]) for k, v in out.items()}


def estimated_contact(d, f_min):
    from jaxslip.model import contact

    _, est = contact.estimate_contact(d["q"], d["qd"], d["tau"], d["gravity_b"], f_min)
    return np.asarray(est)


def run_thesis(d, cfg, mode):
    from jaxslip.detect import runtime

    log = {k: d[k] for k in ("t", "foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b")}
    log["contact"] = d["contact_est"]
    return {k: np.asarray(v) for k, v in runtime.detect_log(log, cfg, mode).items()}


def run_baselines(d, gait_name):
    from jaxslip.detect import baseline

    one_eps = 0.4 if gait_name == "crawl" else 0.04
    one = baseline.one_leg_median(d["foot_vel_b"], d["contact_est"], one_eps)
    rot = baseline.quat_to_rotmat(jnp.asarray(d["base_quat_w"]))  # attitude estimate
    multi = baseline.multi_leg_world(
        d["foot_pos_b"], d["foot_vel_b"], d["contact_est"], d["imu_gyro_b"], d["imu_acc_b"],
        rot, d["t"], eps=1.0,
    )  # fmt: skip
    return {
        "one_leg": np.asarray(one.slip),
        "one_leg_applicable": np.asarray(one.applicable),
        "multi_leg": np.asarray(multi.slip),
        "one_leg_eps": one_eps,
    }


def metrics(pred, d):
    from jaxslip.detect import metrics as m

    per_leg, pooled = m.detection_metrics(
        jnp.asarray(pred), jnp.asarray(d["slip_label"]), jnp.asarray(d["contact_true"]), 1e-3
    )

    def clean(x):
        x = np.asarray(x, float)
        return [None if not np.isfinite(v) else float(v) for v in np.atleast_1d(x)]

    return {
        "f1": clean(pooled.f1)[0],
        "event_recall": clean(pooled.event_recall)[0],
        "flagged_fraction_of_events": clean(pooled.flagged_fraction)[0],
        "false_alarms_per_stance_min": clean(pooled.false_alarms_per_stance_min)[0],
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


def figures(d, thesis, base, cfg, out, scenario):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from jaxslip.detect import plot

    t = d["t"]
    plot.detection_figure(t, thesis, cfg.eps_p).savefig(out / "signals.png", dpi=80)

    fig = Figure(figsize=(12, 7), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    rows = [
        ("true slip", d["slip_label"], "tab:green"),
        ("thesis", thesis["slip"], "tab:red"),
        ("Focchi one-leg", base["one_leg"], "tab:orange"),
        ("Focchi multi-leg", base["multi_leg"], "tab:purple"),
    ]
    for leg, ax in enumerate(axes):
        ax.fill_between(t, 0, 4.2, where=d["contact_est"][:, leg], color="tab:blue", alpha=0.1,
                        lw=0, label="contact (est.)")  # fmt: skip
        for k, (name, flags, color) in enumerate(rows):
            ax.fill_between(t, 3 - k, 3 - k + 0.8 * flags[:, leg], color=color, lw=0, label=name)
        if not base["one_leg_applicable"].any():
            ax.text(t[-1], 1.4, "one-leg: not applicable (< 3 stance legs)", ha="right",
                    fontsize=7)  # fmt: skip
        ax.set_yticks([0.4, 1.4, 2.4, 3.4], [r[0] for r in rows[::-1]], fontsize=7)
        ax.set_ylabel(LEGS[leg])
    axes[0].legend(loc="upper left", fontsize=7, ncol=5)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{scenario}: slip flags per leg")
    fig.savefig(out / "flags.png", dpi=80)

    fig = Figure(figsize=(12, 6), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    from jaxslip.model import controller, kinematics

    rot = jax.vmap(controller.quat_to_mat)(jnp.asarray(d["base_quat_w"]))
    feet_w = np.asarray(
        d["base_pos_w"][:, None, :] + jnp.einsum("tij,tlj->tli", rot, kinematics.foot_positions(
            jnp.asarray(d["q"]))))  # fmt: skip
    for k, ax in enumerate(axes):
        for leg in range(4):
            line = ax.plot(t, feet_w[:, leg, k], lw=0.8, label=LEGS[leg])[0]
            s = d["slip_label"][:, leg]
            ax.plot(t[s], feet_w[s, leg, k], ".", ms=2, color=line.get_color())
            f = thesis["slip"][:, leg]
            ax.plot(t[f], feet_w[f, leg, k], "x", ms=3, color="tab:red")
        ax.set_ylabel(f"foot {'xy'[k]} in W [m]")
    axes[0].legend(fontsize=7, ncol=4)
    axes[0].set_title("foot positions; dots: true slip, red x: thesis flag")
    axes[1].set_xlabel("t [s]")
    fig.savefig(out / "feet.png", dpi=80)


def main(scenario: str, argv=None):
    parser = argparse.ArgumentParser(description=f"thesis scenario {scenario}")
    parser.add_argument("--tuned", help="a tuned config (jaxslip tune) to run as well")
    parser.add_argument("--out", default=None, help="output directory")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    from jaxslip.detect import runtime

    gait_name = scenario.split("-")[0]
    out = pathlib.Path(args.out or pathlib.Path(__file__).parent / "results" / scenario)
    out.mkdir(parents=True, exist_ok=True)
    d = simulate(scenario, args.seed)
    if not d["valid"]:
        print(f"{scenario}: the rollout fell (invalid); results would be meaningless")
        return 1
    cfg = runtime.Config(
        eps_v=(1.0, 1.0, 1.0, 1.0), lowpass_cutoff_hz=20.0, contact_f_min=50.0,
        **THESIS_PARAMS[gait_name],
    )  # fmt: skip
    d["contact_est"] = estimated_contact(d, cfg.contact_f_min)
    thesis = run_thesis(d, cfg, "percentile")
    base = run_baselines(d, gait_name)
    results = {
        "scenario": scenario,
        "seed": args.seed,
        "thesis_params": THESIS_PARAMS[gait_name] | {"lowpass_cutoff_hz": 20.0},
        "slip_samples_per_leg": d["slip_label"].sum(0).tolist(),
        "thesis": metrics(thesis["slip"], d),
        "one_leg": metrics(base["one_leg"], d)
        | {
            "applicable_fraction": float(base["one_leg_applicable"].mean()),
            "eps": base["one_leg_eps"],
        },  # fmt: skip
        "multi_leg": metrics(base["multi_leg"], d),
    }
    if args.tuned:
        tuned_cfg = runtime.load_config(args.tuned)
        results["tuned"] = metrics(run_thesis(d, tuned_cfg, "config")["slip"], d)
    # claim (b): baseline false rises near touchdown / lift-off, vs the thesis detector
    results["claim_b"] = {
        name: dict(zip(("near_transitions", "all"), transition_false_alarms(flags, d), strict=True))
        for name, flags in (("thesis", thesis["slip"]), ("one_leg", base["one_leg"]),
                            ("multi_leg", base["multi_leg"]))
    }  # fmt: skip
    # claim (c): on legs that do not slip, how often ΔV̄ > ε_v in stance while ΔP
    # keeps the flag at 0
    other = [leg for leg in range(4) if leg not in SLIPPING_LEGS[scenario]]
    stance = d["contact_est"]
    over = (thesis["dv_bar"] > thesis["eps_v"][None, :]) & stance
    results["claim_c"] = {
        "non_slipping_legs": [LEGS[i] for i in other],
        "dv_over_eps_samples": int(over[:, other].sum()),
        "flagged_samples": int(thesis["slip"][:, other].sum()),
    }
    with open(out / "claims.json", "w") as f:
        json.dump(results, f, indent=2)
    figures(d, thesis, base, cfg, out, scenario)
    print(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "crawl-one", sys.argv[2:]))
