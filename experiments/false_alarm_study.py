"""Candidate fixes for the estimator's false alarms, prototyped in float64 (issue 21, study).

Not the library's detector: a float64 copy of the SPEC §11 filter (3-state velocity, no
bias state: every config here has σ_bias = 0) whose update and slip signal can be
varied, run on two datasets — TUNE (chooses each variant's operating point) and HELDOUT
(reports it). The baseline variant reproduces the library's slip speed (checked against
``estimator.signals_fn`` in float64 on the first rollouts, printed). The flag rule is the
library's (``estimator.flags_fn``: θ_on, hysteresis h θ_on, debounce D, gated by the
torque-estimated contact), the metrics the library's (``metrics.detection_metrics``,
SPEC §9 with early detections), per gait over true stance.

Variants (filter parameters σ_acc, σ_leg, γ, ρ, cut-off, h from CONFIG):

* ``baseline``: the library's filter; leg i's signal is its innovation against the
  prediction, y_i = z_i − v⁻.
* ``loo_signal``: the same filter; leg i's signal is z_i − v_{−i}, v_{−i} the estimate
  updated by the *other* gated legs only (leave-one-out: is leg i consistent with the
  others' consensus and the IMU, rather than with the pooled estimate it helped pull?).
* ``loo_bank``: leave-one-out over time: four more filters, filter j never using leg j;
  leg j's signal is z_j − v⁻ of filter j, so leg j cannot have pulled the estimate it
  is tested against at any earlier step either (``loo_signal`` only drops leg i's
  current measurement, which y_i = z_i − v⁻ never held).
* ``loo_gate``: leave-one-out for the gate too: leg i enters the update only if its
  distance to v_{−i} (covariance P_{−i} + R) is below γ; signal as ``loo_signal``.
* ``robust``: a re-weighted update that one slipping foot cannot pull: a first update
  with the gate, then the residuals against that estimate re-weighted (Cauchy,
  w_i = α_i / (1 + d_i⁺ / γ)) for the final update; signal y_i as in the baseline.
* ``contact_prob``: contact as a probability instead of the hard F_min cut, from the
  torque GRF: p_i = clip((‖F_i‖ − F_min/2) / F_min, 0, 1) (0 below F_min/2, 1 above
  1.5 F_min, ½ at F_min); it weighs leg i in the update (w_i = p_i × gate) and its slip
  evidence (signal p_i ‖y_i,h‖); the flag's α stays p_i > ½, i.e. the hard cut.
* ``gate_half_fmin``: the baseline filter and signal; the flag's contact gate is
  ‖F_i‖ > F_min / 2 instead of F_min (what a contact probability with a lower flag
  cut-off does for the short touchdown / lift-off slips the F_min cut hides).
* ``gate_planned``: the same with the gate (‖F_i‖ > F_min) ∨ planned stance
  (``stance_planned``, the gait schedule a robot's controller knows): how much the
  optional ``stance_planned`` input could add.
* ``touchdown_ramp``: the baseline's signal times min(1, t since the estimated
  touchdown / 20 ms): a contact confidence from timing (what the analysis found in
  trot: touchdown transients of the foot, true speed just under the label threshold).

Operating points, chosen on TUNE over θ_on × D (one θ for all legs and both gaits):

* ``f1``: best pooled sample F1 (what the tuner optimises today);
* ``target``: the event-level criterion (what an event-level loss term would optimise):
  least Σ_gait [max(0, 0.95 − event recall)/0.05 + max(0, FA/stance-min − 1)], ties by F1;
* ``per_gait``: the same criterion per gait, one (θ, D) for each (a per-gait config).

Writes ``OUT/study.json`` (every variant × point × gait on both sets, the chosen points,
the baseline check) and prints the tables.

  python experiments/false_alarm_study.py CONFIG TUNE HELDOUT [--out DIR]
"""

import argparse
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxslip import data, estimate
from jaxslip.detect import core, estimator, metrics, runtime, signals
from jaxslip.estimate._filter import _inv_sym3
from jaxslip.model import contact as contact_model
from jaxslip.tune import dataset, evaluate
from jaxslip.tune import loss as loss_mod
from jaxslip.tune.tuner import to_float64

