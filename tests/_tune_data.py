"""Small synthetic datasets in the jaxslip dataset format, with realistic slip structure.

A tiny numpy model of foot velocities in B: stance feet track the desired
velocity (moving backwards at the trunk speed) with noise and a touchdown
transient; on "ice" a stance foot slides sideways (speed ramping up over
~20 ms, then sliding for 80-250 ms), so its velocity deviates from the desired
one and its position drifts from the desired position. Labels are true
contact & sliding, as in SPEC §8. No simulator needed.
"""

import numpy as np

from jaxslip.data import DatasetWriter

DT = 0.001
NOMINAL = np.array(
    [[0.37, 0.2, -0.55], [0.37, -0.2, -0.55], [-0.37, 0.2, -0.55], [-0.37, -0.2, -0.55]]
)


def _contact(n, gait, period, offset):
    k = (np.arange(n) + offset) % period
    if gait == "crawl":
        phase = k * 4 // period
        contact = np.ones((n, 4), bool)
        for i, leg in enumerate((2, 0, 3, 1)):  # LH, LF, RH, RF
            contact[phase == i, leg] = False
        return contact
    first = k < period // 2
    return np.stack([first, ~first, ~first, first], axis=1)


def rollout(rng, n, gait="crawl", n_slips=3, noise=0.02, valid=True):
    """One rollout: dict of (T, ...) arrays named as in the dataset."""
    period = 800 if gait == "crawl" else 400
    contact = _contact(n, gait, period, int(rng.integers(period)))
    speed = rng.uniform(0.02, 0.3)
    vel_des = np.zeros((n, 4, 3))
    vel_des[..., 0] = np.where(contact, -speed, 3 * speed + 0.2)
    vel_des[..., 2] = np.where(contact, 0.0, 0.15 * np.sin(np.arange(n) * 0.05)[:, None])
    vel = vel_des + rng.normal(0.0, noise, (n, 4, 3))
    # touchdown transient: the foot arrives with a small velocity error that decays in ~15 ms
    touchdown = contact & ~np.roll(contact, 1, axis=0)
    for k, leg in zip(*np.nonzero(touchdown), strict=True):
        m = min(30, n - k)
        vel[k : k + m, leg, :] += rng.normal(0.0, 0.05, 3) * np.exp(-np.arange(m) / 8.0)[:, None]
    pos_des = np.broadcast_to(NOMINAL, (n, 4, 3)).copy()
    pos = pos_des + rng.normal(0.0, 0.001, (n, 4, 3))
    label = np.zeros((n, 4), bool)
    mu = np.full((n, 4), rng.uniform(0.6, 1.2))
    for _ in range(n_slips):
        leg = int(rng.integers(4))
        stance_idx = np.nonzero(contact[:, leg])[0]
        if stance_idx.size == 0:
            continue
        k0 = int(rng.choice(stance_idx))
        k1 = min(n, k0 + int(rng.integers(80, 250)))
        run = np.arange(k0, k1)
        run = run[contact[run, leg]]
        if run.size < 20:
            continue
        k1 = run[-1] + 1
        ramp = np.clip((np.arange(k1 - k0) + 1) / 20.0, 0.0, 1.0)  # speed ramps up in 20 ms
        slide = rng.uniform(0.15, 0.5) * ramp * rng.choice([-1.0, 1.0])
        vel[k0:k1, leg, 1] += slide
        pos[k0:k1, leg, 1] += np.cumsum(slide) * DT * np.sign(NOMINAL[leg, 1])
        label[k0:k1, leg] = contact[k0:k1, leg] & (np.abs(slide) > 0.05)
        mu[k0:k1, leg] = rng.uniform(0.03, 0.15)
    base_vel = np.zeros((n, 3))
    base_vel[:, 0] = speed
    return {
        "foot_pos_b": pos.astype(np.float32),
        "foot_vel_b": vel.astype(np.float32),
        "foot_pos_des_b": pos_des.astype(np.float32),
        "foot_vel_des_b": vel_des.astype(np.float32),
        "contact_true": contact,
        "stance_planned": contact,
        "slip_label": label,
        "foot_mu": mu.astype(np.float32),
        "base_vel_w": base_vel.astype(np.float32),
        "base_quat_w": np.tile(np.float32([1, 0, 0, 0]), (n, 1)),  # level, heading +x
        "imu_gyro_b": rng.normal(0.0, 0.01, (n, 3)).astype(np.float32),
        "imu_acc_b": (np.float32([0, 0, 9.81]) + rng.normal(0.0, 0.05, (n, 3))).astype(np.float32),
        "gravity_b": np.tile(np.float32([0, 0, -1]), (n, 1)),  # level trunk
        "valid": np.bool_(valid),
    }


def write_dataset(path, seed=0, rollouts=8, samples=2000, invalid=(), chunk=4, robot=None):
    """Writes a synthetic dataset (crawl and trot alternating) with DatasetWriter.

    Args:
      invalid: indices of rollouts marked invalid (``valid = False``).
      robot: a ``Robot`` to record in the manifest (default: none, as datasets
        written before robots were recorded).
    """
    rng = np.random.default_rng(seed)
    head = {"scenario": "synthetic", "seed": seed, "rollouts": rollouts, "seconds": samples * DT,
            "config": {}, "labels": {"v_slip": 0.05}}  # fmt: skip
    if robot is not None:
        head["robot"] = robot.to_config()
    writer = DatasetWriter(path, head)
    t = np.arange(samples) * DT
    for c, first in enumerate(range(0, rollouts, chunk)):
        idx = list(range(first, min(first + chunk, rollouts)))
        rolls = [
            rollout(rng, samples, "crawl" if i % 2 == 0 else "trot", valid=i not in invalid)
            for i in idx
        ]
        arrays = {k: np.stack([r[k] for r in rolls]) for k in rolls[0]}
        arrays["t"] = t
        arrays["rollout_index"] = np.asarray(idx, np.int64)
        writer.write_chunk(c, arrays)
    return writer.finish()
