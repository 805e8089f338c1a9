"""Leg kinematics in the base frame B, from a robot's kinematic chain.

Each leg is the serial chain trunk -> hip abduction link -> hip flexion link
-> knee link -> foot centre. The chain (``robot.chain``: link offsets,
orientations, joint axes, foot offset) is read from the robot's MJCF once
(``jaxslip.robots``), so the functions here agree with MuJoCo by construction;
tests check them against ``site_xpos`` and ``mj_jacSite`` for every shipped
robot. (The thesis's Appendix B matrices have typos; nothing here comes from
them.) Imports no MuJoCo: a robot read from a config serves the runtime.

All functions are pure, jit- and vmap-able, take the robot first (static under
``jit``) and accept any leading batch shape. Constants are cast to the dtype of
``q``, so float64 inputs (with ``jax_enable_x64``) give float64 results.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip.robots.robot import Chain, Robot

#: The legs' chain type (``jaxslip.robots.Chain``), under its former name.
LegChain = Chain


def _axis_angle(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Rotation matrix (3, 3) about a unit axis by angle [rad] (Rodrigues)."""
    x, y, z = axis
    k = jnp.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]], dtype=angle.dtype)
    s, c = jnp.sin(angle), jnp.cos(angle)
    return jnp.eye(3, dtype=angle.dtype) + s * k + (1.0 - c) * (k @ k)


def leg_link_frames(robot: Robot, q_leg: jax.Array, leg: int) -> tuple[jax.Array, jax.Array]:
    """Link frames of one leg in B.

    Args:
      robot: the robot (static).
      q_leg: (3,) joint angles HAA, HFE, KFE [rad].
      leg: leg index 0..3 (LF, RF, LH, RH), static.

    Returns:
      (B_R_links (3, 3, 3), B_p_links (3, 3)): rotation and origin of the hip,
      upper-leg and lower-leg frames (after their joint rotation) in B [m].
    """
    chain = robot.chain
    dtype = q_leg.dtype
    rot = jnp.eye(3, dtype=dtype)
    pos = jnp.zeros(3, dtype=dtype)
    rots, poss = [], []
    for k in range(3):
        pos = pos + rot @ jnp.asarray(chain.body_pos[leg, k], dtype)
        rot = (
            rot
            @ jnp.asarray(chain.body_rot[leg, k], dtype)
            @ _axis_angle(jnp.asarray(chain.joint_axis[leg, k], dtype), q_leg[k])
        )
        rots.append(rot)
        poss.append(pos)
    return jnp.stack(rots), jnp.stack(poss)


def leg_foot_position(robot: Robot, q_leg: jax.Array, leg: int) -> jax.Array:
    """Foot position of one leg in B: x_f^b = FK(q_leg) [m], shape (3,)."""
    rots, poss = leg_link_frames(robot, q_leg, leg)
    return poss[2] + rots[2] @ jnp.asarray(robot.chain.foot_pos[leg], q_leg.dtype)


def leg_jacobian(robot: Robot, q_leg: jax.Array, leg: int) -> jax.Array:
    """Foot Jacobian of one leg, d x_f^b / d q_leg, shape (3, 3) [m/rad]."""
    return jax.jacfwd(leg_foot_position, argnums=1)(robot, q_leg, leg)


def _matmul(a: jax.Array, b: jax.Array) -> jax.Array:
    """Product a @ b of small (..., n, k) and (..., k, m) matrices, as products and sums.

    XLA makes every ``dot`` (here batched over the legs) a kernel of its own;
    written elementwise, the 3x3 products fuse with their neighbours: the
    controller step ran 2-3x faster on the CPU (``benchmarks/hlo_cost.py``).
    Equal to ``a @ b`` up to round-off.
    """
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)


def _matvec(a: jax.Array, v: jax.Array) -> jax.Array:
    """Product a @ v of small (..., n, k) matrices and (..., k) vectors, elementwise."""
    return jnp.sum(a * v[..., None, :], axis=-1)


