"""How well does the slip-aware filter (jaxslip.estimate) separate slips, and track the base?

Usage:  python experiments/estimator_study.py DATASET_DIR [--json OUT.json] [--no-grid]
        [--robot NAME|SPEC]

The robot (kinematics, foot radius, the contact estimate's F_min) is the dataset's (its
manifest records it); ``--robot`` only names it for a dataset written before robots were
recorded (default hyq, the only robot then).

Over the truly-in-contact samples of the valid rollouts, per gait and pooled, it reports the
AUC and the best one-threshold F1 (an upper bound for a one-threshold detector: the threshold is
chosen on the same data, as in ../shared/analysis/signal_study.py) of the slip speed
(``slip_speed``: the horizontal part of each leg's innovation) low-pass filtered at 20 Hz (SPEC
§10 filter), with the filter fed contact estimated from the joint torques (SPEC §3, the
robot's F_min: 50 N for HyQ)
and with the true contact. It also reports the base-velocity error of the filter and of plain
leg odometry (``leg_odometry``, same contact): horizontal RMSE, i.e. the estimate rotated into W
with the true attitude (``base_quat_w``) and compared with ``base_vel_w`` in x and y (a
yaw-free comparison: the norm of the horizontal error does not depend on heading), over all
samples, on rollouts with ice under a stance foot (μ < 0.3) and without. Then the sensitivity
to σ_leg, σ_acc, γ, ρ (restore weight) and σ_bias, one at a time around the defaults.

Also reported: the unfiltered slip speed ("raw": the 20 Hz filter's lag costs F1 in trot, whose
slips are short), and a variant whose leg measurements use the feet's contact points instead
of the sphere centres (``--contact-point`` rows: x_c = x_f + r ĝ, ẋ_c = ẋ_f + ω_shin,rel × r ĝ,
with the shin's angular velocity from the joint axes, as the labels do; a rolling sphere's
centre moves at r ω, ~0.02 m/s, while its contact point stays put).

The filter sees only what a robot log has (IMU, gravity direction, foot kinematics from the
measured joints, contact from torques); the truth is used only to score it.
"""

import argparse
import functools
import json
import time

import jax
import jax.numpy as jnp
import numpy as np
from stance_gains import lowpass  # experiments/, the script folder

from jaxslip import data, estimate, robots, rotations
from jaxslip.data import load_rollouts
from jaxslip.model import contact as contact_model
from jaxslip.model import kinematics
from jaxslip.tune import dataset

jax.config.update("jax_enable_x64", True)

ICE_MU = 0.3
CUTOFF_HZ = 20.0


def separation(score: np.ndarray, label: np.ndarray) -> tuple[float, float, float]:
    """AUC, best one-threshold F1 and its threshold (as signal_study.py)."""
    order = np.argsort(-score)
    lab = label[order]
    tp, fp, pos = np.cumsum(lab), np.cumsum(~lab), lab.sum()
    f1 = 2 * tp / (tp + fp + pos)
    ranks = np.empty(len(score))
    ranks[np.argsort(score)] = np.arange(len(score))
    auc = (ranks[label].sum() - pos * (pos - 1) / 2) / (pos * (len(score) - pos))
    i = int(f1.argmax())
    return float(auc), float(f1[i]), float(score[order][i])


def estimated_contact(robot, d: dict, f_min: float | None = None, chunk: int = 4) -> np.ndarray:
    """Contact from the joint torques (SPEC §3); ``f_min`` None: the robot's."""
    f_min = robot.contact_f_min_n if f_min is None else f_min
    fn = jax.jit(contact_model.estimate_contact, static_argnames=("robot", "f_min"))
    keys = ("q", "qd", "tau", "gravity_b")
    out = [
        np.asarray(fn(robot, *(d[k][i : i + chunk] for k in keys), f_min=f_min)[1])
        for i in range(0, d["q"].shape[0], chunk)
    ]
    return np.concatenate(out, axis=0)


