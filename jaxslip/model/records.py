"""What a rollout records: each step's ``Record``, derived after the scan from its ``Raw``.

The closed loop (``jaxslip.model.simulate.step``) keeps only raw quantities;
sensor noise, the kinematics of the measured joints, contact-point velocities,
the labels (SPEC §8) and the fall rule are computed here from them, for a whole
time chunk at once (``record``, vmapped over the steps).
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip import schema
from jaxslip.model import controller, kinematics, labels, randomize, sensors
from jaxslip.robots.robot import Robot

#: Everything a rollout can record, in record order (names, shapes, frames and
#: units: ``jaxslip.schema``).
RECORD_KEYS = (
    "q", "qd", "tau", "q_des", "qd_des", "foot_pos_b", "foot_vel_b", "foot_pos_des_b",
    "foot_vel_des_b", "imu_gyro_b", "imu_acc_b", "gravity_b", "stance_planned",
    "contact_true", "contact_force_n", "foot_vel_w", "slip_label", "foot_mu", "base_pos_w",
    "base_quat_w", "base_vel_w",
)  # fmt: skip
#: Per-step outputs of one rollout (SPEC §10 names; one field per ``RECORD_KEYS``
#: entry, shaped as ``jaxslip.schema.shape(name)``): measured sensors (with
#: noise), the controller's targets, the truth and the labels.
Record = NamedTuple("Record", [(k, jax.Array) for k in RECORD_KEYS])
assert all(k in schema.ALL_KEYS for k in RECORD_KEYS)

RECORD_FIELDS = Record._fields  # every field a rollout can record


class Raw(NamedTuple):
    """What the closed loop keeps of one step; ``record`` derives the ``Record`` from it."""

    qpos: jax.Array  # (nq,) true state before the step
    qvel: jax.Array  # (nv,)
    actuator_force: jax.Array  # (12,) what the joint torque sensors read [Nm]
    base_acc_w: jax.Array  # (3,) trunk origin acceleration in W (qacc[:3]) [m/s^2]
    noise_key: jax.Array  # () PRNG key of this step's sensor noise
    q_des: jax.Array  # (12,) [rad]
    qd_des: jax.Array  # (12,) [rad/s]
    foot_pos_des_b: jax.Array  # (4, 3) [m]
    foot_vel_des_b: jax.Array  # (4, 3) [m/s]
    stance_planned: jax.Array  # (4,) bool
    contact_force_n: jax.Array  # (4,) true normal force [N]
    foot_mu: jax.Array  # (4,)


def _take(x: jax.Array, index: tuple[int, ...]) -> jax.Array:
    """``x[..., index]``, as a slice where the indices are contiguous (every robot so far)."""
    first = index[0]
    if index == tuple(range(first, first + len(index))):
        return x[..., first : first + len(index)]
    return x[..., np.asarray(index)]


def joints_of(robot: Robot, qpos: jax.Array, qvel: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(q, qd), each (..., 12) in jaxslip's joint order, from MuJoCo's qpos and qvel."""
    return _take(qpos, robot.qpos_index), _take(qvel, robot.dof_index)


