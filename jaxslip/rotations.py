"""Rotations shared by the model and the detectors (numpy and jax.numpy only).

Imports neither MuJoCo nor MJX, so ``jaxslip.detect`` can use it on robot
logs without the simulator; ``jaxslip.model`` uses it for the trunk attitude
and for the MJCF's body orientations.
"""

import jax
import jax.numpy as jnp
import numpy as np


def quat_to_mat(quat: jax.Array | np.ndarray) -> jax.Array | np.ndarray:
    """Rotation matrices of unit quaternions (w, x, y, z), rotating B into W.

    The quaternion is normalised first. A numpy array is converted with
    numpy in its own dtype (float64 model constants stay float64); anything
    else (jax arrays, tracers) with ``jax.numpy``.

    Args:
      quat: (..., 4) quaternions (w, x, y, z).

    Returns:
      (..., 3, 3) rotation matrices R with v_W = R v_B.
    """
    xp = np if isinstance(quat, np.ndarray) else jnp
    quat = xp.asarray(quat)
    quat = quat / xp.linalg.norm(quat, axis=-1, keepdims=True)
    w, x, y, z = (quat[..., i] for i in range(4))
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)


__all__ = ["quat_to_mat"]
