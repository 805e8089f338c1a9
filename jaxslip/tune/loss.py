"""Tuning losses of any detector against ground-truth labels (through the detector protocol).

One evaluation of the loss (``loss``), for a detector ``det`` and a batch of
rollouts:

1. the detector's signals of every rollout (``core.batch_signals``) at the
   current parameters (the unconstrained reals mapped through each field's
   transform, ``core.to_constrained``);
2. its calibrated fields from those signals pooled over the batch
   (``det.calibrate``; e.g. the thesis's ε_v as the p-th percentile of stance
   ΔV̄, differentiable in p and in the data);
3. its soft flags at relative temperature T (``det.flags`` with
   T · ``det.soft_scales``: one relative T fits comparisons of different
   units; at T → 0 they tend to the hard flags, tested);
4. a loss over every sample a robot sees (SPEC §9: swing included, a flag in
   true swing is a false positive; ``Batch.valid``), where positives are rare
   (slips are a few % of the samples): soft-F1 (1 − 2 Σ sy / (Σ s + Σ y))
   or class-weighted binary cross-entropy (positive weight n_neg / n_pos).

Arrays: N rollouts, T samples, 4 legs (LF, RF, LH, RH).
"""

from collections.abc import Mapping

import jax
import jax.numpy as jnp
from jax import lax

from jaxslip.detect import core
from jaxslip.tune.dataset import Batch, counted

LOSSES = ("soft_f1", "weighted_ce")
_EPS = 1e-6


def soft_f1_loss(flags: jax.Array, label: jax.Array, stance: jax.Array) -> jax.Array:
    """1 − soft-F1 over the samples ``stance`` marks: 1 − 2 Σ s y / (Σ s + Σ y) (s soft, y label).

    With hard flags it is exactly 1 − F1 (SPEC §9), so it weighs the rare
    positives as F1 does.
    """
    w = jnp.asarray(stance, flags.dtype)
    y = jnp.asarray(label, flags.dtype) * w
    s = flags * w
    return 1.0 - 2.0 * jnp.sum(s * y) / (jnp.sum(s) + jnp.sum(y) + _EPS)


def weighted_ce_loss(flags: jax.Array, label: jax.Array, stance: jax.Array) -> jax.Array:
    """Class-weighted binary cross-entropy over the marked samples, positives weighted n_neg/n_pos.

    −(1/n) Σ [w y log s + (1 − y) log(1 − s)], n marked samples, w = n_neg / n_pos.
    """
    w = jnp.asarray(stance, flags.dtype)
    y = jnp.asarray(label, flags.dtype) * w
    n_pos = jnp.sum(y)
    n_neg = jnp.sum(w) - n_pos
    pos_weight = n_neg / jnp.maximum(n_pos, 1.0)
    s = jnp.clip(flags, _EPS, 1.0 - _EPS)
    ce = -(pos_weight * y * jnp.log(s) + (w - y) * jnp.log1p(-s))
    return jnp.sum(ce) / jnp.maximum(jnp.sum(w), 1.0)


def flag_loss(kind: str, flags: jax.Array, label: jax.Array, stance: jax.Array) -> jax.Array:
    """The loss ``kind`` (``LOSSES``) of (soft) flags against the labels over the marked samples.

    ``stance`` is the mask of samples that count: ``dataset.counted`` (every valid sample).
    """
    fn = soft_f1_loss if kind == "soft_f1" else weighted_ce_loss
    return fn(flags, label, stance)


def signals(det: core.Detector, batch: Batch, params, temperature=None):
    """The detector's signals of every rollout of ``batch`` (leading axis N)."""
    return core.batch_signals(det, batch.t, batch.log, params, temperature)


def calibrated(det: core.Detector, batch: Batch, params):
    """``params`` with the detector's calibrated fields set from ``batch`` (pooled)."""
    return det.calibrate(signals(det, batch, params), params)


def hard_flags(det: core.Detector, batch: Batch, params) -> jax.Array:
    """(N, T, 4) bool hard flags of ``params`` (used as they are) on every rollout."""
    return core.batch_flags(det, signals(det, batch, params), params)


def scales(det: core.Detector, batch: Batch, params) -> jax.Array:
    """(K,) soft-flag scales of ``det`` on ``batch`` at ``params`` (calibrated first)."""
    sig = signals(det, batch, params)
    return det.soft_scales(sig, batch.stance, det.calibrate(sig, params))


