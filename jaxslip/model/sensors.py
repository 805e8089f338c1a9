"""Simulated sensors: every measured quantity is x~ = x + b_x + n_x (SPEC §6).

Each rollout draws constant biases and noise standard deviations within
configured ranges (``NoiseLevels``); each step draws fresh zero-mean Gaussian
noise. Sensors: joint encoders (q, q dot), joint torques, the IMU gyroscope
(omega in B) and accelerometer (specific force a - g in B), and the gravity
direction in B from the attitude estimate.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp


class NoiseLevels(NamedTuple):
    """Upper ends of the per-rollout ranges (each drawn ~ U(0, level) times scale).

    Defaults are typical of HyQ's sensors: 16-bit encoders, torque from load
    cells / pressure sensors, a MEMS IMU.
    """

    q_std: float = 2e-4  # [rad]
    q_bias: float = 1e-3  # [rad]
    qd_std: float = 0.02  # [rad/s]
    tau_std: float = 1.0  # [Nm]
    tau_bias: float = 1.0  # [Nm]
    gyro_std: float = 0.005  # [rad/s]
    gyro_bias: float = 0.005  # [rad/s]
    acc_std: float = 0.05  # [m/s^2]
    acc_bias: float = 0.05  # [m/s^2]
    gravity_std: float = 0.005  # gravity direction estimate [unit vector]


class SensorNoise(NamedTuple):
    """Per-rollout biases and standard deviations."""

    q_bias: jax.Array  # (12,)
    q_std: jax.Array  # ()
    qd_std: jax.Array  # ()
    tau_bias: jax.Array  # (12,)
    tau_std: jax.Array  # ()
    gyro_bias: jax.Array  # (3,)
    gyro_std: jax.Array  # ()
    acc_bias: jax.Array  # (3,)
    acc_std: jax.Array  # ()
    gravity_std: jax.Array  # ()


def sample_noise(key: jax.Array, levels: NoiseLevels, scale: jax.Array = 1.0) -> SensorNoise:
    """Draws one rollout's sensor biases and noise levels.

    Args:
      key: PRNG key.
      levels: upper ends of the ranges.
      scale: () multiplies every level (0 = ideal sensors).
    """
    keys = iter(jax.random.split(key, 10))
    u = lambda: jax.random.uniform(next(keys))  # noqa: E731  level fraction ~ U(0, 1)

    def bias(level, n):
        # bias ~ U(-level, level) per channel
        return scale * level * jax.random.uniform(next(keys), (n,), minval=-1.0, maxval=1.0)

    return SensorNoise(
        q_bias=bias(levels.q_bias, 12),
        q_std=scale * levels.q_std * u(),
        qd_std=scale * levels.qd_std * u(),
        tau_bias=bias(levels.tau_bias, 12),
        tau_std=scale * levels.tau_std * u(),
        gyro_bias=bias(levels.gyro_bias, 3),
        gyro_std=scale * levels.gyro_std * u(),
        acc_bias=bias(levels.acc_bias, 3),
        acc_std=scale * levels.acc_std * u(),
        gravity_std=scale * levels.gravity_std * u(),
    )


def ideal() -> SensorNoise:
    """Noise-free, bias-free sensors."""
    z3, z12, z = jnp.zeros(3), jnp.zeros(12), jnp.float32(0.0)
    return SensorNoise(z12, z, z, z12, z, z3, z, z3, z, z)


class Measurement(NamedTuple):
    """What the robot's sensors report at one step."""

    q: jax.Array  # (12,) [rad]
    qd: jax.Array  # (12,) [rad/s]
    tau: jax.Array  # (12,) [Nm]
    imu_gyro_b: jax.Array  # (3,) [rad/s]
    imu_acc_b: jax.Array  # (3,) specific force [m/s^2]
    gravity_b: jax.Array  # (3,) unit gravity direction in B


def measure(
    key: jax.Array,
    noise: SensorNoise,
    q: jax.Array,
    qd: jax.Array,
    tau: jax.Array,
    gyro_b: jax.Array,
    acc_b: jax.Array,
    gravity_b: jax.Array,
) -> Measurement:
    """Adds bias and fresh Gaussian noise to true values (SPEC §6)."""
    k = jax.random.split(key, 6)
    n = lambda i, shape: jax.random.normal(k[i], shape)  # noqa: E731
    grav = gravity_b + noise.gravity_std * n(5, (3,))
    return Measurement(
        q=q + noise.q_bias + noise.q_std * n(0, (12,)),
        qd=qd + noise.qd_std * n(1, (12,)),
        tau=tau + noise.tau_bias + noise.tau_std * n(2, (12,)),
        imu_gyro_b=gyro_b + noise.gyro_bias + noise.gyro_std * n(3, (3,)),
        imu_acc_b=acc_b + noise.acc_bias + noise.acc_std * n(4, (3,)),
        gravity_b=grav / jnp.linalg.norm(grav),
    )