def contact_point_kinematics(robot, q, qd, foot_pos_b, foot_vel_b, gravity_b, chunk: int = 4):
    """Positions and velocities (relative to B) of the feet's contact points, in B."""
    fn = jax.jit(functools.partial(kinematics.leg_kinematics, robot))
    axes = np.concatenate(
        [np.asarray(fn(q[i : i + chunk]).axis_b) for i in range(0, q.shape[0], chunk)]
    )  # (N, T, 4, 3 joints, 3)
    omega_rel = np.einsum("ntlkj,ntlk->ntlj", axes, qd.reshape(qd.shape[:-1] + (4, 3)))
    down = robot.foot_radius_m * gravity_b[..., None, :]
    return foot_pos_b + down, foot_vel_b + np.cross(omega_rel, down)


@jax.jit
def _filter(inputs, params):
    _, out = jax.vmap(estimate.run, in_axes=(0, None))(inputs, params)
    speed = estimate.slip_speed(out.innovation_b, inputs.gravity_b)
    return out.base_vel_b, speed, out.weight


def horizontal_rmse(vel_b: np.ndarray, rot: np.ndarray, truth_w: np.ndarray, sel) -> float:
    err = np.einsum("ntij,ntj->nti", rot[sel], vel_b[sel])[..., :2] - truth_w[sel][..., :2]
    return float(np.sqrt(np.mean(np.sum(err**2, axis=-1)))) if err.size else float("nan")


def evaluate(d, inputs, params, groups, dt):
    vel_b, speed, weight = (np.asarray(x) for x in _filter(inputs, params))
    s = lowpass(speed, CUTOFF_HZ, dt)
    stance, label = d["contact_true"], d["slip_label"]
    res = {}
    for name, sel in groups["gait"].items():
        if sel.any():
            auc, f1, thr = separation(s[sel][stance[sel]], label[sel][stance[sel]])
            auc_raw, f1_raw, thr_raw = separation(speed[sel][stance[sel]], label[sel][stance[sel]])
            res[name] = {"auc": auc, "f1": f1, "threshold_mps": thr, "auc_raw": auc_raw,
                         "f1_raw": f1_raw, "threshold_raw_mps": thr_raw}  # fmt: skip
    for name, sel in groups["ice"].items():
        res[f"rmse_{name}_mps"] = horizontal_rmse(vel_b, d["rot"], d["base_vel_w"], sel)
    return res


def cutoff_sweep(d, inputs, params, groups, dt, cutoffs=(10.0, 20.0, 50.0, 100.0, 200.0, None)):
    """Best one-threshold F1 per gait of the slip speed vs the low-pass cut-off (None: raw)."""
    _, speed, _ = (np.asarray(x) for x in _filter(inputs, params))
    stance, label = d["contact_true"], d["slip_label"]
    out = {}
    print("\nlow-pass cut-off [Hz] vs best F1 (estimated contact, defaults)")
    for fc in cutoffs:
        s = speed if fc is None else lowpass(speed, fc, dt)
        row = {}
        for name, sel in groups["gait"].items():
            if sel.any():
                row[name] = separation(s[sel][stance[sel]], label[sel][stance[sel]])[1]
        out["raw" if fc is None else f"{fc:g}"] = row
        print(
            f"  {'raw' if fc is None else f'{fc:g}':>5s}: "
            + "  ".join(f"{k} {v:.3f}" for k, v in row.items())
        )
    return out


