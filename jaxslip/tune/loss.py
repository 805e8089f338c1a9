"""Batches of rollouts, calibrated thresholds, soft flags and losses for tuning.

The tuner fits the thesis detector (SPEC §4) to ground-truth labels:

* signals: ΔV̄ (eq. 4.2.3) and ΔP (eq. 4.2.6), low-pass filtered (SPEC §10),
  per rollout and leg, with ``jaxslip.detect.thesis.leg_signals``;
* ε_v (eq. 4.2.5): per leg, the p-th percentile of the filtered stance ΔV̄
  pooled over all rollouts of the batch (``thesis.masked_percentile``; this is
  the calibration that the exported absolute ε_v comes from);
* soft flags: β = α · σ((ΔV̄ − ε_v)/T_v) · σ((ΔP − ε_p)/T_p), the soft form
  of eq. 4.2.4/4.2.9. ``thesis.detect_leg(form="soft")`` uses one temperature
  for both comparisons, but ΔV̄ is dimensionless (O(1)) and ΔP is in metres
  (O(0.01)), so one T is either too sharp for one or too soft for the other.
  Here T_v = T s_v and T_p = T s_p with fixed data scales s_v, s_p
  (``signal_scales``); at s_v = s_p = 1 it is exactly the thesis soft form, and
  as T → 0 it tends to the hard flags (tested);
* losses over stance samples (true contact), where positives are rare
  (slips are a few % of stance samples): soft-F1 (1 − 2 Σ sy / (Σ s + Σ y)) or
  class-weighted binary cross-entropy (positive weight n_neg / n_pos).

Arrays: N rollouts, T samples, 4 legs (LF, RF, LH, RH).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxslip.detect import thesis
from jaxslip.tune.params import Tunable

LOSSES = ("soft_f1", "weighted_ce")
_EPS = 1e-6


class Batch(NamedTuple):
    """Rollouts for tuning or evaluation (foot states in B, SPEC §10 names).

    Attributes:
      t: (T,) time stamps [s], common to all rollouts.
      foot_pos_b: (N, T, 4, 3) actual foot positions in B [m].
      foot_vel_b: (N, T, 4, 3) actual foot velocities in B [m/s].
      foot_pos_des_b: (N, T, 4, 3) desired foot positions in B [m].
      foot_vel_des_b: (N, T, 4, 3) desired foot velocities in B [m/s].
      contact: (N, T, 4) bool, the detector's contact input α (estimated from
        torques, SPEC §3, unless stated otherwise).
      stance: (N, T, 4) bool, the true contact: samples over which losses and
        metrics are counted (SPEC §9).
      label: (N, T, 4) bool ground-truth slip labels (SPEC §8).
    """

    t: jax.Array
    foot_pos_b: jax.Array
    foot_vel_b: jax.Array
    foot_pos_des_b: jax.Array
    foot_vel_des_b: jax.Array
    contact: jax.Array
    stance: jax.Array
    label: jax.Array


def take(batch: Batch, index) -> Batch:
    """The rollouts ``index`` (an index array or slice) of a batch."""
    return Batch(batch.t, *(x[index] for x in batch[1:]))


def detector_params(tunable: Tunable, eps_v: jax.Array, temperature=0.0) -> thesis.DetectorParams:
    """``DetectorParams`` (shared with hard, soft and runtime) from tuned values.

    Args:
      tunable: the tuned parameters.
      eps_v: (4,) absolute ε_v.
      temperature: () T of the thesis soft form.
    """
    dtype = jnp.result_type(tunable.margin_m)
    return thesis.DetectorParams(
        margin_m=tunable.margin_m,
        eps_v=jnp.asarray(eps_v, dtype),
        eps_v_percentile=tunable.eps_v_percentile,
        eps_p=tunable.eps_p,
        lowpass_cutoff_hz=tunable.lowpass_cutoff_hz,
        temperature=jnp.asarray(temperature, dtype),
    )


def signals(batch: Batch, tunable: Tunable) -> tuple[jax.Array, jax.Array]:
    """Filtered ΔV̄ (eq. 4.2.3) and ΔP (eq. 4.2.6) of every rollout and leg.

    Returns:
      (dv_bar, dp), each (N, T, 4); dp in metres.
    """
    params = detector_params(tunable, jnp.zeros(4))

    def one_leg(pos, vel, pos_des, vel_des):
        return thesis.leg_signals(pos, vel, pos_des, vel_des, batch.t, params)

    legs = jax.vmap(one_leg, in_axes=(1, 1, 1, 1), out_axes=1)  # (T, 4, 3) -> (T, 4)
    return jax.vmap(legs)(
        batch.foot_pos_b, batch.foot_vel_b, batch.foot_pos_des_b, batch.foot_vel_des_b
    )


def calibrate_eps_v(dv_bar: jax.Array, contact: jax.Array, percentile: jax.Array) -> jax.Array:
    """Per-leg ε_v: p-th percentile of stance ΔV̄ pooled over rollouts (eq. 4.2.5, SPEC §4).

    numpy's linear percentile (``thesis.masked_percentile``); differentiable in
    p and in ΔV̄.

    Args:
      dv_bar: (N, T, 4) filtered ΔV̄.
      contact: (N, T, 4) bool contact input α (the samples pooled).
      percentile: () p in (0, 100).

    Returns:
      (4,) ε_v per leg (``inf`` for a leg never in contact).
    """
    x = dv_bar.reshape(-1, 4)
    mask = jnp.asarray(contact, bool).reshape(-1, 4)
    return jax.vmap(thesis.masked_percentile, in_axes=(1, 1, None))(x, mask, percentile)


def signal_scales(dv_bar: jax.Array, dp: jax.Array, stance: jax.Array) -> jax.Array:
    """Data scales (s_v, s_p) that make one relative temperature fit both comparisons.

    The 90th percentile of stance ΔV̄ and of stance ΔP [m] (a robust
    "typical large value" of each signal).

    Returns:
      (2,) (s_v, s_p), constants for the soft flags (not differentiated).
    """
    mask = jnp.asarray(stance, bool).reshape(-1)
    s_v = thesis.masked_percentile(dv_bar.reshape(-1), mask, 90.0)
    s_p = thesis.masked_percentile(dp.reshape(-1), mask, 90.0)
    return jax.lax.stop_gradient(jnp.stack([s_v, jnp.maximum(s_p, 1e-4)]))


def soft_flags(
    dv_bar: jax.Array,
    dp: jax.Array,
    contact: jax.Array,
    eps_v: jax.Array,
    eps_p: jax.Array,
    temperature: jax.Array,
    scales: jax.Array,
) -> jax.Array:
    """Soft flags β = α σ((ΔV̄ − ε_v)/(T s_v)) σ((ΔP − ε_p)/(T s_p)) (eq. 4.2.4/4.2.9 relaxed).

    Args:
      dv_bar: (N, T, 4) filtered ΔV̄.
      dp: (N, T, 4) filtered ΔP [m].
      contact: (N, T, 4) contact α (bool or in [0, 1]).
      eps_v: (4,) ε_v per leg.
      eps_p: () ε_p [m].
      temperature: () relative temperature T (> 0).
      scales: (2,) (s_v, s_p) from ``signal_scales``.

    Returns:
      (N, T, 4) soft flags in [0, 1].
    """
    t_v, t_p = temperature * scales[0], temperature * scales[1]
    return (
        jnp.asarray(contact, dv_bar.dtype)
        * jax.nn.sigmoid((dv_bar - eps_v) / t_v)
        * jax.nn.sigmoid((dp - eps_p) / t_p)
    )


def soft_f1_loss(flags: jax.Array, label: jax.Array, stance: jax.Array) -> jax.Array:
    """1 − soft-F1 over stance samples: 1 − 2 Σ s y / (Σ s + Σ y) (s soft flag, y label).

    With hard flags it is exactly 1 − F1 (SPEC §9), so it weighs the rare
    positives as F1 does.
    """
    w = jnp.asarray(stance, flags.dtype)
    y = jnp.asarray(label, flags.dtype) * w
    s = flags * w
    return 1.0 - 2.0 * jnp.sum(s * y) / (jnp.sum(s) + jnp.sum(y) + _EPS)


def weighted_ce_loss(flags: jax.Array, label: jax.Array, stance: jax.Array) -> jax.Array:
    """Class-weighted binary cross-entropy over stance samples, positives weighted n_neg/n_pos.

    −(1/n) Σ [w y log s + (1 − y) log(1 − s)], n stance samples, w = n_neg / n_pos.
    """
    w = jnp.asarray(stance, flags.dtype)
    y = jnp.asarray(label, flags.dtype) * w
    n_pos = jnp.sum(y)
    n_neg = jnp.sum(w) - n_pos
    pos_weight = n_neg / jnp.maximum(n_pos, 1.0)
    s = jnp.clip(flags, _EPS, 1.0 - _EPS)
    ce = -(pos_weight * y * jnp.log(s) + (w - y) * jnp.log1p(-s))
    return jnp.sum(ce) / jnp.maximum(jnp.sum(w), 1.0)


def loss(
    tunable: Tunable,
    batch: Batch,
    temperature: jax.Array,
    scales: jax.Array,
    kind: str = "soft_f1",
) -> tuple[jax.Array, jax.Array]:
    """Tuning loss of parameters on a batch (ε_v calibrated on the batch itself).

    Args:
      tunable: detector parameters.
      batch: the training rollouts.
      temperature: () relative temperature T of the soft flags.
      scales: (2,) (s_v, s_p), see ``signal_scales``.
      kind: ``"soft_f1"`` or ``"weighted_ce"`` (static).

    Returns:
      (loss (), eps_v (4,)) — the calibrated ε_v as auxiliary output.
    """
    if kind not in LOSSES:
        raise ValueError(f"loss must be one of {LOSSES}, got {kind!r}")
    dv_bar, dp = signals(batch, tunable)
    eps_v = calibrate_eps_v(dv_bar, batch.contact, tunable.eps_v_percentile)
    flags = soft_flags(dv_bar, dp, batch.contact, eps_v, tunable.eps_p, temperature, scales)
    fn = soft_f1_loss if kind == "soft_f1" else weighted_ce_loss
    return fn(flags, batch.label, batch.stance), eps_v


def hard_flags(batch: Batch, tunable: Tunable, eps_v: jax.Array) -> jax.Array:
    """The hard thesis detector (``thesis.detect``, absolute ε_v) on every rollout.

    Returns:
      (N, T, 4) bool flags β.
    """
    params = detector_params(tunable, eps_v)

    def one(pos, vel, pos_des, vel_des, contact):
        return thesis.detect(pos, vel, pos_des, vel_des, contact, batch.t, params).slip

    return jax.vmap(one)(
        batch.foot_pos_b, batch.foot_vel_b, batch.foot_pos_des_b, batch.foot_vel_des_b,
        batch.contact,
    )  # fmt: skip