VARIANTS = (
    "baseline",
    "loo_signal",
    "loo_gate",
    "loo_bank",
    "robust",
    "contact_prob",
    "gate_half_fmin",
    "gate_planned",
    "touchdown_ramp",
)
RAMP_S = 0.020  # touchdown_ramp: evidence ramps up over this long after estimated touchdown
THRESHOLDS = tuple(np.round(np.arange(0.040, 0.1001, 0.005), 4))
DEBOUNCE_S = (0.0, 0.002, 0.004, 0.006)
INPUTS = ("foot_pos_b", "foot_vel_b", "imu_gyro_b", "imu_acc_b", "gravity_b", "q", "qd", "tau")
GAITS = ("all", "crawl", "trot")


def _cross(a, b):
    return jnp.cross(a, b)


_inv = jax.vmap(_inv_sym3)  # (L, 3, 3) closed-form inverses, as the library's filter


def _skew(x):
    z = jnp.zeros_like(x[0])
    return jnp.array([[z, -x[2], x[1]], [x[2], z, -x[0]], [-x[1], x[0], z]])


def _hard_weights(d, alpha, gate, rho):
    """The library's hard gate with LSE's restoration (``_filter._weights``)."""
    in_contact = alpha > 0
    passed = (d < gate).astype(d.dtype)
    best = jax.nn.one_hot(jnp.argmin(jnp.where(in_contact, d, jnp.inf)), 4, dtype=d.dtype)
    best = best * jnp.any(in_contact).astype(d.dtype)
    gated = alpha * passed
    return gated + rho * jnp.prod(1.0 - gated) * alpha * best


def _update(v_pred, p, y, w, r):
    """Information-form fused update (``_filter.step``): (v, P, A)."""
    eye = jnp.eye(3, dtype=v_pred.dtype)
    a = _inv_sym3(jnp.sum(w) * p + r * eye)
    pa = p @ a
    v = v_pred + pa @ jnp.sum(w[:, None] * y, axis=0)
    return v, r * 0.5 * (pa + pa.T)


def _loo(v_pred, p, y, w, r):
    """Per leg i: the estimate updated by the other legs only, and its covariance."""

    def one(i):
        wi = w.at[i].set(0.0)
        return _update(v_pred, p, y, wi, r)

    return jax.vmap(one)(jnp.arange(4))  # (4, 3), (4, 3, 3)


def step(variant: str, fp, state, u):
    """One predict + update of the variant filter; returns (state, (signal (4,), v (3,)))."""
    v, p = state
    dt, gyro, acc, grav, pos, vel, alpha, prob = u
    eye = jnp.eye(3, dtype=v.dtype)
    r = fp.sigma_leg**2
    v_pred = v + dt * (acc - _cross(gyro, v) + estimate.GRAVITY_MPS2 * grav)
    f = eye - dt * _skew(gyro)
    p = f @ p @ f.T + (fp.sigma_acc**2 * dt) * eye
    p = 0.5 * (p + p.T)
    z = estimate.leg_velocities_b(pos, vel, gyro)
    y = z - v_pred
    s_inv = _inv_sym3(p + r * eye)
    d = jnp.einsum("li,ij,lj->l", y, s_inv, y)
    a_in = prob if variant == "contact_prob" else alpha
    w = _hard_weights(d, a_in, fp.gate, fp.restore_weight)
    signal_vec = y
    if variant in ("loo_signal", "loo_gate"):
        if variant == "loo_gate":  # gate each leg against the others' consensus
            v_o, p_o = _loo(v_pred, p, y, alpha * (d < fp.gate), r)
            e = z - v_o
            d_o = jnp.einsum("li,lij,lj->l", e, _inv(p_o + r * eye), e)
            w = _hard_weights(d_o, alpha, fp.gate, fp.restore_weight)
        v_o, _ = _loo(v_pred, p, y, w, r)
        signal_vec = z - v_o
    if variant == "robust":
        v1, p1 = _update(v_pred, p, y, w, r)
        e = z - v1
        d1 = jnp.einsum("li,ij,lj->l", e, _inv_sym3(p1 + r * eye), e)
        w = alpha / (1.0 + d1 / fp.gate)
    v_new, p_new = _update(v_pred, p, y, w, r)
    speed = estimate.slip_speed(signal_vec, grav)
    if variant == "contact_prob":
        speed = prob * speed
    return (v_new, p_new), (speed, v_new)


