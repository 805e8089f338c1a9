"""One leg's inverse dynamics with the trunk held fixed: a recursive Newton-Euler pass.

What the contact estimates (``jaxslip.model.contact``, SPEC §3) stand on: per leg,
the joint torques M(q) q̈ + h(q, q̇) of its 3-link chain (``robot.chain``: the MJCF's
masses, COMs and inertias), its foot Jacobian and its foot position, in B.
Pure, jit- and vmap-able.
"""

import jax
import jax.numpy as jnp

from jaxslip.robots.robot import Chain, Robot


def chain_arrays(robot: Robot, dtype) -> Chain:
    """The robot's chain as arrays of dtype, legs on the leading axis."""
    return Chain(*(jnp.asarray(x, dtype) for x in robot.chain))


def axis_rotation(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Rotation (3, 3) about a unit axis by angle [rad] (Rodrigues)."""
    eye = jnp.eye(3, dtype=axis.dtype)
    skew = jnp.cross(axis, eye).T  # skew @ v = axis x v
    s, c = jnp.sin(angle), jnp.cos(angle)
    return c * eye + s * skew + (1.0 - c) * jnp.outer(axis, axis)


def leg_terms(
    q_leg: jax.Array,
    qd_leg: jax.Array,
    gravity_b: jax.Array,
    leg: Chain,
    qdd_leg: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Inverse-dynamics torques, foot Jacobian and foot of one leg, trunk fixed, in B.

    A recursive Newton-Euler pass over the 3-link chain; gravity enters as an
    upward acceleration -g of the base. (With the trunk's IMU instead — specific
    force for -g, the gyro as the base's angular velocity — the contact estimate
    agreed with true contact no better on HyQ and Go1 rollouts, 2026-12-23, so the
    trunk stays fixed.)

    Args:
      q_leg: (3,) joint angles HAA, HFE, KFE [rad].
      qd_leg: (3,) joint velocities [rad/s].
      gravity_b: (3,) gravitational acceleration in B [m/s^2], or minus the
        trunk's specific force.
      leg: one leg's slice of ``robot.chain`` (no leading leg axis).
      qdd_leg: (3,) joint accelerations [rad/s^2]; None: zero (quasi-static, SPEC §3).

    Returns:
      (tau (3,) [Nm], J (3, 3) [m/rad], foot (3,) [m]): M(q) qdd + h(q, qd) of
      the links (no armature), the torques that give the leg the acceleration
      qdd; the foot Jacobian d x_f^b / d q_leg; the foot position x_f^b.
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
        rot = rot @ leg.body_rot[k] @ axis_rotation(leg.joint_axis[k], q_leg[k])
        axis = rot @ leg.joint_axis[k]
        omega_rel = axis * qd_leg[k]
        omega_dot = omega_dot + cross(omega, omega_rel)
        if qdd_leg is not None:
            omega_dot = omega_dot + axis * qdd_leg[k]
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
    return jnp.stack(tau), jnp.stack(jac_cols, axis=-1), foot
