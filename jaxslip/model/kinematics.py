"""Leg kinematics of HyQ in the base frame B, derived from the shipped MJCF.

Each leg is the serial chain trunk -> hip assembly (HAA) -> upper leg (HFE)
-> lower leg (KFE) -> foot site. Body offsets, orientations and joint axes are
read from ``hyq_model()`` once, so the functions here agree with MuJoCo by
construction; tests check them against ``site_xpos`` and ``mj_jacSite``.
(The thesis's Appendix B matrices have typos; nothing here comes from them.)

All functions are pure, jit- and vmap-able, and accept any leading batch
shape. Constants are cast to the dtype of ``q``, so float64 inputs (with
``jax_enable_x64``) give float64 results.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip.model import hyq


class LegChain(NamedTuple):
    """Static description of the four legs' serial chains (numpy, float64).

    Attributes:
      body_pos: (4, 3, 3) body origin of [hip, upper, lower] in its parent [m].
      body_rot: (4, 3, 3, 3) rotation of each body frame relative to its parent.
      joint_axis: (4, 3, 3) joint axis in each body's own frame (unit).
      foot_pos: (4, 3) foot site in the lower-leg frame [m].
      mass: (4, 3) link masses [kg].
      com: (4, 3, 3) link centres of mass in the link frame [m].
      inertia: (4, 3, 3, 3) link inertia about the COM, in the link frame [kg m^2].
    """

    body_pos: np.ndarray
    body_rot: np.ndarray
    joint_axis: np.ndarray
    foot_pos: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray


def _quat_to_mat(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@functools.cache
def leg_chain() -> LegChain:
    """Reads the legs' kinematic and inertial parameters from the shipped MJCF."""
    model = hyq.hyq_model()
    shapes = {k: [] for k in LegChain._fields}
    for leg, site in zip(hyq.LEGS, hyq.FOOT_SITES, strict=True):
        pos, rot, axis, mass, com, inertia = [], [], [], [], [], []
        for j in hyq.JOINTS_PER_LEG:
            jnt = model.joint(f"{leg.lower()}_{j.lower()}_joint")
            if np.any(jnt.pos != 0):
                raise ValueError(f"joint {jnt.name} is not at its body origin")
            body = model.body(jnt.bodyid[0])
            pos.append(body.pos.copy())
            rot.append(_quat_to_mat(body.quat))
            axis.append(jnt.axis.copy())
            mass.append(body.mass[0])
            com.append(body.ipos.copy())
            r_i = _quat_to_mat(body.iquat)
            inertia.append(r_i @ np.diag(body.inertia) @ r_i.T)
        foot = model.site(site)
        if foot.bodyid[0] != jnt.bodyid[0]:
            raise ValueError(f"site {site} is not on the lower leg")
        for key, val in zip(
            LegChain._fields, (pos, rot, axis, foot.pos.copy(), mass, com, inertia), strict=True
        ):
            shapes[key].append(np.asarray(val, dtype=np.float64))
    return LegChain(**{k: np.stack(v) for k, v in shapes.items()})


def _axis_angle(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Rotation matrix (3, 3) about a unit axis by angle [rad] (Rodrigues)."""
    x, y, z = axis
    k = jnp.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]], dtype=angle.dtype)
    s, c = jnp.sin(angle), jnp.cos(angle)
    return jnp.eye(3, dtype=angle.dtype) + s * k + (1.0 - c) * (k @ k)


def leg_link_frames(q_leg: jax.Array, leg: int) -> tuple[jax.Array, jax.Array]:
    """Link frames of one leg in B.

    Args:
      q_leg: (3,) joint angles HAA, HFE, KFE [rad].
      leg: leg index 0..3 (LF, RF, LH, RH), static.

    Returns:
      (B_R_links (3, 3, 3), B_p_links (3, 3)): rotation and origin of the hip,
      upper-leg and lower-leg frames (after their joint rotation) in B [m].
    """
    chain = leg_chain()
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


def leg_foot_position(q_leg: jax.Array, leg: int) -> jax.Array:
    """Foot position of one leg in B: x_f^b = FK(q_leg) [m], shape (3,)."""
    rots, poss = leg_link_frames(q_leg, leg)
    return poss[2] + rots[2] @ jnp.asarray(leg_chain().foot_pos[leg], q_leg.dtype)


def leg_jacobian(q_leg: jax.Array, leg: int) -> jax.Array:
    """Foot Jacobian of one leg, d x_f^b / d q_leg, shape (3, 3) [m/rad]."""
    return jax.jacfwd(leg_foot_position)(q_leg, leg)


def _per_leg(fn, q: jax.Array) -> jax.Array:
    """Applies fn(q_leg, leg) to each leg of q (..., 12) and stacks on axis -2/-3."""
    q = jnp.asarray(q)
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.float32)
    batch = q.shape[:-1]
    q_legs = q.reshape(-1, 4, 3)
    out = jnp.stack([jax.vmap(fn, in_axes=(0, None))(q_legs[:, i], i) for i in range(4)], axis=1)
    return out.reshape(batch + out.shape[1:])


def foot_positions(q: jax.Array) -> jax.Array:
    """Foot positions in the base frame B.

    Args:
      q: (..., 12) joint angles [rad], legs LF, RF, LH, RH x HAA, HFE, KFE.

    Returns:
      (..., 4, 3) x_f^b, foot-site positions in B [m] (SPEC §2).
    """
    return _per_leg(leg_foot_position, q)


def leg_jacobians(q: jax.Array) -> jax.Array:
    """Per-leg foot Jacobians J_i(q_i) in B, shape (..., 4, 3, 3) [m/rad]."""
    return _per_leg(leg_jacobian, q)


def foot_velocities(q: jax.Array, qd: jax.Array) -> jax.Array:
    """Foot velocities relative to the trunk, in B: x_f^b dot = J(q) q dot.

    Args:
      q: (..., 12) joint angles [rad].
      qd: (..., 12) joint velocities [rad/s].

    Returns:
      (..., 4, 3) foot velocities in B [m/s] (SPEC §2).
    """
    jac = leg_jacobians(q)
    qd = jnp.asarray(qd, dtype=jac.dtype).reshape(qd.shape[:-1] + (4, 3))
    return jnp.einsum("...ij,...j->...i", jac, qd)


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
