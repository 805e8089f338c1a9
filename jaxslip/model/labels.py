"""Ground-truth contact and slip labels (SPEC §8).

A foot slips at a step when it is truly in contact (the simulator's contact
between the foot geom and the ground carries a normal force above the robot's
``label_contact_min_n``, a fraction of its weight per foot: 10 N for HyQ) and
the velocity of its contact point in W has a horizontal speed above ``v_slip``
(default 0.05 m/s). The raw quantities (normal force, contact-point velocity)
are kept next to the labels so anyone can recompute them with other thresholds.
Slip *events* (maximal runs, gap merging, minimum duration) are derived from
the per-step labels by ``jaxslip.detect.metrics``.
"""

import jax
import jax.numpy as jnp

from jaxslip import rotations
from jaxslip.model import kinematics
from jaxslip.robots.robot import Robot

V_SLIP_MPS = 0.05


def _cross(a: jax.Array, b: jax.Array) -> jax.Array:
    return jnp.cross(a, b)


def contact_point_velocities_w(
    robot: Robot,
    base_quat_w: jax.Array,
    base_vel_w: jax.Array,
    base_angvel_b: jax.Array,
    q: jax.Array,
    qd: jax.Array,
    kin: kinematics.LegKinematics | None = None,
) -> jax.Array:
    """Velocity in W of each foot sphere's lowest point (the contact point).

    x_f^w dot = x_b^w dot + R (x_f^b dot + omega_b x x_f^b)   (thesis eq. 4.1.1)
    for the sphere centre, plus omega_shin x (-r z_W) for the contact point,
    where omega_shin is the lower leg's angular velocity.

    Args:
      robot: the robot (static).
      base_quat_w: (4,) trunk orientation (w, x, y, z).
      base_vel_w: (3,) trunk origin velocity in W [m/s].
      base_angvel_b: (3,) trunk angular velocity in B [rad/s].
      q: (12,) joint angles [rad].
      qd: (12,) joint velocities [rad/s].
      kin: ``kinematics.leg_kinematics(q)`` if already computed.

    Returns:
      (4, 3) contact-point velocities in W [m/s].
    """
    kin = kinematics.leg_kinematics(robot, q) if kin is None else kin
    rot = rotations.quat_to_mat(base_quat_w)
    feet_b = kin.foot_pos
    feet_vel_b = kinematics.foot_velocities(robot, q, qd, kin)
    centre_vel_w = base_vel_w + (feet_vel_b + _cross(base_angvel_b, feet_b)) @ rot.T
    qd_legs = jnp.asarray(qd, feet_b.dtype).reshape(4, 3)
    shin_omega_b = base_angvel_b + sum(kin.axis_b[:, k] * qd_legs[:, k, None] for k in range(3))
    shin_omega_w = shin_omega_b @ rot.T
    down = jnp.array([0.0, 0.0, -robot.foot_radius_m], feet_b.dtype)
    return centre_vel_w + _cross(shin_omega_w, jnp.broadcast_to(down, (4, 3)))


def contact_labels(contact_force_n: jax.Array, f_contact_min: float) -> jax.Array:
    """(..., 4) bool: a foot is truly in contact when its normal force exceeds ``f_contact_min``."""
    return contact_force_n > f_contact_min


def slip_labels(
    contact_force_n: jax.Array,
    foot_vel_w: jax.Array,
    f_contact_min: float,
    v_slip: float = V_SLIP_MPS,
) -> tuple[jax.Array, jax.Array]:
    """Per-leg contact and slip labels from raw simulator quantities.

    Args:
      contact_force_n: (..., 4) normal contact force of each foot [N].
      foot_vel_w: (..., 4, 3) contact-point velocities in W [m/s].
      f_contact_min: normal force above which a foot is in contact [N]
        (``robot.defaults.label_contact_min_n``).
      v_slip: horizontal speed above which a foot in contact slips [m/s].

    Returns:
      (contact_true (..., 4) bool, slip_label (..., 4) bool).
    """
    contact = contact_labels(contact_force_n, f_contact_min)
    speed = jnp.linalg.norm(foot_vel_w[..., :2], axis=-1)
    return contact, contact & (speed > v_slip)
