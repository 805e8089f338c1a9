"""Does a slip show in the detector's signals? A sweep over stance-leg impedance.

The thesis detector compares a foot's measured motion in B with the motion the
controller wants. Whether a slipping foot deviates from that depends on how
the stance leg is controlled: with a stiff joint PD the foot on ice *follows*
its B-frame target (the PD overpowers the little friction) and the trunk
error shows on the feet that grip instead; with a compliant, force-dominated
stance leg (HyQ's RCF) the trunk is carried by the feed-forward forces and an
ice foot that cannot take its force slides away from its target.

For each controller setting this simulates ``--rollouts`` ``random`` rollouts
(same seeds for every setting) and reports walking success, slip statistics
and how well the thesis signals separate slipping from gripping stance
samples: the AUC of filtered ΔV̄ (eq. 4.2.3) and ΔP (eq. 4.2.6) and the best F1
of the hard rule ΔV̄ > ε_v ∧ ΔP > ε_p over all thresholds (true contact as α).
A setting may also give the force distribution's moment weight k
(``moment_scale_per_m``; the trunk-attitude priority, issue 14). The results in
``results/stance_gains/`` were measured before that change (k 1, the former
crawl); ``benchmarks/bench_walking.py`` reports the same separability numbers
for the current controller.

``--robot NAME|SPEC`` (default hyq): the robot. ``SETTINGS`` are HyQ's numbers; for
another robot each is scaled by the ratio of that robot's default to HyQ's
(``kp_joint_stance``, ``kd_joint_stance``, ``kd_vel_xy``: the derived gains of
``robot.defaults``), so the sweep spans the same stiffnesses in the robot's own
units; ``--settings`` values are taken as they are (the robot's units).

Usage (GPU): ``python experiments/stance_gains.py --rollouts 128 --out results/stance_gains.json``
"""

import argparse
import json
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

# (label, kp_stance, kd_stance, kd_vel_xy): HyQ's values (scaled for another robot,
# ``scaled_settings``)
SETTINGS = [
    ("stiff 300/8 (before)", 300.0, 8.0, 300.0),
    ("150/6", 150.0, 6.0, 300.0),
    ("80/5", 80.0, 5.0, 300.0),
    ("40/4", 40.0, 4.0, 300.0),
    ("150/6 vxy1000", 150.0, 6.0, 1000.0),
    ("80/5 vxy1000", 80.0, 5.0, 1000.0),
    ("40/4 vxy1000", 40.0, 4.0, 1000.0),
    ("20/3 vxy1000", 20.0, 3.0, 1000.0),
]


SCALED_FIELDS = ("kp_joint_stance", "kd_joint_stance", "kd_vel_xy")


def scaled_settings(robot) -> list[tuple]:
    """``SETTINGS`` for ``robot``: each gain times the robot's default over HyQ's."""
    from jaxslip import robots

    hyq = robots.load("hyq")
    ratio = [getattr(robot.defaults, f) / getattr(hyq.defaults, f) for f in SCALED_FIELDS]
    out = []
    for label, *gains in SETTINGS:
        values = [g * r for g, r in zip(gains, ratio, strict=True)]
        if any(abs(r - 1.0) > 1e-12 for r in ratio):
            kp, kd, kv = values
            label = f"{label} as HyQ = {kp:.3g}/{kd:.3g} vxy{kv:.3g}"
        out.append((label, *values))
    return out


def lowpass(x: np.ndarray, cutoff_hz: float, dt: float = 1e-3) -> np.ndarray:
    """SPEC §10 first-order filter along axis 1 (rollouts first): ``signals.lowpass``."""
    from jaxslip.detect import signals

    t = jnp.arange(x.shape[1]) * dt
    y = jax.vmap(lambda xi: signals.lowpass(xi, t, cutoff_hz, method="scan"))(jnp.asarray(x))
    return np.asarray(y)


def auc(score: np.ndarray, positive: np.ndarray) -> float:
    """Probability that a random positive scores above a random negative."""
    order = np.argsort(score, kind="stable")
    ranks = np.empty(len(score))
    ranks[order] = np.arange(1, len(score) + 1)
    n_pos = positive.sum()
    n_neg = len(score) - n_pos
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def best_and_f1(dv, dp, positive, bins=64):
    """Best F1 of (dv > a) & (dp > b) over quantile-spaced thresholds a, b."""
    ea = np.quantile(dv, np.linspace(0, 1, bins + 1)[1:-1])
    eb = np.concatenate([[-1.0], np.quantile(dp, np.linspace(0, 1, bins + 1)[1:-1])])
    ia = np.searchsorted(ea, dv, side="left")  # dv > ea[j] for j < ia
    ib = np.searchsorted(eb, dp, side="left")
    h_pos = np.zeros((len(ea) + 1, len(eb) + 1))
    h_all = np.zeros_like(h_pos)
    np.add.at(h_pos, (ia[positive], ib[positive]), 1)
    np.add.at(h_all, (ia, ib), 1)
    # flagged for thresholds (j, k): ia > j and ib > k -> suffix sums
    tp = h_pos[::-1, ::-1].cumsum(0).cumsum(1)[::-1, ::-1][1:, 1:]
    fl = h_all[::-1, ::-1].cumsum(0).cumsum(1)[::-1, ::-1][1:, 1:]
    p = positive.sum()
    f1 = 2 * tp / np.maximum(fl + p, 1)
    j, k = np.unravel_index(np.argmax(f1), f1.shape)
    return float(f1[j, k]), float(ea[j]), float(eb[k])


