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


def lowpass(x: jax.Array, t: jax.Array, cutoff_hz: jax.Array) -> jax.Array:
    """First-order low-pass filter over the leading (time) axis, as a ``lax.scan``.

    Exactly SPEC §10: y_0 = x_0, y_k = y_{k−1} + a_k (x_k − y_{k−1}),
    a_k = dt_k / (RC + dt_k), RC = 1 / (2π f_c), dt_k = t_k − t_{k−1}.
    ``cutoff_hz = inf`` is "no filter": y = x exactly.

    Args:
      x: (T, ...) signal.
      t: (T,) strictly increasing time stamps [s].
      cutoff_hz: scalar cut-off f_c [Hz] (> 0, or inf); differentiable.

    Returns:
      (T, ...) filtered signal, dtype of x.
    """
    x = jnp.asarray(x)
    cutoff_hz = jnp.asarray(cutoff_hz, x.dtype)
    gain = lowpass_gain(time_steps(t).astype(x.dtype), cutoff_hz)
    no_filter = jnp.isinf(cutoff_hz)
    gain = gain.reshape(gain.shape + (1,) * (x.ndim - 1))  # (T - 1, 1, ...)

    def step(y, inputs):
        x_k, a_k = inputs
        y = jnp.where(no_filter, x_k, y + a_k * (x_k - y))
        return y, y

    _, y = lax.scan(step, x[0], (x[1:], gain))
    return jnp.concatenate([x[:1], y], axis=0)
