"""Gravity direction in B from the IMU alone: a gyro + accelerometer attitude filter.

For robot logs that carry neither ``gravity_b`` nor an attitude ``base_quat_w``
(``jaxslip.logs.normalize_log``), and for the exported C++ driver
(``jaxslip/detect/cpp/detect_csv.cpp``, the same arithmetic in the same order).
numpy float64 in, plain Python floats inside: no JAX.

A complementary filter on the unit gravity direction ĝ in B (Mahony et al.,
"Nonlinear complementary filters on the special orthogonal group", IEEE TAC
2008, reduced to the gravity vector; the accelerometer gate as the adaptive
gain of Valenti et al., "Keeping a good attitude", Sensors 2015, its thresholds
widened: see below). Gravity is fixed in W and R (B into W) obeys Ṙ = R [ω]×,
so in B it turns the other way: d ĝ/dt = −ω × ĝ, integrated to second order in
ω dt (exp(−dt [ω]×) ≈ I − dt [ω]× + ½ dt² [ω]×², the gyro held over the step).
The first-order step alone, renormalised, shrinks ĝ's component along ω and drifts
by about 1e-4 rad/s at ‖ω‖ = 1 rad/s and 1 kHz; this one by about 2e-7 rad/s
(``tests/test_attitude.py``, gyro only).
Per sample k ≥ 1 (gyro ω_k [rad/s], specific force f_k [m/s²], dt_k = t_k − t_{k−1}):

    predict:  c = ω_k × ĝ_{k−1},   p = ĝ_{k−1} − dt_k c + ½ dt_k² ω_k × c,   p ← p / ‖p‖;
    weight:   e_k = |‖f_k‖ − G|,   w_k = clip((e_hi − e_k) / (e_hi − e_lo), 0, 1);
    correct:  ĝ_k = p + α_k (u_k − p),   ĝ_k ← ĝ_k / ‖ĝ_k‖,
              u_k = −f_k / ‖f_k‖,   α_k = w_k dt_k / (τ + dt_k).

At rest f = −G ĝ, so u_k is the accelerometer's reading of ĝ; the trunk's own
acceleration a shifts it by about −a / G, which the gate w_k rejects once it
changes ‖f‖ by more than e_lo (fully by e_hi). α_k is SPEC §10's first-order
low-pass gain with RC = τ (the time constant of the accelerometer correction)
scaled by the weight. Start: ĝ_0 = u_0 (the first reading, whatever its weight;
(0, 0, −1) where f_0 = 0). A sample with w_k = 0 (or f_k = 0) is gyro only.

Defaults, measured with the untuned estimator detector on simulated logs
(HyQ and Go1, 3 + 32 + 8 rollouts, true contact; gravity from this filter in
place of the true one): τ = 1 s; e_lo = 2, e_hi = 4 m/s². A tighter gate
(Valenti's 0.1 g / 0.2 g, about 1 / 2 m/s²) gave 275 false stance flags
against 163 on the three frozen test rollouts (57 with the true gravity, 2728
with ``jaxslip.logs.gravity_from_accelerometer``), equal elsewhere; a running
mean over the first τ as initial alignment copied the settling trunk's
acceleration into the estimate (tilt error up to 4° against 1.7°) and was
dropped.

What it does not remove: a horizontal trunk acceleration a_h changes ‖f‖ by
only √(G² + a_h²) − G (2 m/s² at a_h ≈ 6.6 m/s²), so sustained moderate
accelerations still pass the gate, averaged over τ (a 3 m/s² push for 0.3 s
tilts the estimate by about 4.4°); a gyro bias b leaves a
steady tilt error of about ‖b‖ τ [rad] where the accelerometer is trusted and
drifts by ‖b‖ per second where it is not (no bias state: Mahony's integral term
is left out).

Public API::

    gravity_from_imu(t, imu_gyro_b, imu_acc_b, ...) -> (T, 3)
    acc_weight(acc_norm_mps2, ...) -> float
    AttitudeFilter(...).step(dt_s, imu_gyro_b, imu_acc_b) -> (3,) tuple
"""

import math

import numpy as np

from jaxslip.estimate._filter import GRAVITY_MPS2