class LegKinematics(NamedTuple):
    """The four legs' link frames, feet and foot Jacobians at one q, all in B.

    Attributes:
      link_rot: (..., 4, 3, 3, 3) rotations of the hip, upper- and lower-leg
        frames (after their joint rotation), legs x links.
      link_pos: (..., 4, 3, 3) origins of those frames, i.e. the joints HAA,
        HFE, KFE [m].
      axis_b: (..., 4, 3, 3) the joint axes (unit).
      foot_pos: (..., 4, 3) foot sites x_f^b [m].
      jac: (..., 4, 3, 3) foot Jacobians d x_f^b / d q_leg [m/rad].
    """

    link_rot: jax.Array
    link_pos: jax.Array
    axis_b: jax.Array
    foot_pos: jax.Array
    jac: jax.Array


@functools.cache
def _joint_skews(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Skew matrices K of the joint axes and K @ K, each (4, 3, 3, 3) (float64)."""
    axis = robot.chain.joint_axis
    k = np.zeros(axis.shape + (3,))
    k[..., 0, 1], k[..., 0, 2] = -axis[..., 2], axis[..., 1]
    k[..., 1, 0], k[..., 1, 2] = axis[..., 2], -axis[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -axis[..., 1], axis[..., 0]
    return k, k @ k


def _as_float(q: jax.Array) -> jax.Array:
    q = jnp.asarray(q)
    return q if jnp.issubdtype(q.dtype, jnp.floating) else q.astype(jnp.float32)


def leg_kinematics(robot: Robot, q: jax.Array) -> LegKinematics:
    """Forward kinematics of all four legs at once, with the foot Jacobians.

    The same chain as ``leg_link_frames`` (Rodrigues joint rotations), with
    the legs on an array axis instead of unrolled, and the Jacobian's
    columns from the joint axes (revolute joints at their body origins):
    J_i[:, k] = a_k x (x_f - p_k), as MuJoCo's ``mj_jacSite``; equal to
    ``leg_jacobian`` (forward-mode autodiff) up to round-off. One call gives
    everything the controller and the labels need at one q.

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad].

    Returns:
      ``LegKinematics`` in q's (floating) dtype.
    """
    q = _as_float(q)
    dtype = q.dtype
    chain = robot.chain
    q_legs = q.reshape(q.shape[:-1] + (4, 3))
    k, k2 = (jnp.asarray(x, dtype) for x in _joint_skews(robot))
    s = jnp.sin(q_legs)[..., None, None]
    c = jnp.cos(q_legs)[..., None, None]
    joint_rot = jnp.eye(3, dtype=dtype) + s * k + (1.0 - c) * k2  # (..., 4, 3 joints, 3, 3)
    axes = jnp.asarray(chain.joint_axis, dtype)
    rots, poss, axes_b = [], [], []
    for j in range(3):
        body_pos = jnp.asarray(chain.body_pos[:, j], dtype)
        body_rot = jnp.asarray(chain.body_rot[:, j], dtype)
        if j == 0:  # the trunk frame is B itself
            pos = jnp.broadcast_to(body_pos, q_legs.shape)
            rot = _matmul(body_rot, joint_rot[..., 0, :, :])
        else:
            pos = pos + _matvec(rot, body_pos)
            rot = _matmul(_matmul(rot, body_rot), joint_rot[..., j, :, :])
        rots.append(rot)
        poss.append(pos)
        axes_b.append(_matvec(rot, axes[:, j]))
    foot = pos + _matvec(rot, jnp.asarray(chain.foot_pos, dtype))
    jac = jnp.stack([jnp.cross(a, foot - p) for a, p in zip(axes_b, poss, strict=True)], -1)
    return LegKinematics(
        link_rot=jnp.stack(rots, -3),
        link_pos=jnp.stack(poss, -2),
        axis_b=jnp.stack(axes_b, -2),
        foot_pos=foot,
        jac=jac,
    )


def foot_positions(robot: Robot, q: jax.Array) -> jax.Array:
    """Foot positions in the base frame B.

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad], legs LF, RF, LH, RH x HAA, HFE, KFE.

    Returns:
      (..., 4, 3) x_f^b, foot-site positions in B [m] (SPEC §2).
    """
    return leg_kinematics(robot, q).foot_pos


def leg_jacobians(robot: Robot, q: jax.Array) -> jax.Array:
    """Per-leg foot Jacobians J_i(q_i) in B, shape (..., 4, 3, 3) [m/rad]."""
    return leg_kinematics(robot, q).jac


def foot_velocities(
    robot: Robot, q: jax.Array, qd: jax.Array, kin: LegKinematics | None = None
) -> jax.Array:
    """Foot velocities relative to the trunk, in B: x_f^b dot = J(q) q dot.

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad].
      qd: (..., 12) joint velocities [rad/s].
      kin: ``leg_kinematics(q)`` if already computed.

    Returns:
      (..., 4, 3) foot velocities in B [m/s] (SPEC §2).
    """
    jac = (leg_kinematics(robot, q) if kin is None else kin).jac
    qd = jnp.asarray(qd, dtype=jac.dtype).reshape(qd.shape[:-1] + (4, 3))
    return _matvec(jac, qd)


def feet_b(robot: Robot, q: jax.Array, qd: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Foot positions and velocities in B from the joints (SPEC §2): x_f^b = fk(q), J(q) q dot.

    What the simulator records as ``foot_pos_b`` / ``foot_vel_b`` (of the measured joints) and
    what a dataset or log that stores only the joints is read with.

    Args:
      robot: the robot (static).
      q: (..., 12) joint angles [rad].
      qd: (..., 12) joint velocities [rad/s].

    Returns:
      ((..., 4, 3) foot positions [m], (..., 4, 3) foot velocities [m/s]), in B.
    """
    kin = leg_kinematics(robot, q)
    return kin.foot_pos, foot_velocities(robot, q, qd, kin)


