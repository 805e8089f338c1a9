"""Detection signals: scaled velocity deviation, position deviation, low-pass filter.

Shared by the thesis detector (hard and soft), the runtime and the tuner. All
functions are pure and jit-/vmap-able; the per-sample ones accept any leading
batch shape, the filter runs over the leading (time) axis.
"""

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

    Returns:
      (T, ...) y, dtype of x.
    """
    if method == "scan":

        def step(y, inputs):
            x_k, a_k = inputs
            y = y + a_k * (x_k - y)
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


def lowpass(x: jax.Array, t: jax.Array, cutoff_hz: jax.Array, *, method: str = "auto") -> jax.Array:
    """First-order low-pass filter over the leading (time) axis (SPEC §10).

    Exactly SPEC §10: y_0 = x_0, y_k = y_{k−1} + a_k (x_k − y_{k−1}),
    a_k = dt_k / (RC + dt_k), RC = 1 / (2π f_c), dt_k = t_k − t_{k−1}.
    ``cutoff_hz = inf`` is "no filter": y = x exactly.

    Args:
      x: (T, ...) signal.
      t: (T,) strictly increasing time stamps [s].
      cutoff_hz: scalar cut-off f_c [Hz] (> 0, or inf); differentiable.
      method: ``"scan"``, ``"associative"`` (see ``filter_recurrence``) or
        ``"auto"``: ``"scan"`` on CPU, where it measured 3–6× faster than the
        associative form for 60k–600k samples (BENCHMARKS.md), and
        ``"associative"`` on accelerators, where time parallelism pays.

    Returns:
      (T, ...) filtered signal, dtype of x.
    """
    if method not in LOWPASS_METHODS:
        raise ValueError(f"method must be one of {LOWPASS_METHODS}, got {method!r}")
    if method == "auto":
        method = "scan" if jax.default_backend() == "cpu" else "associative"
    x = jnp.asarray(x)
    cutoff_hz = jnp.asarray(cutoff_hz, x.dtype)
    gain = lowpass_gain(time_steps(t).astype(x.dtype), cutoff_hz)
    # a_0 = 0 with y_{-1} = x_0 gives y_0 = x_0 (set exactly below as well).
    gain = jnp.concatenate([jnp.zeros_like(gain[:1]), gain])
    gain = gain.reshape(gain.shape + (1,) * (x.ndim - 1))  # (T, 1, ...)
    y = filter_recurrence(x, gain, x[0], method).at[0].set(x[0])
    return jnp.where(jnp.isinf(cutoff_hz), x, y)