def kick_recovery(d, inputs, defaults, kick_mps=0.3, at_s=3.0):
    """Lock-out check: add a velocity error to the state mid-run (a push the IMU missed).

    Runs the first ``at_s`` seconds, adds ``kick_mps`` along x_B to the state (covariance
    unchanged: the filter is confidently wrong), resumes, and reports the largest horizontal
    error over the rollouts 0.5, 1, 2 and 5 s later, per restore weight ρ. With ρ = 0 no leg
    passes the gate again until P has grown enough, which takes tens of seconds.
    """
    dt = float(np.median(np.diff(d["t"])))
    k = int(at_s / dt)
    first = jax.tree.map(lambda x: x[:, :k], inputs)
    rest = jax.tree.map(lambda x: x[:, k:], inputs)
    run = jax.jit(jax.vmap(estimate.run, in_axes=(0, None, 0)))
    n = inputs.dt.shape[0]
    out = {}
    print(f"\nkick {kick_mps} m/s at {at_s} s: max horizontal error [m/s] over rollouts after")
    for rho in (0.0, 0.01, 0.1, 1.0):
        p = defaults._replace(restore_weight=jnp.asarray(rho))
        one = estimate.init_state(p, dtype=jnp.float64)
        state0 = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), one)
        state, _ = run(first, p, state0)
        state = state._replace(vel_b=state.vel_b.at[:, 0].add(kick_mps))
        _, o = run(rest, p, state)
        err = np.einsum("ntij,ntj->nti", d["rot"][:, k:], np.asarray(o.base_vel_b))[..., :2]
        err = np.linalg.norm(err - d["base_vel_w"][:, k:, :2], axis=-1)
        after = {f"{s:g}s": float(err[:, int(round(s / dt))].max()) for s in (0.5, 1.0, 2.0, 5.0)}
        out[f"rho={rho:g}"] = after
        print(f"  rho {rho:5g}: " + "  ".join(f"{key} {v:.3f}" for key, v in after.items()))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data")
    ap.add_argument("--json", help="write all numbers here")
    ap.add_argument("--no-grid", action="store_true", help="skip the sensitivity grid")
    ap.add_argument("--robot", default=None, help="the robot of a dataset that records none "
                    "(older datasets; default hyq)")  # fmt: skip
    args = ap.parse_args()

    manifest = data.load_manifest(args.data)
    if "robot" in manifest or args.robot is None:
        robot = dataset.robot_of_manifest(manifest, args.data)
    else:
        robot = robots.load(args.robot)
    d = load_rollouts(args.data)
    sel = d["valid"].astype(bool)
    n_all = sel.size
    d = {k: v[sel] for k, v in d.items() if hasattr(v, "shape") and v.shape[:1] == sel.shape} | {
        "t": d["t"]
    }
    dt = float(np.median(np.diff(d["t"])))
    d["contact_true"] = d["contact_true"].astype(bool)
    d["slip_label"] = d["slip_label"].astype(bool)
    d["rot"] = np.asarray(rotations.quat_to_mat(d["base_quat_w"].astype(np.float64)))
    gait = np.where(d["stance_planned"].mean(axis=(1, 2)) * 4 < 3, "trot", "crawl")
    ice = ((d["foot_mu"] < ICE_MU) & d["contact_true"]).any(axis=(1, 2))
    n = gait.size
    groups = {
        "gait": {"pooled": np.ones(n, bool), "crawl": gait == "crawl", "trot": gait == "trot"},
        "ice": {"all": np.ones(n, bool), "ice": ice, "no_ice": ~ice},
    }
    t0 = time.perf_counter()
    contacts = {"estimated": estimated_contact(robot, d), "true": d["contact_true"]}
    t_contact = time.perf_counter() - t0
    est_c = contacts["estimated"]
    agree = float((est_c == d["contact_true"]).mean())
    print(
        f"{args.data}: {n}/{n_all} valid rollouts ({(gait == 'crawl').sum()} crawl, "
        f"{(gait == 'trot').sum()} trot; {ice.sum()} with ice), {d['t'].size} samples each, "
        f"slip share of true contact {d['slip_label'][d['contact_true']].mean():.3f}; "
        f"estimated contact agrees with the truth on {agree:.3f} of leg-samples"
    )

    inputs = {
        c: estimate.inputs_from_log(
            d["t"],
            d["imu_gyro_b"],
            d["imu_acc_b"],
            d["gravity_b"],
            d["foot_pos_b"],
            d["foot_vel_b"],
            contacts[c],
            dtype=jnp.float64,
        )
        for c in contacts
    }
    pos_c, vel_c = contact_point_kinematics(
        robot, d["q"], d["qd"], d["foot_pos_b"], d["foot_vel_b"], d["gravity_b"]
    )
    for c in contacts:
        inputs[f"{c}, contact point"] = inputs[c]._replace(
            foot_pos_b=jnp.asarray(pos_c), foot_vel_b=jnp.asarray(vel_c)
        )
    report = {
        "dataset": args.data,
        "robot": robot.ref,
        "rollouts_valid": int(n),
        "crawl": int((gait == "crawl").sum()),
        "trot": int((gait == "trot").sum()),
        "with_ice": int(ice.sum()),
        "contact_agreement": agree,
        "versions": {"jax": jax.__version__, "numpy": np.__version__},
        "date": time.strftime("%Y-%m-%d"),
    }
    defaults = estimate.default_params()
    print(f"\ndefaults {dict(defaults._asdict())}")
    print("AUC / best F1 of the slip speed, LPF 20 Hz (raw: unfiltered); RMSE [m/s]")
    print(f"{'contact':24s} {'pooled':>13s} {'crawl':>13s} {'trot':>13s}  {'raw pooled':>13s}"
          f" {'raw crawl':>13s} {'raw trot':>13s}  RMSE filter all/ice/no ice"
          "  leg odometry all/ice/no ice")  # fmt: skip
    for c, u in inputs.items():
        t0 = time.perf_counter()
        res = evaluate(d, u, defaults, groups, dt)
        t_run = time.perf_counter() - t0
        lo = np.asarray(
            jax.jit(jax.vmap(estimate.leg_odometry))(
                u.foot_pos_b, u.foot_vel_b, u.imu_gyro_b, u.contact
            )
        )
        for name, g in groups["ice"].items():
            res[f"leg_odometry_rmse_{name}_mps"] = horizontal_rmse(lo, d["rot"], d["base_vel_w"], g)
        report[f"defaults_{c}"] = res
        sep = " ".join(
            f"{res[g]['auc' + r]:.3f} / {res[g]['f1' + r]:.3f}" if g in res else "    n/a      "
            for r in ("", "_raw")
            for g in ("pooled", "crawl", "trot")
        )
        parts = ("all", "ice", "no_ice")
        rm = " / ".join(f"{res[f'rmse_{k}_mps']:.4f}" for k in parts)
        lo_rm = " / ".join(f"{res[f'leg_odometry_rmse_{k}_mps']:.4f}" for k in parts)
        print(f"{c:24s} {sep}  {rm}  {lo_rm}  ({t_run:.1f} s)")
    print(f"(contact estimate {t_contact:.1f} s)")

    if not args.no_grid:
        grid = [
            ("sigma_leg", (0.01, 0.015, 0.03, 0.06, 0.1)),
            ("sigma_acc", (0.002, 0.006, 0.02, 0.06, 0.2)),
            ("gate", (estimate.LSE_GATE, 16.0, 32.0, 64.0)),
            ("restore_weight", (0.0, 0.01, 0.1, 0.3, 1.0)),
            ("sigma_bias", (0.0, 3e-4, 1e-3, 3e-3, 1e-2)),
        ]
        combos = [  # a few joint changes
            {"gate": estimate.LSE_GATE, "restore_weight": 1.0},  # bloesch/LSE's rule
            {"sigma_bias": 1e-3, "sigma_acc": 0.004},
            {"sigma_bias": 1e-3, "gate": estimate.LSE_GATE},
            {"sigma_bias": 1e-3, "sigma_leg": 0.04, "sigma_acc": 0.008},
        ]
        grid += [("+".join(f"{k}={v:g}" for k, v in c.items()), (c,)) for c in combos]
        print("\nsensitivity (estimated contact; one parameter changed, others default)")
        print(f"{'param':15s} {'value':>8s}  pooled AUC / F1   crawl F1  trot F1   raw: crawl F1"
              "  trot F1   RMSE all / ice / no ice")  # fmt: skip
        rows = []
        for name, values in grid:
            for value in values:
                change = value if isinstance(value, dict) else {name: value}
                p = defaults._replace(**{k: jnp.asarray(v) for k, v in change.items()})
                res = evaluate(d, inputs["estimated"], p, groups, dt)
                rows.append({"change": change} | res)
                label = f"{name:15s} {value:8.4g}" if not isinstance(value, dict) else f"{name:24s}"
                print(
                    f"{label}  "
                    f"{res['pooled']['auc']:.3f} / {res['pooled']['f1']:.3f}"
                    f"     {res.get('crawl', {}).get('f1', float('nan')):.3f}    "
                    f"{res.get('trot', {}).get('f1', float('nan')):.3f}        "
                    f"{res.get('crawl', {}).get('f1_raw', float('nan')):.3f}    "
                    f"{res.get('trot', {}).get('f1_raw', float('nan')):.3f}    "
                    f"{res['rmse_all_mps']:.4f} / {res['rmse_ice_mps']:.4f} / "
                    f"{res['rmse_no_ice_mps']:.4f}",
                    flush=True,
                )
        report["sensitivity_estimated_contact"] = rows
    report["cutoff_sweep"] = cutoff_sweep(d, inputs["estimated"], defaults, groups, dt)
    report["kick_recovery_estimated_contact"] = kick_recovery(d, inputs["estimated"], defaults)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