# ------------------------------------------------------ the log's sensors and clock
#
# What happens to a log between the sensors and the file, applied on the host to
# a chunk of simulated rollouts (numpy; ``jaxslip.generate``), for the factors of
# ``jaxslip.model.randomize`` that are active: the IMU's delay behind the
# encoders and its bias random walks (per rollout, from the rollout's factors and
# a generator seeded by (seed, rollout index)), then the log's rate, timestamp
# jitter and dropped samples (per dataset: every rollout of a dataset shares its
# time axis, so one draw from the dataset seed).

#: Keys the IMU delay shifts: the IMU readings and the attitude estimate derived from them.
IMU_LOG_KEYS = ("imu_gyro_b", "imu_acc_b", "gravity_b")


def _rng(seed: int, *tags: int):
    import numpy as np

    return np.random.default_rng([int(seed), *map(int, tags)])


def delay_samples(series, steps: int):
    """``series`` (T, ...) delayed by ``steps`` samples: x'_k = x_{k - steps}, held at the start."""
    import numpy as np

    if steps <= 0:
        return series
    steps = min(steps, series.shape[0])
    return np.concatenate([np.repeat(series[:1], steps, axis=0), series[:-steps]], axis=0)


def imu_degrade(arrays: dict, factors: dict, dt: float, seed: int) -> dict:
    """The IMU's delay and bias random walks, per rollout (host, numpy, in place).

    Args:
      arrays: a chunk's (N, T, ...) arrays, with ``rollout_index`` (N,).
      factors: (N,) host arrays of the active per-rollout factors
        (``randomize.draw``): ``imu_delay_s``, ``acc_bias_walk``, ``gyro_bias_walk``.
      dt: the simulation's sample interval [s].
      seed: the dataset seed (the random walks' generator: (seed, rollout, 7)).

    Returns:
      ``arrays``.
    """
    import numpy as np

    n = arrays["rollout_index"].shape[0]
    if "imu_delay_s" in factors:
        for i in range(n):
            steps = int(round(float(factors["imu_delay_s"][i]) / dt))
            for key in IMU_LOG_KEYS:
                if key in arrays:
                    arrays[key][i] = delay_samples(arrays[key][i], steps)
    for key, factor in (("imu_acc_b", "acc_bias_walk"), ("imu_gyro_b", "gyro_bias_walk")):
        if factor not in factors or key not in arrays:
            continue
        t_len = arrays[key].shape[1]
        for i in range(n):
            rng = _rng(seed, int(arrays["rollout_index"][i]), 7, key == "imu_gyro_b")
            steps = rng.normal(0.0, 1.0, (t_len, 3)) * float(factors[factor][i]) * np.sqrt(dt)
            arrays[key][i] += np.cumsum(steps, axis=0).astype(arrays[key].dtype)
    return arrays


def log_clock(t_sim, rate_hz: float, jitter_s: float, drop_rate: float, seed: int):
    """The rows a log keeps of the simulated samples, and their time stamps (per dataset).

    Args:
      t_sim: (T,) the simulation's sample times [s].
      rate_hz: the log's rate (0: the simulation's).
      jitter_s: standard deviation of each stamp's error [s] (kept strictly increasing).
      drop_rate: share of the kept samples then dropped (never the first two).
      seed: the dataset seed (generator (seed, 11)).

    Returns:
      (rows (T',) int indices into the simulation's samples, t (T',) float64 stamps).
    """
    import numpy as np

    dt = float(t_sim[1] - t_sim[0])
    rows = np.arange(len(t_sim))
    if rate_hz > 0:
        step = 1.0 / rate_hz
        rows = np.unique(np.round(np.arange(0.0, t_sim[-1] + 0.5 * dt, step) / dt).astype(int))
        rows = rows[rows < len(t_sim)]
    rng = _rng(seed, 11)
    if drop_rate > 0:
        keep = rng.random(len(rows)) >= drop_rate
        keep[:2] = True
        rows = rows[keep]
    t = np.asarray(t_sim, np.float64)[rows]
    if jitter_s > 0:
        t = t + rng.normal(0.0, jitter_s, len(t))
        gap = 0.1 * dt  # stamps stay strictly increasing
        for k in range(1, len(t)):
            t[k] = max(t[k], t[k - 1] + gap)
    return rows, t