def window_carries(det: core.Detector, batch: Batch, params, length: int):
    """The detector's carry at the start of every window of ``length`` samples but the first.

    Windowed tuning (``window_batch``) starts each window's signals from the
    state the hard detector has there, computed by one pass over the whole
    rollouts at ``params`` (a warm-started filter instead of a gradient
    through the whole log). Window j ≥ 1 covers samples [j L, (j + 1) L).

    Returns:
      The carries, leaves with leading axes (N, W), W = T // length − 1.
    """
    n_win = batch.t.shape[0] // length

    def one(log):
        pieces = {k: v[: n_win * length].reshape((n_win, length) + v.shape[1:])
                  for k, v in log.items()}  # fmt: skip
        t = jnp.asarray(batch.t)[: n_win * length].reshape(n_win, length)
        piece = lambda j: {**{k: v[j] for k, v in pieces.items()}, "t": t[j]}  # noqa: E731
        first = det.signals(piece(0), params)[1]

        def body(carry, j):
            return det.signals(piece(j), params, carry)[1], carry

        last, carries = lax.scan(body, first, jnp.arange(1, n_win - 1))
        return jax.tree.map(lambda c, x: jnp.concatenate([c, x[None]]), carries, last)

    return jax.vmap(one)(dict(batch.log))


def window_batch(batch: Batch, carries, rollout, window, length: int, burn: int):
    """Windows (rollout[b], window[b]) of ``batch`` as a batch with per-window ``t`` (B, L).

    ``window`` counts from 0 for the window starting at sample ``length``
    (``window_carries``). The first ``burn`` samples of each window are left
    out of the ``valid`` mask, so the loss does not see the warm start settle.

    Returns:
      (Batch with t (B, L), log (B, L, ...), stance, label and valid (B, L, 4); carry (B, ...)).
    """
    start = (window + 1) * length

    def cut(x, r, s):
        return lax.dynamic_slice_in_dim(x[r], s, length, axis=0)

    pick = jax.vmap(lambda x, r, s: cut(x, r, s), in_axes=(None, 0, 0))
    log = {k: pick(jnp.asarray(v), rollout, start) for k, v in batch.log.items()}
    t_all = jnp.asarray(batch.t)
    t = jax.vmap(lambda s: lax.dynamic_slice_in_dim(t_all, s, length))(start)
    keep = (jnp.arange(length) >= burn)[None, :, None]
    stance = pick(jnp.asarray(batch.stance), rollout, start)
    valid = pick(jnp.asarray(counted(batch)), rollout, start) & keep
    carry = jax.tree.map(lambda c: c[rollout, window], carries)
    return Batch(t, log, stance, pick(jnp.asarray(batch.label), rollout, start), valid), carry


def loss(
    det: core.Detector,
    u: Mapping[str, jax.Array],
    base,
    batch: Batch,
    temperature: jax.Array,
    scale: jax.Array,
    kind: str = "soft_f1",
    carry=None,
):
    """Tuning loss of unconstrained parameters on a batch (module docstring).

    Args:
      det: the detector.
      u: unconstrained reals of the tuned fields (``core.to_unconstrained``).
      base: parameters holding the fields that are not tuned.
      batch: the training rollouts (or windows of them, with ``t`` (B, L)).
      temperature: () relative temperature T of the soft flags.
      scale: (K,) the detector's soft scales (``scales``).
      kind: ``"soft_f1"`` or ``"weighted_ce"`` (static).
      carry: for windows (``window_batch``): the carry each window starts from.

    Returns:
      (loss (), calibrated parameters) — the latter as auxiliary output.
    """
    if kind not in LOSSES:
        raise ValueError(f"loss must be one of {LOSSES}, got {kind!r}")
    params = core.to_constrained(det, u, base)
    temperatures = temperature * scale
    if carry is None:
        sig = signals(det, batch, params, temperatures)
    else:

        def one(lg, t, c):
            return det.signals({**lg, "t": t}, params, c, temperatures)[0]

        sig = jax.vmap(one)(dict(batch.log), batch.t, carry)
    params = det.calibrate(sig, params)
    flags = core.batch_flags(det, sig, params, temperatures)
    return flag_loss(kind, flags, batch.label, counted(batch)), params