def run_variant(variant, cfg, b64, force_norm):
    """Slip speed (N, T, 4, low-passed as the detector does) and base velocity (N, T, 3)."""
    prm = cfg.params
    fp = estimator.filter_params(prm)
    cutoff = float(prm.lowpass_cutoff_hz)
    f_min = cfg.contact_f_min

    def one(log, fnorm):
        inp = estimate.inputs_from_log(b64.t, log["imu_gyro_b"], log["imu_acc_b"],
                                       log["gravity_b"], log["foot_pos_b"], log["foot_vel_b"],
                                       log["contact"], dtype=jnp.float64)  # fmt: skip
        prob = jnp.clip((fnorm - 0.5 * f_min) / f_min, 0.0, 1.0)
        xs = (inp.dt, inp.imu_gyro_b, inp.imu_acc_b, inp.gravity_b, inp.foot_pos_b,
              inp.foot_vel_b, inp.contact, prob)  # fmt: skip
        state0 = (jnp.zeros(3), jnp.eye(3) * estimate.INIT_VEL_STD_MPS**2)
        if variant == "loo_bank":  # leg j's signal from a filter that never uses leg j
            cols = []
            for j in range(4):
                keep = 1.0 - jax.nn.one_hot(j, 4, dtype=prob.dtype)
                xs_j = (*xs[:6], xs[6] * keep, xs[7] * keep)
                _, (sp, _) = lax.scan(lambda c, x: step("baseline", fp, c, x), state0, xs_j)
                cols.append(sp[:, j])
            _, (_, v) = lax.scan(lambda c, x: step("baseline", fp, c, x), state0, xs)
            speed = jnp.stack(cols, axis=-1)
        else:
            _, (speed, v) = lax.scan(lambda c, x: step(variant, fp, c, x), state0, xs)
        gain = signals.lowpass_gain(inp.dt, cutoff).at[0].set(1.0)

        def lp(y, xa):
            y = signals.lowpass_update(y, xa[0], xa[1])
            return y, y

        _, speed = lax.scan(lp, jnp.zeros(4), (speed, gain))
        return speed, v

    if variant in ("gate_half_fmin", "gate_planned"):  # the baseline filter, another gate
        variant = "baseline"
    ramp = variant == "touchdown_ramp"
    if ramp:  # the baseline filter; the ramp applies to its signal
        variant = "baseline"
    with jax.enable_x64(True):
        fn = jax.jit(jax.vmap(one))
        log = {k: jnp.asarray(v) for k, v in b64.log.items()}
        out = [fn({k: v[i : i + 8] for k, v in log.items()}, jnp.asarray(force_norm[i : i + 8]))
               for i in range(0, b64.label.shape[0], 8)]  # fmt: skip
        speed, vel = (np.concatenate([np.asarray(o[j]) for o in out]) for j in range(2))
    if ramp:
        speed = speed * touchdown_ramp(np.asarray(b64.log["contact"], bool), b64.t)
    return speed, vel


def touchdown_ramp(contact, t):
    """(N, T, 4) min(1, time since the estimated contact's touchdown / ``RAMP_S``)."""
    idx = np.arange(contact.shape[1])[None, :, None]
    rise = contact & ~np.concatenate([np.zeros_like(contact[:, :1]), contact[:, :-1]], 1)
    last = np.maximum.accumulate(np.where(rise, idx, 0), axis=1)
    dt = float(t[1] - t[0])
    return np.where(contact, np.minimum(1.0, (idx - last) * dt / RAMP_S), 0.0)


def load(path, f_min):
    loaded = dataset.load(path, INPUTS, "estimated", f_min,
                          (*evaluate.TRUTH_KEYS, "stance_planned"))  # fmt: skip
    b = loaded.batch
    force = []
    fn = jax.jit(contact_model.estimate_contact, static_argnames=("robot", "f_min"))
    for i in range(0, b.label.shape[0], 4):
        s = slice(i, i + 4)
        f_b, _ = fn(loaded.robot, b.log["q"][s], b.log["qd"][s], b.log["tau"][s],
                    b.log["gravity_b"][s], f_min=float(f_min))  # fmt: skip
        force.append(np.linalg.norm(np.asarray(f_b, np.float64), axis=-1))
    force = np.concatenate(force)
    assert np.array_equal(force > f_min, b.log["contact"]), "contact estimate differs"
    return loaded, to_float64(b), force