def evaluate(out: dict, sl: slice, dt: float = 1e-3) -> dict:
    valid = out["valid"][sl]
    ct = out["contact_true"][sl][valid]
    lab = out["slip_label"][sl][valid]
    ice = out["foot_mu"][sl][valid] < 0.3
    v, vd = out["foot_vel_b"][sl][valid], out["foot_vel_des_b"][sl][valid]
    p, pd = out["foot_pos_b"][sl][valid], out["foot_pos_des_b"][sl][valid]
    res = {
        "valid": int(valid.sum()),
        "rollouts": int(len(valid)),
        "slip_frac_of_ice_contact": float((lab & ice).sum() / max((ct & ice).sum(), 1)),
        "slip_frac_off_ice_contact": float((lab & ~ice).sum() / max((ct & ~ice).sum(), 1)),
    }
    dp = lowpass(np.abs(np.linalg.norm(pd, axis=-1) - np.linalg.norm(p, axis=-1)), 20.0, dt)
    mask = ct.reshape(-1)
    pos = lab.reshape(-1)[mask]
    res["auc_dp"] = auc(dp.reshape(-1)[mask], pos)
    err = np.linalg.norm(vd - v, axis=-1)
    res["stance_vel_err_median_mps"] = float(np.median(err[ct & ~lab]))
    res["slip_vel_err_median_mps"] = float(np.median(err[lab])) if lab.any() else None
    for m in (0.1, 0.3, 1.0):
        dv = lowpass(np.sqrt((((vd - v) / (np.abs(vd) + m)) ** 2).sum(-1)), 20.0, dt)
        dvm = dv.reshape(-1)[mask]
        res[f"auc_dv_m{m}"] = auc(dvm, pos)
        f1, ea, eb = best_and_f1(dvm, dp.reshape(-1)[mask], pos)
        res[f"best_f1_m{m}"] = {"f1": f1, "eps_v": ea, "eps_p": eb}
    return res


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robot", default="hyq", help="a shipped robot (hyq, go1) or a spec file")
    parser.add_argument("--rollouts", type=int, default=128, help="per setting")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="experiments/results/stance_gains.json")
    parser.add_argument(
        "--settings",
        nargs="*",
        default=None,
        help="KP,KD,KVXY[,K] (K: the controller's moment_scale_per_m; default: the first sweep)",
    )
    args = parser.parse_args()
    from jaxslip import robots
    from jaxslip.model import controller

    robot = robots.load(args.robot)
    k_default = float(controller.default_params(robot).moment_scale_per_m)
    settings = [(*s, k_default) for s in scaled_settings(robot)]
    if args.settings:
        settings = []
        for text in args.settings:
            kp, kd, kv, k = ([float(x) for x in text.split(",")] + [k_default])[:4]
            settings.append((f"{kp:g}/{kd:g} vxy{kv:g} k{k:g}", kp, kd, kv, k))

    from jaxslip.model import scenarios, simulate

    mx = simulate.make_model(robot)
    r = args.rollouts
    idx = np.arange(r)
    base = scenarios.rollout_params(robot, "random", args.seed, idx, seconds=args.seconds)
    keys = scenarios.sim_keys(args.seed, idx)
    parts = []
    for _, kp, kd, kv, k in settings:
        f = lambda x: jnp.full((r,), x, jnp.float32)  # noqa: E731
        parts.append(
            base._replace(
                ctrl=base.ctrl._replace(
                    kp_joint_stance=f(kp),
                    kd_joint_stance=f(kd),
                    kd_vel_xy=f(kv),
                    moment_scale_per_m=f(k),
                )
            )
        )
    params = jax.tree.map(lambda *xs: jnp.concatenate(xs), *parts)
    all_keys = jnp.concatenate([keys] * len(settings))
    t0 = time.perf_counter()
    dt = robot.timestep_s
    n_steps = int(round(args.seconds / dt))
    out = simulate.simulate_batch(robot, mx, params, all_keys, n_steps, min(n_steps, 1000))
    sim_s = time.perf_counter() - t0
    from jaxslip.model import gait

    trot = np.asarray(base.gait.gait) == gait.TROT
    results = {"robot": robot.ref, "seconds": args.seconds, "seed": args.seed,
               "simulate_s": sim_s, "settings": []}  # fmt: skip
    for i, (label, kp, kd, kv, k) in enumerate(settings):
        res = evaluate(out, slice(i * r, (i + 1) * r), dt)
        res.update(label=label, kp_stance=kp, kd_stance=kd, kd_vel_xy=kv, moment_scale_per_m=k)
        v = out["valid"][i * r : (i + 1) * r]
        res.update(
            valid_trot=f"{v[trot].sum()}/{trot.sum()}",
            valid_crawl=f"{v[~trot].sum()}/{(~trot).sum()}",
        )
        results["settings"].append(res)
        print(json.dumps(res), flush=True)
    path = pathlib.Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
