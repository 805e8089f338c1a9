"""Contact estimation from joint torques (SPEC §3, thesis eq. 4.2.7-4.2.8).

With the joint accelerations set to zero and the only external force on a leg
being the ground reaction force (GRF) on its foot, the actuated rows of the
equations of motion (thesis eq. 3.2.1) give, per leg i,

    tau_i = h_i(q, qd) - J_i(q_i)^T F_i   =>   F_i = -(J_i^T)^{-1} (tau_i - h_i),

where F_i is the force the ground exerts on foot i, in B [N], J_i the foot
Jacobian in B (the same as ``kinematics.leg_jacobian``) and h_i the leg's gravity,
Coriolis and centrifugal joint torques. A log carries no base velocity or
acceleration, so h_i is computed with the trunk held fixed (B treated as
inertial) and gravity given by its direction in B; trunk accelerations are the
estimate's main error (quantified in ``tests/test_contact.py``).

All functions are pure, jit- and vmap-able, and accept any leading batch
shape. Constants are cast to the dtype of ``q``.
"""

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip.model.kinematics import solve3
from jaxslip.robots.robot import Chain, Robot

__all__ = ["estimate_contact", "estimate_grf", "leg_bias_torques"]

#: Gravity direction in B on level ground with the trunk level.
GRAVITY_DIRECTION_LEVEL = (0.0, 0.0, -1.0)

#: |det J| / ||J||_F^3 below which J counts as singular (see ``estimate_grf``);
#: about sigma_min(J) < 1 mm/rad for HyQ's legs (0.1 % of random poses within the limits).
_RCOND = 1e-3


def _chain(robot: Robot, dtype) -> Chain:
    """The robot's chain as arrays of dtype, legs on the leading axis."""
    return Chain(*(jnp.asarray(x, dtype) for x in robot.chain))


def _rotation(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Rotation (3, 3) about a unit axis by angle [rad] (Rodrigues)."""
    eye = jnp.eye(3, dtype=axis.dtype)
    skew = jnp.cross(axis, eye).T  # skew @ v = axis x v
    s, c = jnp.sin(angle), jnp.cos(angle)
    return c * eye + s * skew + (1.0 - c) * jnp.outer(axis, axis)


def _leg_terms(
    q_leg: jax.Array, qd_leg: jax.Array, gravity_b: jax.Array, leg: Chain
) -> tuple[jax.Array, jax.Array]:
    """Bias torques and foot Jacobian of one leg, trunk fixed, zero qdd.

    A recursive Newton-Euler pass over the 3-link chain, everything in B. The
    trunk is fixed; gravity enters as an upward acceleration -g of the base.

    Args:
      q_leg: (3,) joint angles HAA, HFE, KFE [rad].
      qd_leg: (3,) joint velocities [rad/s].
      gravity_b: (3,) gravitational acceleration in B [m/s^2].
      leg: one leg's slice of ``robot.chain`` (no leading leg axis).

    Returns:
      (h (3,) [Nm], J (3, 3) [m/rad]): the torques that hold the leg at zero
      joint acceleration, and the foot Jacobian d x_f^b / d q_leg.
    """
    cross = jnp.cross
    dtype = q_leg.dtype
    rot = jnp.eye(3, dtype=dtype)
    origin = jnp.zeros(3, dtype=dtype)
    omega = jnp.zeros(3, dtype=dtype)
    omega_dot = jnp.zeros(3, dtype=dtype)
    acc = -gravity_b  # linear acceleration of the current link's origin
    links = []
    for k in range(3):  # forward pass: link velocities and accelerations
        r = rot @ leg.body_pos[k]  # origin of link k, fixed in link k-1
        acc = acc + cross(omega_dot, r) + cross(omega, cross(omega, r))
        origin = origin + r
        rot = rot @ leg.body_rot[k] @ _rotation(leg.joint_axis[k], q_leg[k])
        axis = rot @ leg.joint_axis[k]
        omega_rel = axis * qd_leg[k]
        omega_dot = omega_dot + cross(omega, omega_rel)  # qdd = 0
        omega = omega + omega_rel
        com = rot @ leg.com[k]  # from the link origin
        acc_com = acc + cross(omega_dot, com) + cross(omega, cross(omega, com))
        inertia = rot @ leg.inertia[k] @ rot.T
        force = leg.mass[k] * acc_com
        torque = inertia @ omega_dot + cross(omega, inertia @ omega)  # about the COM
        links.append((origin, axis, com, force, torque))

    foot = origin + rot @ leg.foot_pos
    tau, jac_cols = [None] * 3, [None] * 3
    f_child = jnp.zeros(3, dtype=dtype)
    n_child = jnp.zeros(3, dtype=dtype)
    p_child = origin
    for k in (2, 1, 0):  # backward pass: wrench through joint k, about its origin
        origin, axis, com, force, torque = links[k]
        n_child = torque + cross(com, force) + n_child + cross(p_child - origin, f_child)
        f_child = force + f_child
        p_child = origin
        tau[k] = axis @ n_child
        jac_cols[k] = cross(axis, foot - origin)  # revolute joint
    return jnp.stack(tau), jnp.stack(jac_cols, axis=-1)


def _prepare(robot: Robot, q, qd, gravity_b):
    """Casts inputs to q's dtype, broadcasts them and flattens the batch."""
    q = jnp.asarray(q)
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.float32)
    qd = jnp.asarray(qd, q.dtype)
    if gravity_b is None:
        gravity_b = GRAVITY_DIRECTION_LEVEL
    g = jnp.asarray(gravity_b, q.dtype) * jnp.asarray(robot.gravity_mps2, q.dtype)
    batch = jnp.broadcast_shapes(q.shape[:-1], qd.shape[:-1], g.shape[:-1])
    q = jnp.broadcast_to(q, batch + (12,)).reshape(-1, 4, 3)
    qd = jnp.broadcast_to(qd, batch + (12,)).reshape(-1, 4, 3)
    g = jnp.broadcast_to(g, batch + (3,)).reshape(-1, 3)
    return q, qd, g, batch