def gait_masks(gait):
    return np.stack([np.ones(len(gait), bool), gait == "crawl", gait == "trot"])


@jax.jit
def _flags(speed, contact, dts, on, hyst, dur):
    """The library's rule (``estimator.flags_fn``) on (N, T, 4) slip speeds."""
    prm = estimator.Params(*(jnp.zeros(()),) * 6, jnp.full(4, on), hyst, dur)

    def one(c, s):
        return estimator.flags_fn(estimator.Signals(c, dts, s, None, None, None, None), prm)[0]

    return jax.vmap(one)(contact, speed)


@jax.jit(static_argnames=("dt",))
def _stream_counts(flags, label, stance, dt):
    """The library's per-stream SPEC §9 counts (``metrics._stream_counts``), (N, 4[, T])."""

    def one(p, lab, st):
        return metrics._stream_counts(p, lab, st, dt, metrics.MERGE_GAP_S, metrics.MIN_DURATION_S)

    c = jax.vmap(jax.vmap(one, in_axes=(1, 1, 1)))(flags, label, stance)
    return c._replace(flagged_fraction=None)


def pooled(c, sel):
    """SPEC §9 pooled metrics of the rollouts ``sel`` from per-stream counts.

    The same sums, ratios and pooled latency percentiles as ``metrics._summarise`` (numpy's
    linear percentile is jnp's), computed once per point for every gait.
    """
    tp, fp, fn = (float(np.sum(np.asarray(x)[sel])) for x in (c.tp, c.fp, c.fn))
    n_ev, n_det = (
        float(np.sum(np.asarray(c.n_events)[sel])),
        float(np.sum(np.asarray(c.n_detected)[sel])),
    )
    fa, out_s = (
        float(np.sum(np.asarray(c.false_alarms)[sel])),
        float(np.sum(np.asarray(c.stance_outside_s)[sel])),
    )
    lat = np.asarray(c.latency_s)[sel]
    lat = lat[np.isfinite(lat)]
    ratio = lambda a, b: a / b if b > 0 else None  # noqa: E731
    return {"f1": ratio(2 * tp, 2 * tp + fp + fn), "event_recall": ratio(n_det, n_ev),
            "false_alarms_per_min": ratio(fa, out_s / 60.0),
            "latency_ms_median": float(1e3 * np.median(lat)) if lat.size else None,
            "precision": ratio(tp, tp + fp), "recall": ratio(tp, tp + fn),
            "n_events": int(n_ev)}  # fmt: skip


def grid_metrics(speed, b64, gait, hyst, gate=None):
    """Pooled SPEC §9 metrics per gait (3) for every (θ, D) point.

    ``gate``: (N, T, 4) the flag's contact input (default: the torque-estimated contact).
    """
    gate = b64.log["contact"] if gate is None else gate
    dt = float(b64.t[1] - b64.t[0])
    masks = gait_masks(gait)
    label, stance = jnp.asarray(b64.label), jnp.asarray(b64.stance)
    rows = []
    for on in THRESHOLDS:
        for dur in DEBOUNCE_S:
            with jax.enable_x64(True):  # the rule in float64, as the runtime runs it
                dts = jnp.diff(jnp.asarray(b64.t), prepend=b64.t[0])
                flags = _flags(jnp.asarray(speed), jnp.asarray(gate), dts,
                               float(on), float(hyst), float(dur))  # fmt: skip
                flags = np.asarray(flags)
            c = jax.device_get(_stream_counts(flags, label, stance, dt))
            for g, name in enumerate(GAITS):
                rows.append({"threshold_mps": float(on), "min_duration_s": dur,
                             "gait": name, **pooled(c, masks[g])})  # fmt: skip
    return rows


