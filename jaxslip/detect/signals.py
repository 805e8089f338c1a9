"""Shared pieces of the detectors: ΔV̄, ΔP, the low-pass filter, masked percentiles.

Used by the detectors (hard and soft alike), the runtime and the tuner. All
functions are pure and jit-/vmap-able; the per-sample ones accept any leading
batch shape, the filter runs over the leading (time) axis.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax


def scaled_velocity_deviation(
    foot_vel_des_b: jax.Array, foot_vel_b: jax.Array, margin_m: jax.Array
) -> jax.Array:
    """Scaled foot-velocity deviation ΔV̄ (thesis eq. 4.2.3).

    ΔV̄ = sqrt( Σ_j ((dẋ_j − ẋ_j) / (|dẋ_j| + m))² ), j ∈ {x, y, z}.

    Args:
      foot_vel_des_b: (..., 3) desired foot velocity in B [m/s].
      foot_vel_b: (..., 3) actual foot velocity in B [m/s].
      margin_m: margin m [m/s] (> 0), broadcastable to (...).

    Returns:
      (...) ΔV̄, dimensionless.
    """
    margin_m = jnp.asarray(margin_m)[..., None]
    e = (foot_vel_des_b - foot_vel_b) / (jnp.abs(foot_vel_des_b) + margin_m)
    return jnp.sqrt(e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1] + e[..., 2] * e[..., 2])


def _norm3(x: jax.Array) -> jax.Array:
    return jnp.sqrt(x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1] + x[..., 2] * x[..., 2])


def position_deviation(foot_pos_des_b: jax.Array, foot_pos_b: jax.Array) -> jax.Array:
    """Foot position deviation ΔP = | ||d x_f^b|| − ||x_f^b|| | (thesis eq. 4.2.6).

    Args:
      foot_pos_des_b: (..., 3) desired foot position in B [m].
      foot_pos_b: (..., 3) actual foot position in B [m].

    Returns:
      (...) ΔP [m].
    """
    return jnp.abs(_norm3(foot_pos_des_b) - _norm3(foot_pos_b))


def time_steps(t: jax.Array) -> jax.Array:
    """Sample intervals from time stamps: dt_k = t_k − t_{k−1}, k = 1..T−1.

    Args:
      t: (T,) strictly increasing time stamps [s]. With float32 (JAX's
        default), long logs lose resolution: use float64 or times from 0.

    Returns:
      (T − 1,) dt [s].
    """
    t = jnp.asarray(t)
    return t[1:] - t[:-1]


def lowpass_gain(dt: jax.Array, cutoff_hz: jax.Array) -> jax.Array:
    """First-order low-pass gain a = dt / (RC + dt), RC = 1 / (2π f_c) (SPEC §10).

    Args:
      dt: sample interval(s) [s].
      cutoff_hz: cut-off frequency f_c [Hz] (> 0); ``inf`` means no filter (a = 1).

    Returns:
      a, broadcast of dt and cutoff_hz, in (0, 1].
    """
    rc = 1.0 / (2.0 * jnp.pi * cutoff_hz)
    return dt / (rc + dt)


LOWPASS_METHODS = ("auto", "scan", "associative")


def lowpass_update(y_prev, x, a):
    """One step of the SPEC §10 filter: y_k = y_{k−1} + a_k (x_k − y_{k−1}).

    The one place the recurrence is written: the scans here, the estimator's
    fused scan and the streaming steppers (on Python floats) call it.
    """
    return y_prev + a * (x - y_prev)


def _combine(first, second):
    """Composition of two affine filter maps in complement form (SPEC §10 recurrence).

    An element (c, b) is the map y ↦ y − c y + b, i.e. y ↦ (1 − c) y + b; the
    sample k of the filter is (a_k, a_k x_k). Applying ``first`` then
    ``second`` gives (c₁ + c₂ − c₁ c₂, b₁ − c₂ b₁ + b₂). Keeping c = 1 − A
    instead of A = Π (1 − a_k) keeps full relative precision of tiny gains
    (very low cut-offs), where 1 − a would round to 1.
    """
    c1, b1 = first
    c2, b2 = second
    return c1 + c2 - c1 * c2, b1 - c2 * b1 + b2


def filter_recurrence(
    x: jax.Array, a: jax.Array, y_prev: jax.Array, method: str = "scan"
) -> jax.Array:
    """The SPEC §10 recurrence y_k = y_{k−1} + a_k (x_k − y_{k−1}), k = 0..T−1.

    Args:
      x: (T, ...) signal.
      a: (T, ...) gains in [0, 1], broadcastable to x (e.g. (T, 1, ...)).
      y_prev: (...) the filter state before x_0 (y_{−1}).
      method: ``"scan"`` (sequential ``lax.scan``: exactly the formula, in
        order) or ``"associative"`` (``lax.associative_scan`` over the
        composition of affine maps, see ``_combine``: O(log T) depth,
        parallel over time; equal to the sequential result up to rounding).

    Gains of exactly 1 and 0 are exact in both methods: a_k = 1 gives y_k = x_k
    (no filter), a_k = 0 (with x_k finite) y_k = y_{k−1} (a hold). In the
    associative form c stays in {0, 1} and b = x_k or 0 for such gains, so
    every composition is exact there.

    Returns:
      (T, ...) y, dtype of x.
    """
    if method == "scan":

        def step(y, inputs):
            x_k, a_k = inputs
            y = jnp.where(a_k == 1, x_k, lowpass_update(y, x_k, a_k))
            return y, y

        _, y = lax.scan(step, y_prev, (x, jnp.broadcast_to(a, x.shape)))
        return y
    if method == "associative":
        a = jnp.broadcast_to(a, x.shape)
        c = jnp.concatenate([jnp.ones_like(x[:1]), a])
        b = jnp.concatenate([y_prev[None], a * x])
        _, y = lax.associative_scan(_combine, (c, b))
        return y[1:]
    raise ValueError(f"method must be 'scan' or 'associative', got {method!r}")


class LowpassCarry(NamedTuple):
    """State of the SPEC §10 filter after a call: the last output and its time stamp."""

    y: jax.Array  # (...) last filtered sample
    t: jax.Array  # () its time stamp [s]


def lowpass(
    x: jax.Array,
    t: jax.Array,
    cutoff_hz: jax.Array,
    *,
    method: str = "auto",
    max_abs: jax.Array | float = jnp.inf,
) -> jax.Array:
    """First-order low-pass filter over the leading (time) axis (SPEC §10).

    Exactly SPEC §10: y_0 = x_0, y_k = y_{k−1} + a_k (x_k − y_{k−1}),
    a_k = dt_k / (RC + dt_k), RC = 1 / (2π f_c), dt_k = t_k − t_{k−1}.
    ``cutoff_hz = inf`` is "no filter": y = x exactly.

    Recovery (issue 30): where x_k is not finite or |x_k| > ``max_abs``, the
    output holds, y_k = y_{k−1} (y_{−1} = 0 at the start), so that one corrupt
    sample cannot poison the state; finite data within the bound is unchanged
    to the bit. The hold is the identity map a_k = 0 (x_k taken as 0) in both
    methods, exact in the sequential and the associative form; without a filter
    it is the last valid x (a forward fill). Gradients on valid data are
    unchanged; a held x_k gets a zero gradient.

    Args:
      x: (T, ...) signal.
      t: (T,) strictly increasing time stamps [s].
      cutoff_hz: scalar cut-off f_c [Hz] (> 0, or inf); differentiable.
      method: ``"scan"``, ``"associative"`` (see ``filter_recurrence``) or
        ``"auto"``: ``"scan"`` on CPU, where it measured 3–6× faster than the
        associative form for 60k–600k samples (BENCHMARKS.md), and
        ``"associative"`` on accelerators, where time parallelism pays.
      max_abs: bound on |x| (broadcastable to x[0]); samples beyond it, or not
        finite, are held. Default inf: only non-finite samples are held.

    Returns:
      (T, ...) filtered signal, dtype of x.
    """
    return lowpass_resume(x, t, cutoff_hz, None, method=method, max_abs=max_abs)[0]


def lowpass_resume(
    x: jax.Array,
    t: jax.Array,
    cutoff_hz: jax.Array,
    carry: LowpassCarry | None,
    *,
    method: str = "auto",
    max_abs: jax.Array | float = jnp.inf,
) -> tuple[jax.Array, LowpassCarry]:
    """``lowpass`` that continues a previous call (SPEC §10 filter over chunks of a log).

    With ``carry=None`` it is ``lowpass`` (y_0 = x_0); with the carry of the
    previous chunk, a_0 = dt_0 / (RC + dt_0), dt_0 = t_0 − carry.t, and the
    recurrence starts from carry.y, so chunked calls equal one call. Samples
    that are not finite or beyond ``max_abs`` (broadcastable to x[0]) are held
    (see ``lowpass``): y_k = y_{k−1}, from carry.y (or 0 at the start).

    Returns:
      (y (T, ...), carry after the last sample).
    """
    if method not in LOWPASS_METHODS:
        raise ValueError(f"method must be one of {LOWPASS_METHODS}, got {method!r}")
    if method == "auto":
        method = "scan" if jax.default_backend() == "cpu" else "associative"
    x = jnp.asarray(x)
    t = jnp.asarray(t)
    cutoff_hz = jnp.asarray(cutoff_hz, x.dtype)
    # issue 30: a sample not finite or beyond the bound is held (identity map a_k = 0, x_k = 0)
    # one comparison: false for NaN, and for ±inf as the bound is at most the largest float
    ok = jnp.abs(x) <= jnp.minimum(jnp.asarray(max_abs, x.dtype), jnp.finfo(x.dtype).max)
    x = jnp.where(ok, x, jnp.zeros((), x.dtype))
    gain = lowpass_gain(time_steps(t).astype(x.dtype), cutoff_hz)
    if carry is None:
        # a_0 = 0 with y_{-1} = x_0 gives y_0 = x_0 (set exactly below as well); a held
        # x_0 starts from 0, as a fresh streaming stepper does.
        gain0, y_prev = jnp.zeros_like(gain[:1]), x[0]
    else:
        gain0 = lowpass_gain((t[:1] - carry.t).astype(x.dtype), cutoff_hz)
        y_prev = jnp.broadcast_to(jnp.asarray(carry.y, x.dtype), x.shape[1:])
    gain = jnp.concatenate([gain0, gain])
    gain = gain.reshape(gain.shape + (1,) * (x.ndim - 1))  # (T, 1, ...)
    gain = jnp.where(ok, gain, jnp.zeros((), x.dtype))  # (T, ...)
    y = filter_recurrence(x, gain, y_prev, method)
    if carry is None:
        y = y.at[0].set(x[0])
    # no filter: the gains are exactly 1 (0 where held), and the recurrence gives y = x
    # exactly, a held sample repeating the last valid x (or y_prev): see filter_recurrence
    return y, LowpassCarry(y[-1], t[-1])


def masked_percentile(x: jax.Array, mask: jax.Array, p: jax.Array) -> jax.Array:
    """p-th percentile of x over the samples where mask is true, numpy's linear method.

    Equals ``np.percentile(x[mask], p)``; continuous and differentiable almost
    everywhere in p and in x (gradients flow through the sort to the two
    order statistics it interpolates), so the soft forms use it as it is.

    Args:
      x: (T,) values.
      mask: (T,) bool, samples to include.
      p: () percentile in [0, 100].

    Returns:
      () the percentile; ``inf`` if no sample is masked in (a threshold of ∞: no flag).
    """
    n = jnp.sum(mask)
    xs = jnp.sort(jnp.where(mask, x, jnp.inf))
    q = jnp.asarray(p, x.dtype) / 100.0
    # numpy's virtual index for method="linear" (alpha = beta = 1): n q + (1 − q) − 1.
    virtual = n * q + (1.0 - q) - 1.0
    lo = jnp.clip(jnp.floor(virtual), 0, jnp.maximum(n - 1, 0))
    gamma = virtual - lo
    lo = lo.astype(jnp.int32)
    hi = jnp.minimum(lo + 1, jnp.maximum(n - 1, 0))
    a, b = xs[lo], jnp.where(n > 0, xs[hi], 0.0)
    a = jnp.where(n > 0, a, 0.0)
    diff = b - a
    value = jnp.where(gamma >= 0.5, b - diff * (1.0 - gamma), a + diff * gamma)
    return jnp.where(n > 0, value, jnp.inf)


def pooled_percentile(x: jax.Array, mask: jax.Array, p: jax.Array) -> jax.Array:
    """Per-leg ``masked_percentile`` of (..., 4) values pooled over all leading axes.

    Args:
      x: (..., 4) values (e.g. (N, T, 4) over rollouts and time).
      mask: (..., 4) bool samples to include (e.g. stance).
      p: () percentile in [0, 100].

    Returns:
      (4,) one percentile per leg (``inf`` for a leg with no masked sample).
    """
    x = x.reshape(-1, x.shape[-1])
    mask = jnp.asarray(mask, bool).reshape(-1, x.shape[-1])
    return jax.vmap(masked_percentile, in_axes=(1, 1, None))(x, mask, p)
