"""Synthetic foot-level logs for the detection tests (no simulator needed)."""

import numpy as np

T_SAMPLES = 400
DT = 0.001


def crawl_contact(n: int, period: int = 200) -> np.ndarray:
    """(n, 4) crawl contact: one leg in swing at a time, order LH, LF, RH, RF."""
    phase = (np.arange(n) % period) * 4 // period  # 0..3
    order = [2, 0, 3, 1]  # LH, LF, RH, RF
    contact = np.ones((n, 4), bool)
    for k, leg in enumerate(order):
        contact[phase == k, leg] = False
    return contact


def trot_contact(n: int, period: int = 200) -> np.ndarray:
    """(n, 4) trot contact: LF+RH, then RF+LH."""
    first = (np.arange(n) % period) < period // 2
    return np.stack([first, ~first, ~first, first], axis=1)


def synthetic_log(rng, n=T_SAMPLES, gait="crawl", slip_leg=0, slip=(150, 260), uniform=True):
    """Foot-level log: the body moves at 0.05 m/s, stance feet track well, one leg slides in y.

    Returns a dict with SPEC §10 names plus ``label`` (T, 4) true slip steps.
    """
    if uniform:
        t = np.arange(n) * DT
    else:
        t = np.cumsum(rng.uniform(0.8 * DT, 1.2 * DT, n))
    contact = crawl_contact(n) if gait == "crawl" else trot_contact(n)
    vel_des = np.zeros((n, 4, 3))
    vel_des[..., 0] = np.where(contact, -0.05, 0.3)  # stance feet move back in B
    vel_des[..., 2] = np.where(contact, 0.0, 0.1)
    vel = vel_des + rng.normal(0.0, 0.01, (n, 4, 3))
    pos_des = np.tile(
        np.array(
            [[0.37, 0.2, -0.55], [0.37, -0.2, -0.55], [-0.37, 0.2, -0.55], [-0.37, -0.2, -0.55]]
        ),
        (n, 1, 1),
    )
    pos = pos_des + rng.normal(0.0, 0.002, (n, 4, 3))
    label = np.zeros((n, 4), bool)
    if slip_leg is not None:
        k0, k1 = slip
        vel[k0:k1, slip_leg, 1] += 0.6  # slides along y at 0.6 m/s
        drift = np.clip(np.arange(n) - k0, 0, k1 - k0) * DT * 0.6
        pos[:, slip_leg, 1] += drift  # and the foot moves away from where it should be
        label[k0:k1, slip_leg] = contact[k0:k1, slip_leg]
    return {
        "t": t,
        "foot_pos_b": pos,
        "foot_vel_b": vel,
        "foot_pos_des_b": pos_des,
        "foot_vel_des_b": vel_des,
        "contact": contact,
        "label": label,
    }


def numpy_detector(log, margin_m, eps_v, eps_p, cutoff_hz, eps_v_percentile=None):
    """Straightforward numpy reference of SPEC §4/§10 (float64)."""
    e = (log["foot_vel_des_b"] - log["foot_vel_b"]) / (np.abs(log["foot_vel_des_b"]) + margin_m)
    dv = np.sqrt((e**2).sum(-1))
    dp = np.abs(
        np.linalg.norm(log["foot_pos_des_b"], axis=-1) - np.linalg.norm(log["foot_pos_b"], axis=-1)
    )
    t = log["t"]
    if cutoff_hz is not None:
        rc = 1.0 / (2 * np.pi * cutoff_hz)
        for x in (dv, dp):
            for k in range(1, len(t)):
                a = (t[k] - t[k - 1]) / (rc + t[k] - t[k - 1])
                x[k] = x[k - 1] + a * (x[k] - x[k - 1])
    contact = log["contact"]
    if eps_v_percentile is not None:
        eps_v = np.array([np.percentile(dv[contact[:, i], i], eps_v_percentile) for i in range(4)])
    eps_v = np.broadcast_to(np.asarray(eps_v, float), (4,))
    return contact & (dv > eps_v) & (dp > eps_p), dv, dp, eps_v


def with_imu(log, rng, gyro_noise=0.01, acc_noise=0.05):
    """``log`` plus IMU readings of a level trunk moving at constant velocity (SPEC §11 keys).

    ``imu_gyro_b`` (T, 3) [rad/s] and ``imu_acc_b`` (T, 3) specific force [m/s²] are
    noise around 0 and (0, 0, 9.81); ``gravity_b`` (T, 3) is (0, 0, -1) and
    ``base_quat_w`` (T, 4) the identity.
    """
    n = log["t"].shape[0]
    out = dict(log)
    out["imu_gyro_b"] = rng.normal(0.0, gyro_noise, (n, 3))
    out["imu_acc_b"] = np.array([0.0, 0.0, 9.81]) + rng.normal(0.0, acc_noise, (n, 3))
    out["gravity_b"] = np.tile([0.0, 0.0, -1.0], (n, 1))
    out["base_quat_w"] = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return out


def with_force_ratio(log, ramp=19, stance=1.5):
    """``log`` plus a ``contact_force_ratio`` (T, 4) consistent with its contact.

    ``stance`` in contact; outside it 1 − d / ``ramp`` (at least 0), d the samples to the
    nearest contact sample: below F_min, but above F_min / 2 for ~``ramp / 2`` samples
    around each touchdown and lift-off (where the estimator's flag gate φ = ½ opens).
    """
    contact = np.asarray(log["contact"], bool)
    n = contact.shape[0]
    idx = np.arange(n)
    ratio = np.empty((n, 4))
    for leg in range(4):
        on = idx[contact[:, leg]]
        d = np.min(np.abs(idx[:, None] - on[None, :]), axis=1) if on.size else np.full(n, n)
        ratio[:, leg] = np.where(contact[:, leg], stance, np.maximum(0.0, 1.0 - d / ramp))
    return {**log, "contact_force_ratio": ratio}