def check_against_library(speed, b64, gait, hyst, on, dur):
    """``pooled`` against ``evaluate.flag_metrics`` (the library's path) at one point."""
    dt = float(b64.t[1] - b64.t[0])
    with jax.enable_x64(True):
        dts = jnp.diff(jnp.asarray(b64.t), prepend=b64.t[0])
        flags = np.asarray(_flags(jnp.asarray(speed), jnp.asarray(b64.log["contact"]), dts,
                                  float(on), float(hyst), float(dur)))  # fmt: skip
    c = jax.device_get(_stream_counts(flags, jnp.asarray(b64.label), jnp.asarray(b64.stance), dt))
    worst = 0.0
    for sel in gait_masks(gait):
        mine = pooled(c, sel)
        lib = evaluate.flag_metrics(flags[sel], dataset.take(b64, np.nonzero(sel)[0]))
        for k in ("f1", "event_recall", "false_alarms_per_min", "latency_ms_median"):
            worst = max(worst, abs(mine[k] - lib[k]) / max(1e-9, abs(lib[k])))
    return worst


def target_cost(by_gait, gaits=("crawl", "trot")):
    c = 0.0
    for g in gaits:
        r = by_gait[g]
        c += max(0.0, 0.95 - (r["event_recall"] or 0.0)) / 0.05
        c += max(0.0, (r["false_alarms_per_min"] or 0.0) - 1.0)
    return c


def choose(rows):
    """The ``f1`` and ``target`` points of a variant's TUNE grid (module docstring)."""
    points = {}
    for r in rows:
        points.setdefault((r["threshold_mps"], r["min_duration_s"]), {})[r["gait"]] = r
    f1 = max(points, key=lambda k: points[k]["all"]["f1"] or 0.0)
    target = min(points, key=lambda k: (round(target_cost(points[k]), 9),
                                        -(points[k]["all"]["f1"] or 0.0)))  # fmt: skip
    per_gait = {g: min(points, key=lambda k, g=g: (round(target_cost(points[k], (g,)), 9),
                                                   -(points[k][g]["f1"] or 0.0)))
                for g in ("crawl", "trot")}  # fmt: skip
    return {"f1": f1, "target": target}, per_gait


def pick(rows, on, dur):
    """The rows of one grid point, by gait."""
    return {r["gait"]: r for r in rows if r["threshold_mps"] == on and r["min_duration_s"] == dur}


def rmse(v_b, truth):
    return evaluate.horizontal_rmse(v_b, truth)


