"""The series a dataset holds: always loaded, derived on reading, stored as float16.

A dataset need not store what its readers can compute: the feet in B
(``DERIVED``) are read as the forward kinematics of the stored joints
(``with_derived``). Some series are stored as float16 (``STORED_HALF``) and
read back as float32 (``widen``).
"""

import numpy as np

from jaxslip.data.manifest import robot_of_manifest

ALWAYS_LOADED = ("t", "valid", "rollout_index")  # loaded whatever keys are asked for
#: Series a dataset need not store, each with the stored series it is read from: the feet
#: in B are the forward kinematics of the measured joints (SPEC §2, ``kinematics.feet_b``,
#: as the simulator computes them), read with the dataset's robot.
DERIVED = {"foot_pos_b": ("q",), "foot_vel_b": ("q", "qd")}
_DERIVE_ROLLOUTS = 128  # rollouts whose feet are computed at once (bounded memory)
#: Series a dataset stores as float16 (half the bytes; read back as float32, ``widen``):
#: those whose rounding to float16 changes no flag, count or metric of the frozen tests,
#: each alone and all together (with the derived feet); the rest stay float32 (q, qd,
#: foot_pos_des_b, base_quat_w change flags in float16, foot_vel_des_b a calibrated sweep's
#: counts; bfloat16 changes flags for 8 of the 13 series, tau's among them).
#: BENCHMARKS.md, "The data path (issue 31)".
STORED_HALF = ("tau", "gravity_b", "imu_gyro_b", "imu_acc_b", "base_vel_w", "foot_mu")


def widen(arrays: dict) -> dict:
    """``arrays`` with every float16 one as float32 (numpy or JAX: where it is)."""
    return {k: v.astype(np.float32) if v.dtype == np.float16 else v for k, v in arrays.items()}


def derivable(stored) -> set[str]:
    """The ``DERIVED`` series that arrays ``stored`` give without storing them."""
    stored = set(stored)
    return {k for k, src in DERIVED.items() if k not in stored and set(src) <= stored}


def _stored_for(keys: list[str] | None, stored) -> list[str] | None:
    """The stored arrays to read for ``keys``: a derived series' sources in its place."""
    if keys is None:
        return None
    wanted = set(keys)
    for k in derivable(stored) & wanted:
        wanted = (wanted - {k}) | set(DERIVED[k])
    return sorted(wanted)


def with_derived(arrays: dict, keys: list[str] | None, manifest: dict, source: str,
                 stored=None) -> dict:  # fmt: skip
    """``arrays`` read for ``keys`` (None: all), with the ``DERIVED`` series asked for added.

    Sources read only to derive a series are dropped again. Host (numpy) arrays are
    derived in blocks of ``_DERIVE_ROLLOUTS`` rollouts and come back to the host; JAX
    arrays stay on their device (``jaxslip.on_device.Simulation``).

    Args:
      arrays: the arrays read (a derived series' sources among them).
      keys: the series asked for (None: all there are).
      manifest: the dataset's manifest (its robot's kinematics).
      source: the dataset's name, for errors.
      stored: the series the dataset stores (default: those of ``arrays``).
    """
    stored = arrays if stored is None else stored
    want = sorted(derivable(stored) if keys is None else derivable(stored) & set(keys))
    if not want:
        return arrays
    from jaxslip.model import kinematics

    feet = kinematics.jitted_feet_b(robot_of_manifest(manifest, source))
    q = arrays["q"]
    qd = arrays["qd"] if "qd" in arrays else q * 0
    if not isinstance(q, np.ndarray):  # on the device: at once, no copy to the host
        pos, vel = feet(q, qd)
    else:
        n, block = q.shape[0], min(_DERIVE_ROLLOUTS, q.shape[0])
        parts = []
        for i in range(0, n, block):  # one compiled shape: the last block padded
            rows = slice(i, min(i + block, n))
            pad = [(0, block - (rows.stop - i))] + [(0, 0)] * (q.ndim - 1)
            p, v = feet(np.pad(q[rows], pad), np.pad(qd[rows], pad))
            parts.append((np.asarray(p)[: rows.stop - i], np.asarray(v)[: rows.stop - i]))
        pos, vel = (np.concatenate([x[j] for x in parts]) for j in (0, 1))
    derived = {"foot_pos_b": pos, "foot_vel_b": vel}
    out = {k: v for k, v in arrays.items() if keys is None or k in keys or k in ALWAYS_LOADED}
    return out | {k: derived[k] for k in want}