def _all_leg_terms(robot: Robot, q, qd, g):
    """(N, 4, 3) h and (N, 4, 3, 3) J for flat inputs q, qd (N, 4, 3), g (N, 3)."""
    per_leg = jax.vmap(_leg_terms, in_axes=(0, 0, None, 0))
    return jax.vmap(per_leg, in_axes=(0, 0, 0, None))(q, qd, g, _chain(robot, q.dtype))


def leg_bias_torques(
    robot: Robot, q: jax.Array, qd: jax.Array, gravity_b: jax.Array | None = None
) -> jax.Array:
    """Legs' gravity, Coriolis and centrifugal joint torques h(q, qd).

    The torques that hold every leg at zero joint acceleration with the trunk
    fixed in an inertial frame and gravity along ``gravity_b``, computed by a
    recursive Newton-Euler pass over each leg's 3-link chain (``robot.chain``,
    i.e. the MJCF's masses, COMs and inertias). This is h_i of thesis
    eq. 4.2.7; it equals C MuJoCo's ``qfrc_bias`` of the fixed-trunk model
    (joint damping is a passive force, not part of h).

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad], legs LF, RF, LH, RH x HAA, HFE, KFE.
      qd: (..., 12) joint velocities [rad/s].
      gravity_b: (..., 3) unit gravity direction in B (broadcast against the
        batch); None means level ground, (0, 0, -1). Scaled by ||g|| of the
        robot's model (``robot.gravity_mps2``).

    Returns:
      (..., 12) h [Nm], same order as q; dtype of q.
    """
    q, qd, g, batch = _prepare(robot, q, qd, gravity_b)
    bias, _ = _all_leg_terms(robot, q, qd, g)
    return bias.reshape(batch + (12,))


def _solve_grf(jac: jax.Array, residual: jax.Array) -> jax.Array:
    """F = -(J^T)^{-1} r for one leg; jac (3, 3), residual (3,). See ``estimate_grf``."""
    eye = jnp.eye(3, dtype=jac.dtype)
    norm2 = jnp.sum(jac * jac)
    det = jnp.dot(jac[0], jnp.cross(jac[1], jac[2]))  # no LAPACK (see kinematics.solve3)
    regular = jnp.abs(det) > _RCOND * norm2**1.5
    # Solve with a harmless matrix where J is near-singular, so that neither the
    # value nor the gradient of the branch not taken is inf/NaN.
    safe = jnp.where(regular, jac, jnp.sqrt(norm2 / 3.0) * eye)
    exact = solve3(safe.T, residual)
    damping = jnp.sqrt(jnp.finfo(jac.dtype).eps) * norm2
    damped = solve3(jac @ jac.T + damping * eye, jac @ residual)
    return -jnp.where(regular, exact, damped)