def main():
    global DEBOUNCE_S, THRESHOLDS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("tune")
    ap.add_argument("heldout")
    ap.add_argument("--out", default="experiments/results/false_alarms")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--max-rollouts", type=int, help="first N valid rollouts (smoke tests)")
    ap.add_argument("--tag", default="", help="suffix of the output file name")
    ap.add_argument(
        "--debounce",
        help=f"comma list of debounce values D [s] (default: {','.join(map(str, DEBOUNCE_S))})",
    )
    ap.add_argument("--thresholds", help="comma list of θ_on values [m/s]")
    args = ap.parse_args()
    if args.debounce:
        DEBOUNCE_S = tuple(float(x) for x in args.debounce.split(","))
    if args.thresholds:
        THRESHOLDS = tuple(float(x) for x in args.thresholds.split(","))
    cfg = runtime.load_config(args.config)
    assert float(cfg.params.sigma_bias) == 0.0, "the prototype has no bias state"
    hyst = float(cfg.params.hysteresis)
    sets = {}
    for name, path in (("tune", args.tune), ("heldout", args.heldout)):
        loaded, b64, force = load(path, cfg.contact_f_min)
        if args.max_rollouts:
            keep = slice(0, args.max_rollouts)
            loaded = loaded._replace(
                factors={k: v[keep] for k, v in loaded.factors.items()},
                extra={k: v[keep] for k, v in loaded.extra.items()},
            )
            b64, force = dataset.take(b64, keep), force[keep]
        sets[name] = (loaded, b64, force)
    # the baseline prototype against the library's detector signals (float64)
    loaded, b64, force = sets["heldout"]
    few = dataset.take(b64, slice(0, 4))
    with jax.enable_x64(True):
        lib = jax.jit(loss_mod.signals, static_argnums=0)(
            cfg.det, few, core.astype(cfg.params, jnp.float64)
        )
    mine, _ = run_variant("baseline", cfg, few, force[:4])
    check = float(np.max(np.abs(np.asarray(lib.slip_speed) - mine)))
    print(f"baseline prototype vs library slip speed (4 held-out rollouts): max |diff| {check:.2e}")
    speed, _ = run_variant("baseline", cfg, b64, force)
    on = float(np.round(np.mean(cfg.params.threshold_mps), 4))
    metric_check = check_against_library(speed, b64, loaded.factors["gait"], hyst, on, 0.0)
    print(
        f"pooled metrics vs evaluate.flag_metrics (held-out, θ {on}): max rel diff "
        f"{metric_check:.1e}"
    )
    result = {"config": args.config, "params": core.as_floats(cfg.det, cfg.params),
              "baseline_check_max_abs_diff_mps": check,
              "metrics_check_max_rel_diff": metric_check,
              "grid": {"threshold_mps": list(map(float, THRESHOLDS)),
                       "min_duration_s": list(DEBOUNCE_S)},
              "data": {}, "variants": {}, "versions": data.versions(),
              "device": data.device_info()}  # fmt: skip
    for name, (loaded, _, _) in sets.items():
        m, g = loaded.manifest, loaded.factors["gait"]
        result["data"][name] = {"path": getattr(args, name), "seed": m.get("seed"),
                                "rollouts": m.get("rollouts"), "valid": int(len(g)),
                                "crawl": int(np.sum(g == "crawl")),
                                "trot": int(np.sum(g == "trot"))}  # fmt: skip
    for variant in args.variants.split(","):
        assert variant in VARIANTS, f"unknown variant {variant!r}"
        t0 = time.perf_counter()
        out = {}
        for name, (loaded, b64, force) in sets.items():
            speed, vel = run_variant(variant, cfg, b64, force)
            gate = None
            if variant == "gate_half_fmin":
                gate = force > 0.5 * cfg.contact_f_min
            elif variant == "gate_planned":
                gate = np.asarray(b64.log["contact"]) | np.asarray(loaded.extra["stance_planned"])
            out[name] = {"rows": grid_metrics(speed, b64, loaded.factors["gait"], hyst, gate),
                         "base_vel_rmse_mps": rmse(vel, loaded.extra)}  # fmt: skip
        chosen, per_gait = choose(out["tune"]["rows"])
        out["chosen"] = {}
        out["per_gait"] = {}
        for g, (on, dur) in per_gait.items():
            out["per_gait"][g] = {"threshold_mps": on, "min_duration_s": dur,
                                  "tune": pick(out["tune"]["rows"], on, dur)[g],
                                  "heldout": pick(out["heldout"]["rows"], on, dur)[g]}  # fmt: skip
        for rule, (on, dur) in chosen.items():
            out["chosen"][rule] = {"threshold_mps": on, "min_duration_s": dur,
                                   "tune": pick(out["tune"]["rows"], on, dur),
                                   "heldout": pick(out["heldout"]["rows"], on, dur)}  # fmt: skip
        out["seconds"] = time.perf_counter() - t0
        cells = "; ".join(
            f"{g} θ {c['threshold_mps']:.3f} D {c['min_duration_s'] * 1e3:.0f} ms F1 "
            f"{c['heldout']['f1']:.3f} rec {c['heldout']['event_recall']:.3f} FA "
            f"{c['heldout']['false_alarms_per_min']:.2f}"
            for g, c in out["per_gait"].items())  # fmt: skip
        print(f"{variant:12s} per-gait | held-out {cells}", flush=True)
        result["variants"][variant] = out
        for rule, c in out["chosen"].items():
            h = c["heldout"]
            cells = "; ".join(
                f"{g} F1 {h[g]['f1']:.3f} rec {h[g]['event_recall']:.3f} FA "
                f"{h[g]['false_alarms_per_min']:.2f} lat {h[g]['latency_ms_median']}"
                for g in GAITS)  # fmt: skip
            print(
                f"{variant:12s} {rule:6s} θ {c['threshold_mps']:.3f} D "
                f"{c['min_duration_s'] * 1e3:.0f} ms | held-out {cells} | "
                f"RMSE {out['heldout']['base_vel_rmse_mps']:.4f}",
                flush=True,
            )
        outdir = pathlib.Path(args.out)
        outdir.mkdir(parents=True, exist_ok=True)
        stem = pathlib.Path(args.config).stem + args.tag
        data.write_json(outdir / f"study_{stem}.json", result)


if __name__ == "__main__":
    main()
