"""The baseline detectors of Focchi et al. 2018 (thesis Sec. 4.1, SPEC §5).

* One-leg rule (Algorithm 1): M = median over stance legs of ||ẋ_f^b||;
  β_i = α_i ∧ (| ||ẋ_f,i^b|| − M | > ε). Undefined with fewer than 3 stance
  legs (a trot has 2): such steps are reported ``applicable = False`` and get
  no flags, rather than invented values.
* Multi-leg rule (eq. 4.1.1): ẋ_f^w = ẋ_b^w + R_b^w (ẋ_f^b + ω_b^b × x_f^b),
  β_i = α_i ∧ (||ẋ_f,i^w|| > ε), with the base velocity ẋ_b^w from a
  short-time (leaky) integration of the IMU's specific force, gravity removed
  with the attitude.

Per-sample functions accept any leading batch shape; the integrator scans
over the leading (time) axis.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jaxslip import rotations

GRAVITY_W = (0.0, 0.0, -9.81)  # gravity acceleration in W [m/s^2]
MIN_STANCE_LEGS = 3


class OneLegResult(NamedTuple):
    """Output of ``one_leg_median``.

    Attributes:
      slip: (..., 4) bool flags (False where not applicable).
      deviation: (..., 4) | ||ẋ_f,i^b|| − M | [m/s] (NaN where not applicable).
      applicable: (...) bool, True where >= 3 legs are in stance.
    """

    slip: jax.Array
    deviation: jax.Array
    applicable: jax.Array


def one_leg_median(foot_vel_b: jax.Array, contact: jax.Array, eps: float) -> OneLegResult:
    """Focchi's one-leg median rule (thesis Algorithm 1), per time step.

    Args:
      foot_vel_b: (..., 4, 3) foot velocities in B [m/s].
      contact: (..., 4) bool contact status α.
      eps: threshold ε [m/s] (thesis: 0.4 in crawl).

    Returns:
      ``OneLegResult``. The median over an even number of stance legs is the
      mean of the middle two (as ``np.median``).
    """
    contact = jnp.asarray(contact, bool)
    speed = jnp.linalg.norm(foot_vel_b, axis=-1)  # (..., 4)
    n = jnp.sum(contact, axis=-1)
    ordered = jnp.sort(jnp.where(contact, speed, jnp.inf), axis=-1)
    n_safe = jnp.maximum(n, 1)
    lo = jnp.take_along_axis(ordered, ((n_safe - 1) // 2)[..., None], axis=-1)[..., 0]
    hi = jnp.take_along_axis(ordered, (n_safe // 2)[..., None], axis=-1)[..., 0]
    median = 0.5 * (lo + hi)
    applicable = n >= MIN_STANCE_LEGS
    median = jnp.where(applicable, median, 0.0)[..., None]
    deviation = jnp.where(applicable[..., None], jnp.abs(speed - median), jnp.nan)
    slip = applicable[..., None] & contact & (deviation > eps)
    return OneLegResult(slip, deviation, applicable)


def integrate_base_velocity(
    accel_b: jax.Array,
    rot_wb: jax.Array,
    t: jax.Array,
    tau_s: float = 0.5,
    vel0_w: jax.Array | None = None,
) -> jax.Array:
    """Base linear velocity in W from a leaky integration of the accelerometer.

    a^w_k = R_b^w f_s^b + g^w (gravity removed with the attitude; f_s^b = a^b − g^b
    is the specific force the IMU measures), then
    v_k = exp(−dt_k / τ) v_{k−1} + a^w_k dt_k, v_0 = vel0_w. The leak bounds
    the drift from accelerometer bias (a bias b settles at b τ instead of
    growing without limit) at the cost of forgetting slow motion: a
    short-time integration, as the baseline prescribes.

    Args:
      accel_b: (T, 3) IMU specific force in B [m/s^2].
      rot_wb: (T, 3, 3) base orientation R_b^w (maps B vectors to W).
      t: (T,) strictly increasing time stamps [s].
      tau_s: leak time constant τ [s] (> 0); ``inf`` = plain integration.
      vel0_w: (3,) initial base velocity in W [m/s]; default 0.

    Returns:
      (T, 3) estimated base velocity ẋ_b^w [m/s].
    """
    accel_b = jnp.asarray(accel_b)
    if not jnp.issubdtype(accel_b.dtype, jnp.floating):
        accel_b = accel_b.astype(float)
    rot_wb, t = jnp.asarray(rot_wb, accel_b.dtype), jnp.asarray(t)
    accel_w = jnp.einsum("tij,tj->ti", rot_wb, accel_b) + jnp.asarray(GRAVITY_W, accel_b.dtype)
    dt = t[1:] - t[:-1]
    leak = jnp.exp(-dt / tau_s).astype(accel_b.dtype)
    v0 = jnp.zeros(3, accel_b.dtype) if vel0_w is None else jnp.asarray(vel0_w, accel_b.dtype)

    def step(v, inputs):
        a_k, leak_k, dt_k = inputs
        v = leak_k * v + a_k * dt_k
        return v, v

    _, v = lax.scan(step, v0, (accel_w[1:], leak, dt.astype(accel_b.dtype)))
    return jnp.concatenate([v0[None], v], axis=0)


def world_foot_velocities(
    foot_pos_b: jax.Array,
    foot_vel_b: jax.Array,
    gyro_b: jax.Array,
    base_vel_w: jax.Array,
    rot_wb: jax.Array,
) -> jax.Array:
    """Foot velocities in W (thesis eq. 4.1.1).

    ẋ_f^w = ẋ_b^w + R_b^w (ẋ_f^b + ω_b^b × x_f^b).

    Args:
      foot_pos_b: (..., 4, 3) foot positions in B [m].
      foot_vel_b: (..., 4, 3) foot velocities in B [m/s].
      gyro_b: (..., 3) base angular velocity ω_b^b [rad/s].
      base_vel_w: (..., 3) base linear velocity ẋ_b^w [m/s].
      rot_wb: (..., 3, 3) R_b^w.

    Returns:
      (..., 4, 3) ẋ_f^w [m/s].
    """
    rel_b = foot_vel_b + jnp.cross(gyro_b[..., None, :], foot_pos_b)
    return base_vel_w[..., None, :] + jnp.einsum("...ij,...fj->...fi", rot_wb, rel_b)


class MultiLegResult(NamedTuple):
    """Output of ``multi_leg_world``.

    Attributes:
      slip: (T, 4) bool flags.
      foot_speed_w: (T, 4) ||ẋ_f^w|| [m/s].
      base_vel_w: (T, 3) the integrated base velocity [m/s].
    """

    slip: jax.Array
    foot_speed_w: jax.Array
    base_vel_w: jax.Array


def multi_leg_world(
    foot_pos_b: jax.Array,
    foot_vel_b: jax.Array,
    contact: jax.Array,
    gyro_b: jax.Array,
    accel_b: jax.Array,
    rot_wb: jax.Array,
    t: jax.Array,
    eps: float = 1.0,
    tau_s: float = 0.5,
    vel0_w: jax.Array | None = None,
) -> MultiLegResult:
    """Focchi's multi-leg world-frame rule on one log (eq. 4.1.1).

    Args:
      foot_pos_b: (T, 4, 3) foot positions in B [m].
      foot_vel_b: (T, 4, 3) foot velocities in B [m/s].
      contact: (T, 4) bool contact status α.
      gyro_b: (T, 3) gyroscope ω_b^b [rad/s].
      accel_b: (T, 3) accelerometer specific force f_s^b [m/s^2].
      rot_wb: (T, 3, 3) base orientation estimate R_b^w.
      t: (T,) time stamps [s].
      eps: threshold ε on ||ẋ_f^w|| [m/s] (thesis: 1 on the real robot).
      tau_s: leak time constant of the integrator [s].
      vel0_w: (3,) initial base velocity in W [m/s]; default 0.

    Returns:
      ``MultiLegResult``.
    """
    base_vel_w = integrate_base_velocity(accel_b, rot_wb, t, tau_s, vel0_w)
    vel_w = world_foot_velocities(foot_pos_b, foot_vel_b, gyro_b, base_vel_w, rot_wb)
    speed = jnp.linalg.norm(vel_w, axis=-1)
    slip = jnp.asarray(contact, bool) & (speed > eps)
    return MultiLegResult(slip, speed, base_vel_w)


#: Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in (w, x, y, z)
#: order; the one implementation is ``jaxslip.rotations.quat_to_mat``.
quat_to_rotmat = rotations.quat_to_mat