@functools.cache
def jitted_feet_b(robot: Robot):
    """``feet_b`` of one robot, jit-compiled (built on first use)."""
    return jax.jit(functools.partial(feet_b, robot))


def solve3(a: jax.Array, b: jax.Array) -> jax.Array:
    """Solves a x = b for 3x3 systems in closed form (adjugate / determinant).

    Elementwise arithmetic only, so batches of tiny systems vectorise on any
    backend and never reach LAPACK: on 2-core CPUs jaxlib's batched LAPACK
    kernels (``ParallelBatchMap``) were seen to deadlock XLA's thread pool
    for large batches (e.g. the contact estimate over a whole dataset).

    Args:
      a: (..., 3, 3) matrices, assumed well conditioned.
      b: (..., 3) right-hand sides.

    Returns:
      (..., 3) x.
    """
    c0 = jnp.cross(a[..., 1, :], a[..., 2, :])
    c1 = jnp.cross(a[..., 2, :], a[..., 0, :])
    c2 = jnp.cross(a[..., 0, :], a[..., 1, :])
    det = jnp.sum(a[..., 0, :] * c0, axis=-1)
    # inverse = [c0, c1, c2]^T / det (columns of the adjugate)
    x = c0 * b[..., 0:1] + c1 * b[..., 1:2] + c2 * b[..., 2:3]
    return x / det[..., None]


def solve_spd(a: jax.Array, b: jax.Array) -> jax.Array:
    """Solves a x = b for small symmetric positive definite systems (Cholesky).

    An unrolled Cholesky factorisation a = L L^T and two triangular
    substitutions, elementwise arithmetic only (no LAPACK, see ``solve3``);
    the size n is static and small (the controller's 6x6 wrench system:
    about n^3 / 6 multiply-adds and n square roots). Only the lower
    triangle of ``a`` is read.

    Args:
      a: (..., n, n) symmetric positive definite matrices.
      b: (..., n) right-hand sides.

    Returns:
      (..., n) x.
    """
    n = a.shape[-1]
    low = [[None] * n for _ in range(n)]
    inv_diag = [None] * n
    for j in range(n):
        d = a[..., j, j]
        for k in range(j):
            d = d - low[j][k] * low[j][k]
        low[j][j] = jnp.sqrt(d)
        inv_diag[j] = 1.0 / low[j][j]
        for i in range(j + 1, n):
            e = a[..., i, j]
            for k in range(j):
                e = e - low[i][k] * low[j][k]
            low[i][j] = e * inv_diag[j]
    y = [None] * n  # L y = b
    for i in range(n):
        e = b[..., i]
        for k in range(i):
            e = e - low[i][k] * y[k]
        y[i] = e * inv_diag[i]
    x = [None] * n  # L^T x = y
    for i in reversed(range(n)):
        e = y[i]
        for k in range(i + 1, n):
            e = e - low[k][i] * x[k]
        x[i] = e * inv_diag[i]
    return jnp.stack(x, axis=-1)
