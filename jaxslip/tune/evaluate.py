"""Evaluation of a detector config (or the Focchi baseline) on dataset rollouts (SPEC §9).

The hard thesis detector runs exactly as the runtime runs it
(``thesis.detect``, float64, absolute ε_v from the config or the per-rollout
percentile of ``--eps-v-mode percentile``), vmapped over rollouts. Metrics
are counted over true-stance samples against ``slip_label``
(``jaxslip.detect.metrics.detection_metrics``), pooled over rollouts and legs
and per leg.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip.detect import baseline, metrics, runtime, thesis
from jaxslip.errors import InputError
from jaxslip.tune.loss import Batch

LEGS = ("LF", "RF", "LH", "RH")
METRIC_KEYS = (
    "f1",
    "precision",
    "recall",
    "event_recall",
    "latency_ms_median",
    "latency_ms_p95",
    "false_alarms_per_min",
)


def _detect_all(batch: Batch, params: thesis.DetectorParams, mode: str):
    def one(pos, vel, pos_des, vel_des, contact):
        return thesis.detect(
            pos, vel, pos_des, vel_des, contact, batch.t, params, form="hard", eps_v_mode=mode
        )

    return jax.vmap(one)(*batch[1:6])


_detect_all_jit = jax.jit(_detect_all, static_argnames=("mode",))


def config_flags(config: runtime.Config, batch: Batch, eps_v_mode: str = "config") -> np.ndarray:
    """Hard flags of a config on every rollout, as ``runtime.detect_log`` computes them.

    Args:
      config: detector config.
      batch: rollouts (``Batch``; ``contact`` is the detector input).
      eps_v_mode: ``"config"`` (absolute ε_v) or ``"percentile"`` (the config's
        percentile of each rollout's own stance ΔV̄, thesis offline way).

    Returns:
      (N, T, 4) bool.
    """
    if eps_v_mode not in runtime.EPS_V_MODES:
        raise InputError("--eps-v-mode", None, f"must be one of {runtime.EPS_V_MODES}")
    mode = "absolute" if eps_v_mode == "config" else "percentile"
    with jax.enable_x64(True):
        b64 = Batch(
            np.asarray(batch.t, np.float64),
            *(np.asarray(x, np.float64) for x in batch[1:5]),
            np.asarray(batch.contact, bool),
            batch.stance,
            batch.label,
        )
        out = _detect_all_jit(b64, config.to_params(np.float64), mode=mode)
        return np.asarray(out.slip)


def _clean(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def metrics_dict(m: metrics.Metrics, index=None) -> dict:
    """SPEC §9 metrics as JSON-ready floats (None where undefined).

    Args:
      m: ``Metrics`` (pooled, or per leg with ``index`` the leg).
      index: leg index into (4,) fields, or None for () fields.
    """
    get = (lambda v: v) if index is None else (lambda v: v[index])
    return {
        "f1": _clean(get(m.f1)),
        "precision": _clean(get(m.precision)),
        "recall": _clean(get(m.recall)),
        "event_recall": _clean(get(m.event_recall)),
        "latency_ms_median": _clean(1e3 * get(m.latency_median_s)),
        "latency_ms_p95": _clean(1e3 * get(m.latency_p95_s)),
        "false_alarms_per_min": _clean(get(m.false_alarms_per_stance_min)),
        "flagged_fraction": _clean(get(m.flagged_fraction)),
        "n_events": int(get(m.n_events)),
        "tp": int(get(m.tp)),
        "fp": int(get(m.fp)),
        "fn": int(get(m.fn)),
    }


def sample_interval(t: np.ndarray, source: str = "t") -> float:
    """The uniform sample interval of ``t`` [s]; InputError if not uniform."""
    dt = np.diff(np.asarray(t, np.float64))
    if dt.size == 0 or not np.allclose(dt, dt[0], rtol=1e-6, atol=1e-9):
        raise InputError(source, "t", "metrics need uniformly sampled time stamps")
    return float(dt[0])


def flag_metrics(flags: np.ndarray, batch: Batch) -> dict:
    """SPEC §9 metrics of (N, T, 4) flags on a batch: pooled at top level, ``per_leg`` by name."""
    dt = sample_interval(batch.t)
    per_leg, pooled = jax.jit(metrics.detection_metrics, static_argnums=(3,))(
        jnp.asarray(flags), jnp.asarray(batch.label), jnp.asarray(batch.stance), dt
    )
    out = metrics_dict(pooled)
    out["per_leg"] = {leg: metrics_dict(per_leg, i) for i, leg in enumerate(LEGS)}
    return out


def evaluate_config(config: runtime.Config, batch: Batch, eps_v_mode: str = "config") -> dict:
    """SPEC §9 metrics of a config on rollouts (``config_flags`` + ``flag_metrics``)."""
    return flag_metrics(config_flags(config, batch, eps_v_mode), batch)


def baseline_flags(extra: dict, batch: Batch, rule: str, eps: float) -> np.ndarray:
    """Flags of the Focchi baseline (SPEC §5) on every rollout.

    Args:
      extra: (N, T, ...) arrays ``imu_gyro_b``, ``imu_acc_b``, ``base_quat_w``
        and ``base_vel_w`` (multi-leg rule: orientation estimate = simulator
        orientation, integrator started at the true initial velocity).
      batch: the rollouts (``foot_*_b``, ``contact``).
      rule: ``"one_leg"`` (median rule; no flags where < 3 legs stand, e.g.
        in trot) or ``"multi_leg"`` (world-frame foot speed).
      eps: threshold ε [m/s].

    Returns:
      (N, T, 4) bool.
    """
    contact = jnp.asarray(batch.contact)
    if rule == "one_leg":
        out = jax.jit(baseline.one_leg_median)(jnp.asarray(batch.foot_vel_b), contact, eps)
        return np.asarray(out.slip)
    if rule != "multi_leg":
        raise ValueError(f"unknown baseline rule {rule!r}")
    t = jnp.asarray(batch.t, jnp.float32)

    def one(pos, vel, c, gyro, acc, quat, v0):
        rot = baseline.quat_to_rotmat(quat)
        return baseline.multi_leg_world(pos, vel, c, gyro, acc, rot, t, eps, vel0_w=v0).slip

    run = jax.jit(jax.vmap(one))
    return np.asarray(
        run(
            jnp.asarray(batch.foot_pos_b),
            jnp.asarray(batch.foot_vel_b),
            contact,
            jnp.asarray(extra["imu_gyro_b"]),
            jnp.asarray(extra["imu_acc_b"]),
            jnp.asarray(extra["base_quat_w"]),
            jnp.asarray(extra["base_vel_w"][:, 0]),
        )
    )