__all__ = [
    "ACC_FULL_WEIGHT_MPS2",
    "ACC_ZERO_WEIGHT_MPS2",
    "ACC_TIME_CONSTANT_S",
    "AttitudeFilter",
    "acc_weight",
    "gravity_from_imu",
]

#: τ, time constant of the accelerometer correction [s].
ACC_TIME_CONSTANT_S = 1.0
#: e_lo: the accelerometer has full weight while | ‖f‖ − G | <= this [m/s²].
ACC_FULL_WEIGHT_MPS2 = 2.0
#: e_hi: the accelerometer has no weight once | ‖f‖ − G | >= this [m/s²].
ACC_ZERO_WEIGHT_MPS2 = 4.0


def acc_weight(
    acc_norm_mps2: float,
    gravity_mps2: float = GRAVITY_MPS2,
    full_weight_mps2: float = ACC_FULL_WEIGHT_MPS2,
    zero_weight_mps2: float = ACC_ZERO_WEIGHT_MPS2,
) -> float:
    """w, the accelerometer's weight: 1 near ‖f‖ = G, falling linearly to 0.

    Args:
      acc_norm_mps2: ‖f‖, the specific force's norm [m/s²].
      gravity_mps2: G [m/s²].
      full_weight_mps2: e_lo [m/s²]: w = 1 where |‖f‖ − G| <= e_lo.
      zero_weight_mps2: e_hi [m/s²] (> e_lo): w = 0 where |‖f‖ − G| >= e_hi.

    Returns:
      w in [0, 1], a Python float.
    """
    e = abs(acc_norm_mps2 - gravity_mps2)
    if e <= full_weight_mps2:
        return 1.0
    if e >= zero_weight_mps2:
        return 0.0
    return (zero_weight_mps2 - e) / (zero_weight_mps2 - full_weight_mps2)


class AttitudeFilter:
    """The filter of the module docstring, one sample at a time (plain Python floats).

    Example::

        f = AttitudeFilter()
        g_b = f.step(dt_s, gyro_b, acc_b)  # the first call initialises (dt_s unused)

    Args:
      time_constant_s: τ, the accelerometer correction's time constant [s] (> 0).
      gravity_mps2: G [m/s²].
      full_weight_mps2: e_lo [m/s²].
      zero_weight_mps2: e_hi [m/s²] (> e_lo).
    """

    def __init__(
        self,
        time_constant_s: float = ACC_TIME_CONSTANT_S,
        gravity_mps2: float = GRAVITY_MPS2,
        full_weight_mps2: float = ACC_FULL_WEIGHT_MPS2,
        zero_weight_mps2: float = ACC_ZERO_WEIGHT_MPS2,
    ):
        if not time_constant_s > 0.0:
            raise ValueError(f"time_constant_s must be > 0, got {time_constant_s!r}")
        if not zero_weight_mps2 > full_weight_mps2 >= 0.0:
            raise ValueError(
                "need zero_weight_mps2 > full_weight_mps2 >= 0, got "
                f"{zero_weight_mps2!r}, {full_weight_mps2!r}"
            )
        self.time_constant_s = float(time_constant_s)
        self.gravity_mps2 = float(gravity_mps2)
        self.full_weight_mps2 = float(full_weight_mps2)
        self.zero_weight_mps2 = float(zero_weight_mps2)
        self.reset()

    def reset(self) -> None:
        """Forgets the estimate: the next ``step`` initialises again."""
        self.gravity_b = (0.0, 0.0, -1.0)  #: ĝ, the current unit gravity direction in B
        self.started = False

    def _reading(self, acc_b) -> tuple[float, float, float, float] | None:
        """(u, w): u = −f / ‖f‖ and its weight w; None where f = 0."""
        fx, fy, fz = (float(v) for v in acc_b)
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        if not norm > 0.0:
            return None
        w = acc_weight(norm, self.gravity_mps2, self.full_weight_mps2, self.zero_weight_mps2)
        return -fx / norm, -fy / norm, -fz / norm, w

    def step(self, dt_s: float, imu_gyro_b, imu_acc_b) -> tuple[float, float, float]:
        """Advances the estimate by one sample.

        Args:
          dt_s: t_k − t_{k−1} [s] (> 0; unused by the first call, which initialises).
          imu_gyro_b: (3,) gyro ω_k in B [rad/s].
          imu_acc_b: (3,) specific force f_k in B [m/s²].

        Returns:
          ĝ_k, the unit gravity direction in B (a tuple of 3 floats; also ``gravity_b``).
        """
        reading = self._reading(imu_acc_b)
        if not self.started:
            self.started = True
            if reading is not None:
                self.gravity_b = reading[:3]
            return self.gravity_b
        dt = float(dt_s)
        wx, wy, wz = (float(v) for v in imu_gyro_b)
        gx, gy, gz = self.gravity_b
        # predict: ĝ ← ĝ − dt (ω × ĝ) + ½ dt² ω × (ω × ĝ), renormalised
        cx, cy, cz = wy * gz - wz * gy, wz * gx - wx * gz, wx * gy - wy * gx
        ddx, ddy, ddz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
        h = 0.5 * dt * dt
        px = gx - dt * cx + h * ddx
        py = gy - dt * cy + h * ddy
        pz = gz - dt * cz + h * ddz
        n = math.sqrt(px * px + py * py + pz * pz)
        px, py, pz = px / n, py / n, pz / n
        if reading is not None and reading[3] > 0.0:  # correct towards u with gain α
            ux, uy, uz, w = reading
            a = w * (dt / (self.time_constant_s + dt))
            qx = px + a * (ux - px)
            qy = py + a * (uy - py)
            qz = pz + a * (uz - pz)
            n = math.sqrt(qx * qx + qy * qy + qz * qz)
            if n > 0.0:  # 0 only where u = −p and α = ½ exactly: keep the prediction
                px, py, pz = qx / n, qy / n, qz / n
        self.gravity_b = (px, py, pz)
        return self.gravity_b