def estimate_grf(
    robot: Robot, q: jax.Array, qd: jax.Array, tau: jax.Array, gravity_b: jax.Array | None = None
) -> jax.Array:
    """Ground reaction forces on the feet estimated from joint torques.

    Thesis eq. 4.2.7 with zero joint accelerations and the trunk treated as
    fixed: F_i = -(J_i(q_i)^T)^{-1} (tau_i - h_i(q, qd)).

    J_i^T F_i = -(tau_i - h_i) is solved in closed form (``kinematics.solve3``), exact
    to rounding. J_i is singular only when the foot lies on the HAA axis (leg
    folded up to trunk height: within the joint limits, never in stance), where
    the force along one direction produces no torque and cannot be observed.
    Where |det J_i| < 1e-3 ||J_i||_F^3 (sigma_min(J_i) below ~1 mm/rad; 0.21 at
    HyQ's nominal pose) the damped least squares
    F_i = -(J_i J_i^T + lambda^2 I)^{-1} J_i (tau_i - h_i),
    lambda^2 = sqrt(eps) ||J_i||_F^2, is returned instead: finite, the
    observable components kept, ~no force along the unobservable direction.
    Values and gradients stay finite everywhere.

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad], legs LF, RF, LH, RH x HAA, HFE, KFE.
      qd: (..., 12) joint velocities [rad/s].
      tau: (..., 12) measured joint torques [Nm].
      gravity_b: (..., 3) unit gravity direction in B; None means level
        ground, (0, 0, -1).

    Returns:
      (..., 4, 3) F_i, force exerted by the ground on foot i, in B [N].
    """
    tau = jnp.asarray(tau)
    batch = jnp.broadcast_shapes(jnp.shape(q)[:-1], jnp.shape(qd)[:-1], tau.shape[:-1])
    if gravity_b is not None:
        batch = jnp.broadcast_shapes(batch, jnp.shape(gravity_b)[:-1])
    q = jnp.broadcast_to(q, batch + (12,))  # so that every input has the full batch
    q, qd, g, _ = _prepare(robot, q, qd, gravity_b)
    tau = jnp.broadcast_to(tau.astype(q.dtype), batch + (12,)).reshape(-1, 4, 3)
    bias, jac = _all_leg_terms(robot, q, qd, g)
    force = jax.vmap(jax.vmap(_solve_grf))(jac, tau - bias)
    return force.reshape(batch + (4, 3))


def estimate_contact(
    robot: Robot,
    q: jax.Array,
    qd: jax.Array,
    tau: jax.Array,
    gravity_b: jax.Array | None = None,
    f_min: float | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Estimated GRFs and contact status from joint torques.

    Thesis eq. 4.2.7-4.2.8: alpha_i = ||F_i|| > F_min.

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad], legs LF, RF, LH, RH x HAA, HFE, KFE.
      qd: (..., 12) joint velocities [rad/s].
      tau: (..., 12) measured joint torques [Nm].
      gravity_b: (..., 3) unit gravity direction in B; None means level
        ground, (0, 0, -1).
      f_min: contact force threshold F_min [N] (config ``contact_f_min``); None:
        the robot's default (``robot.defaults.contact_f_min_n``, from its weight).

    Returns:
      (force_b, contact): force_b (..., 4, 3) estimated ground reaction force
      on each foot in B [N] (``estimate_grf``); contact (..., 4) bool, alpha_i.
    """
    if f_min is None:
        f_min = robot.defaults.contact_f_min_n
    force_b = estimate_grf(robot, q, qd, tau, gravity_b)
    contact = jnp.linalg.norm(force_b, axis=-1) > f_min
    return force_b, contact


def force_ratio(force_b, f_min: float):
    """The ratio ||F|| / F_min of estimated GRFs (the estimator's flag gate, SPEC §3).

    The readers' ``contact_force_ratio``: the contact estimate is ||F|| > F_min,
    so r > 1 is contact and r in (φ, 1] a foot that carries less than F_min
    (``jaxslip.detect.estimator.flag_gate``).

    Args:
      force_b: (..., 4, 3) estimated ground reaction forces [N] (``estimate_grf``):
        numpy (a log on the host) or a JAX array (the dataset's chunks, on the device).
      f_min: F_min [N] of the contact estimate.

    Returns:
      (..., 4): float64 numpy for numpy forces; a JAX array of the forces' dtype for JAX ones.
    """
    if isinstance(force_b, jax.Array):  # traced or on a device: stays there
        return jnp.linalg.norm(force_b, axis=-1) / f_min
    return np.linalg.norm(np.asarray(force_b, np.float64), axis=-1) / float(f_min)