def imu_readings(
    robot: Robot,
    base_quat_w: jax.Array,
    base_angvel_b: jax.Array,
    base_acc_w: jax.Array,
    gravity_w: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """What the model's ``gyro`` and ``accelerometer`` at the IMU site read, from the state.

    The IMU site sits at the trunk origin with the trunk's axes, so the gyro
    reads the trunk's angular velocity in B (the free joint's qvel[3:6]) and
    the accelerometer the specific force R^T (a - g) of the trunk origin,
    a = qacc[:3] (the free joint's translational acceleration in W). Tests
    check both against MuJoCo's sensors.

    Args:
      robot: the robot (static).
      base_quat_w: (4,) trunk orientation (w, x, y, z).
      base_angvel_b: (3,) trunk angular velocity in B [rad/s].
      base_acc_w: (3,) acceleration of the trunk origin in W [m/s^2].
      gravity_w: (3,) gravity in W [m/s^2] (default: the model's; a slope tilts it).

    Returns:
      (gyro_b (3,) [rad/s], acc_b (3,) specific force in B [m/s^2]).
    """
    rot = controller.quat_to_mat(base_quat_w)
    if gravity_w is None:
        gravity_w = _gravity_w(robot)
    gravity_w = jnp.asarray(gravity_w, base_acc_w.dtype)
    return base_angvel_b, rot.T @ (base_acc_w - gravity_w)


@functools.cache
def _gravity_w(robot: Robot) -> np.ndarray:
    """(3,) the model's gravity in W [m/s^2]."""
    return np.asarray(robot.mj_model().opt.gravity, np.float32)


def _upright(robot: Robot, quat: jax.Array, height: jax.Array) -> jax.Array:
    w, x, y, z = quat
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    d = robot.defaults
    return (
        (height > d.fall_height_m)
        & (jnp.abs(roll) < d.fall_angle_rad)
        & (jnp.abs(pitch) < d.fall_angle_rad)
    )


def record(
    robot: Robot,
    noise: sensors.SensorNoise,
    raw: Raw,
    v_slip: float = labels.V_SLIP_MPS,
    factors: dict | None = None,
) -> tuple[Record, jax.Array]:
    """The ``Record`` of one step from its ``Raw``, and whether the robot was fine.

    Sensor readings get their bias and this step's noise; foot positions and
    velocities in B come from the measured joints; the labels from the true
    contact force and contact-point velocity (SPEC §8).

    Args:
      robot: the robot (static).
      noise: the rollout's sensor noise.
      raw: one step's raw quantities.
      v_slip: label threshold [m/s].
      factors: the rollout's factors (``RolloutParams.factors``): a slope's
        gravity, encoder quantisation.

    Returns:
      (record, ok): ok () bool is False once the robot fell (trunk below
      the robot's ``fall_height_m`` or roll/pitch beyond its ``fall_angle_rad``) or diverged
      (any non-finite record: trunk, joints, torques, IMU, labels' inputs).
    """
    base_pos, quat = raw.qpos[:3], raw.qpos[3:7]
    base_vel, angvel_b = raw.qvel[:3], raw.qvel[3:6]
    q, qd = joints_of(robot, raw.qpos, raw.qvel)  # the joint encoders read the joints
    kin = kinematics.leg_kinematics(robot, q)
    foot_vel_w = labels.contact_point_velocities_w(robot, quat, base_vel, angvel_b, q, qd, kin)
    contact, slip = labels.slip_labels(
        raw.contact_force_n, foot_vel_w, robot.defaults.label_contact_min_n, v_slip
    )
    factors = {} if factors is None else factors
    rot = controller.quat_to_mat(quat)
    gravity_w = randomize.slope_gravity_w(robot.gravity_mps2, factors)
    gyro_b, acc_b = imu_readings(robot, quat, angvel_b, raw.base_acc_w, gravity_w)
    down_w = jnp.array([0.0, 0.0, -1.0]) if gravity_w is None else gravity_w / robot.gravity_mps2
    meas = sensors.measure(
        raw.noise_key,
        noise,
        q=q,
        qd=qd,
        tau=raw.actuator_force,
        gyro_b=gyro_b,
        acc_b=acc_b,
        gravity_b=rot.T @ down_w,
    )
    if "encoder_resolution_rad" in factors:
        meas = meas._replace(q=randomize.quantize_encoders(meas.q, factors))
    foot_pos_b, foot_vel_b = kinematics.feet_b(robot, meas.q, meas.qd)
    rec = Record(
        q=meas.q,
        qd=meas.qd,
        tau=meas.tau,
        q_des=raw.q_des,
        qd_des=raw.qd_des,
        foot_pos_b=foot_pos_b,
        foot_vel_b=foot_vel_b,
        foot_pos_des_b=raw.foot_pos_des_b,
        foot_vel_des_b=raw.foot_vel_des_b,
        imu_gyro_b=meas.imu_gyro_b,
        imu_acc_b=meas.imu_acc_b,
        gravity_b=meas.gravity_b,
        stance_planned=raw.stance_planned,
        contact_true=contact,
        contact_force_n=raw.contact_force_n,
        foot_vel_w=foot_vel_w,
        slip_label=slip,
        foot_mu=raw.foot_mu,
        base_pos_w=base_pos,
        base_quat_w=quat,
        base_vel_w=base_vel,
    )
    finite = [jnp.all(jnp.isfinite(x)) for x in rec if jnp.issubdtype(x.dtype, jnp.floating)]
    ok = _upright(robot, quat, base_pos[2]) & functools.reduce(jnp.logical_and, finite)
    return rec, ok