def gravity_from_imu(
    t: np.ndarray,
    imu_gyro_b: np.ndarray,
    imu_acc_b: np.ndarray,
    time_constant_s: float = ACC_TIME_CONSTANT_S,
    gravity_mps2: float = GRAVITY_MPS2,
    full_weight_mps2: float = ACC_FULL_WEIGHT_MPS2,
    zero_weight_mps2: float = ACC_ZERO_WEIGHT_MPS2,
) -> np.ndarray:
    """Unit gravity direction in B over a log, from its gyro and accelerometer.

    The filter of the module docstring, causal, started at t[0]
    (``AttitudeFilter`` stepped over the samples).

    Args:
      t: (T,) sample times [s], strictly increasing.
      imu_gyro_b: (T, 3) gyro in B [rad/s].
      imu_acc_b: (T, 3) specific force in B [m/s²] (a − g: (0, 0, +G) at rest on
        level ground).
      time_constant_s: τ of the accelerometer correction [s].
      gravity_mps2: G [m/s²].
      full_weight_mps2: e_lo [m/s²] (full accelerometer weight within it of G).
      zero_weight_mps2: e_hi [m/s²] (no accelerometer weight beyond it).

    Returns:
      (T, 3) float64 unit gravity directions in B, pointing down ((0, 0, −1) level).

    Raises:
      ValueError: on inconsistent shapes or parameters.
    """
    t = np.asarray(t, np.float64)
    gyro = np.asarray(imu_gyro_b, np.float64)
    acc = np.asarray(imu_acc_b, np.float64)
    n = t.shape[0] if t.ndim == 1 else -1
    if n < 1 or gyro.shape != (n, 3) or acc.shape != (n, 3):
        raise ValueError(
            f"need t (T,), imu_gyro_b and imu_acc_b (T, 3); got {t.shape}, {gyro.shape}, "
            f"{acc.shape}"
        )
    filt = AttitudeFilter(time_constant_s, gravity_mps2, full_weight_mps2, zero_weight_mps2)
    dt = np.diff(t, prepend=t[0]).tolist()
    out = [filt.step(d, w, f) for d, w, f in zip(dt, gyro.tolist(), acc.tolist(), strict=True)]
    return np.asarray(out, np.float64)
