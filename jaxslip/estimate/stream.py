"""The filter's hard-gate ``step`` in plain Python floats, for a 1 kHz loop.

``jaxslip.estimate.step`` (temperature None) is the definition; this module
unrolls the same arithmetic on Python floats (no numpy call per operation, no
JAX dispatch), so one sample costs microseconds. ``tests/test_estimate.py``
checks it against the float64 ``run`` to 1e-12. When the bias is not
estimated (σ_bias = 0 and a zero bias covariance, as ``init_state`` makes
it), the bias terms are skipped: they are exact zeros in the definition too.

The step's algebra is a set of small helpers below (one SPEC §11 equation or one 3x3
product each), written out term by term; the C++ detector
(``jaxslip/detect/cpp/jaxslip_detector.hpp.in``, namespace ``detail``) has the same
helpers under the same names, called in the same order, so that the two give the same
doubles: a change is one edit of a helper here and one there.

The recovery of ``jaxslip.estimate._filter`` (issue 30: IMU samples and innovations
rejected, a diverged state reset from leg odometry) is mirrored with the same bounds
(``MAX_*`` there), as the definition does: "b_a and P finite" as a finite sum of their
entries (here of P's stored triangles, and without P_vb, P_bb where those are exact zeros:
the sums differ only where they overflow, a diverged state anyway), "ĝ finite" as a
finite sum of its components.
"""

import math

import numpy as np

from jaxslip.estimate._filter import (
    GRAVITY_MPS2,
    INIT_BIAS_STD_MPS2,
    INIT_VEL_STD_MPS,
    MAX_ACC_MPS2,
    MAX_BASE_SPEED_MPS,
    MAX_GYRO_RADPS,
    MAX_INNOVATION_MPS,
    FilterOutput,
    FilterParams,
    FilterState,
)

__all__ = ["StreamingFilter"]

_MAX_GYRO2 = MAX_GYRO_RADPS**2  # squared bounds, compared with squared norms
_MAX_ACC2 = MAX_ACC_MPS2**2
_MAX_SPEED2 = MAX_BASE_SPEED_MPS**2
_MAX_INNOV2 = MAX_INNOVATION_MPS**2
_isfinite = math.isfinite


def _seq(x):
    """A sequence of Python numbers from a sequence or a numpy array."""
    return x.tolist() if hasattr(x, "tolist") else x


def _legs(x):
    """Four (x, y, z) rows from a (4, 3) sequence / array or a flat (12,) sequence."""
    x = x.tolist() if hasattr(x, "tolist") else x
    if len(x) == 12:
        return x[0:3], x[3:6], x[6:9], x[9:12]
    return x


# ----------------------------------------------------------------------- 3x3 algebra
# Each sums left to right as written, as the C++ helper of the same name (without the
# underscore) does. Vectors are 3-sequences, matrices tuples of 3 rows, a symmetric S
# the 6-sequence of its upper triangle (S00, S01, S02, S11, S12, S22). Written out term
# by term, with plain loops over the legs and no comprehension: in CPython a generator
# or a closure costs more than a helper's arithmetic.


def _dot(a, b):
    """The dot product aᵀ b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _add_matvec(y, a, x):
    """The sum y + A x (A x summed first)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    x0, x1, x2 = x
    return (
        y[0] + (a00 * x0 + a01 * x1 + a02 * x2),
        y[1] + (a10 * x0 + a11 * x1 + a12 * x2),
        y[2] + (a20 * x0 + a21 * x1 + a22 * x2),
    )


def _matmul(a, b):
    """The product A B."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = b
    return (
        (a00 * b00 + a01 * b10 + a02 * b20,
         a00 * b01 + a01 * b11 + a02 * b21,
         a00 * b02 + a01 * b12 + a02 * b22),
        (a10 * b00 + a11 * b10 + a12 * b20,
         a10 * b01 + a11 * b11 + a12 * b21,
         a10 * b02 + a11 * b12 + a12 * b22),
        (a20 * b00 + a21 * b10 + a22 * b20,
         a20 * b01 + a21 * b11 + a22 * b21,
         a20 * b02 + a21 * b12 + a22 * b22),
    )  # fmt: skip


def _transpose(m):
    """The transpose Mᵀ."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    return ((m00, m10, m20), (m01, m11, m21), (m02, m12, m22))


def _scale(x, m):
    """The product x M."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    return ((x * m00, x * m01, x * m02), (x * m10, x * m11, x * m12), (x * m20, x * m21, x * m22))


def _rows(flat):
    """The matrix of 9 row-major entries."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = flat
    return ((m00, m01, m02), (m10, m11, m12), (m20, m21, m22))


def _flat(m):
    """The 9 row-major entries of a matrix."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    return [m00, m01, m02, m10, m11, m12, m20, m21, m22]


def _sym_rows(s):
    """The full matrix of a symmetric S."""
    s00, s01, s02, s11, s12, s22 = s
    return ((s00, s01, s02), (s01, s11, s12), (s02, s12, s22))


def _sym_add_diag(s, x):
    """The sum S + x I."""
    s00, s01, s02, s11, s12, s22 = s
    return (s00 + x, s01, s02, s11 + x, s12, s22 + x)


def _sym_sub(s, t):
    """The difference S − T."""
    s00, s01, s02, s11, s12, s22 = s
    t00, t01, t02, t11, t12, t22 = t
    return [s00 - t00, s01 - t01, s02 - t02, s11 - t11, s12 - t12, s22 - t22]


def _sym_part(x, m):
    """The symmetric part x (M + Mᵀ) / 2 of a matrix (x M_ii on the diagonal)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    h = 0.5 * x
    return [x * m00, h * (m01 + m10), h * (m02 + m20), x * m11, h * (m12 + m21), x * m22]


def _sym_adj(s):
    """adj(S) and det S of a symmetric S: S⁻¹ = adj(S) / det S (closed form, no LAPACK)."""
    s00, s01, s02, s11, s12, s22 = s
    a00 = s11 * s22 - s12 * s12
    a01 = s02 * s12 - s01 * s22
    a02 = s01 * s12 - s02 * s11
    a11 = s00 * s22 - s02 * s02
    a12 = s01 * s02 - s00 * s12
    a22 = s00 * s11 - s01 * s01
    return (a00, a01, a02, a11, a12, a22), s00 * a00 + s01 * a01 + s02 * a02


def _sym_matmul(s, t):
    """The product S T of symmetric matrices (a full matrix; ``_matmul`` of their rows)."""
    s00, s01, s02, s11, s12, s22 = s
    t00, t01, t02, t11, t12, t22 = t
    return (
        (s00 * t00 + s01 * t01 + s02 * t02,
         s00 * t01 + s01 * t11 + s02 * t12,
         s00 * t02 + s01 * t12 + s02 * t22),
        (s01 * t00 + s11 * t01 + s12 * t02,
         s01 * t01 + s11 * t11 + s12 * t12,
         s01 * t02 + s11 * t12 + s12 * t22),
        (s02 * t00 + s12 * t01 + s22 * t02,
         s02 * t01 + s12 * t11 + s22 * t12,
         s02 * t02 + s12 * t12 + s22 * t22),
    )  # fmt: skip


def _f_times(e, m):
    """F M, F = I − [e]× with e = dt ω̃: SPEC §11's F of the velocity block."""
    e0, e1, e2 = e
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    return (
        (m00 + e2 * m10 - e1 * m20, m01 + e2 * m11 - e1 * m21, m02 + e2 * m12 - e1 * m22),
        (-e2 * m00 + m10 + e0 * m20, -e2 * m01 + m11 + e0 * m21, -e2 * m02 + m12 + e0 * m22),
        (e1 * m00 - e0 * m10 + m20, e1 * m01 - e0 * m11 + m21, e1 * m02 - e0 * m12 + m22),
    )


def _times_f_t(x, e, q):
    """X Fᵀ + q I of an X = F S, S symmetric (F as in ``_f_times``): F S Fᵀ + q I, symmetric."""
    e0, e1, e2 = e
    (x00, x01, x02), (x10, x11, x12), (x20, x21, x22) = x
    return (
        x00 + e2 * x01 - e1 * x02 + q,
        -e2 * x00 + x01 + e0 * x02,
        e1 * x00 - e0 * x01 + x02,
        -e2 * x10 + x11 + e0 * x12 + q,
        e1 * x10 - e0 * x11 + x12,
        e1 * x20 - e0 * x21 + x22 + q,
    )


# ----------------------------------------------------- SPEC §11's equations, one each


def _leg_velocities(w, pos, vel):
    """z_i = −(ẋ_f,i + ω̃ × x_f,i): the legs' base-velocity measurements (SPEC §11).

    Of the four legs (``pos``, ``vel``: four (x, y, z) rows); a × b is written out as
    (a_y b_z − a_z b_y, a_z b_x − a_x b_z, a_x b_y − a_y b_x), C++'s ``cross``.
    """
    wx, wy, wz = w
    z = []
    for (px, py, pz), (qx, qy, qz) in zip(pos, vel, strict=True):
        z.append((-(qx + (wy * pz - wz * py)), -(qy + (wz * px - wx * pz)),
                  -(qz + (wx * py - wy * px))))  # fmt: skip
    return z


def _odometry(alpha, z):
    """The reset's v = Σ α_i z_i / Σ α_i over the plausible stance legs (SPEC §11 recovery).

    None where no stance leg has ||z_i|| ≤ ``MAX_BASE_SPEED_MPS``.
    """
    n = ox = oy = oz = 0.0
    for a, (zx, zy, zz) in zip(alpha, z, strict=True):
        if a > 0.0 and zx * zx + zy * zy + zz * zz <= _MAX_SPEED2:
            n += a
            ox += a * zx
            oy += a * zy
            oz += a * zz
    return (ox / n, oy / n, oz / n) if n > 0.0 else None


def _predict_velocity(v, b, f, w, g_hat, dt):
    """v⁻ = v + dt ((f̃ − b_a − ω̃ × v) + G ĝ), G = ``GRAVITY_MPS2`` (SPEC §11 predict)."""
    (vx, vy, vz), (bx, by, bz), (fx, fy, fz), (wx, wy, wz), (gx, gy, gz) = v, b, f, w, g_hat
    g = GRAVITY_MPS2  # ω̃ × v written out as in _leg_velocities
    return (
        vx + dt * (((fx - bx) - (wy * vz - wz * vy)) + g * gx),
        vy + dt * (((fy - by) - (wz * vx - wx * vz)) + g * gy),
        vz + dt * (((fz - bz) - (wx * vy - wy * vx)) + g * gz),
    )


def _predict_bias_cov(e, dt, pvv, pvb, pbb, q_bias):
    """The bias terms of P⁻ = F P Fᵀ + Q dt, F = [[I − dt [ω̃]×, −dt I], [0, I]] (SPEC §11).

    P_vv⁻ = ``pvv`` − dt (F P_vb + (F P_vb)ᵀ) + dt² P_bb, ``pvv`` = F P_vv Fᵀ + σ_acc² dt I;
    P_vb⁻ = F P_vb − dt P_bb; P_bb⁻ = P_bb + q_bias I, q_bias = σ_bias² dt. Returns
    (P_vv⁻, P_vb⁻ as rows, P_bb⁻).
    """
    (y00, y01, y02), (y10, y11, y12), (y20, y21, y22) = _f_times(e, pvb)  # F P_vb
    p00, p01, p02, p11, p12, p22 = pvv
    h00, h01, h02, h11, h12, h22 = pbb
    dt2 = dt * dt
    pvv = (
        p00 + (-dt * (y00 + y00) + dt2 * h00),
        p01 + (-dt * (y01 + y10) + dt2 * h01),
        p02 + (-dt * (y02 + y20) + dt2 * h02),
        p11 + (-dt * (y11 + y11) + dt2 * h11),
        p12 + (-dt * (y12 + y21) + dt2 * h12),
        p22 + (-dt * (y22 + y22) + dt2 * h22),
    )
    pvb = (
        (y00 - dt * h00, y01 - dt * h01, y02 - dt * h02),
        (y10 - dt * h01, y11 - dt * h11, y12 - dt * h12),
        (y20 - dt * h02, y21 - dt * h12, y22 - dt * h22),
    )
    return pvv, pvb, _sym_add_diag(pbb, q_bias)


def _innovations(z, v_pred, s_adj, inv_det):
    """y_i = z_i − v⁻ and d_i = y_iᵀ S⁻¹ y_i, S⁻¹ = adj(S) / det S (SPEC §11 innovations).

    Of the four legs; d_i is (yᵀ adj(S) y) · ``inv_det``. Returns (innovations, distances).
    """
    vx, vy, vz = v_pred
    s00, s01, s02, s11, s12, s22 = s_adj
    innov, dist = [], []
    for zx, zy, zz in z:
        ux, uy, uz = zx - vx, zy - vy, zz - vz
        innov.append((ux, uy, uz))
        dist.append((ux * (s00 * ux + s01 * uy + s02 * uz)
                     + uy * (s01 * ux + s11 * uy + s12 * uz)
                     + uz * (s02 * ux + s12 * uy + s22 * uz)) * inv_det)  # fmt: skip
    return tuple(innov), tuple(dist)


def _rejected(innov, dist):
    """1 where ||y_i|| > ``MAX_INNOVATION_MPS`` or y_i, d_i aren't finite (SPEC §11 recovery)."""
    rejected = []
    for (ux, uy, uz), d in zip(innov, dist, strict=True):
        rejected.append(0 if ux * ux + uy * uy + uz * uz <= _MAX_INNOV2 and _isfinite(d) else 1)
    return tuple(rejected)


def _gate_weights(alpha, dist, rejected, gate, rho):
    """w_i = α_i [d_i < γ] + ρ n α_i m_i, n = Π (1 − α_i [d_i < γ]) (SPEC §11 gate, hard).

    ``bloesch/LSE``'s restoration: m is the stance leg of least d_i (never a rejected one),
    so where no stance leg passes the gate that leg gets ρ α_i.
    """
    (a0, a1, a2, a3), (d0, d1, d2, d3), (r0, r1, r2, r3) = alpha, dist, rejected
    w = [
        a0 if (d0 < gate and a0 > 0.0 and not r0) else 0.0,
        a1 if (d1 < gate and a1 > 0.0 and not r1) else 0.0,
        a2 if (d2 < gate and a2 > 0.0 and not r2) else 0.0,
        a3 if (d3 < gate and a3 > 0.0 and not r3) else 0.0,
    ]
    none = (1.0 - w[0]) * (1.0 - w[1]) * (1.0 - w[2]) * (1.0 - w[3])
    if none != 0.0 and rho != 0.0:
        best, d_best = -1, math.inf
        for i in range(4):
            if alpha[i] > 0.0 and not rejected[i] and dist[i] < d_best:
                best, d_best = i, dist[i]
        if best >= 0:
            w[best] += rho * none * alpha[best]
    return tuple(w)


def _fused(w, innov, rejected):
    """The fused s = Σ_i w_i y_i, a rejected y_i as 0: the gated legs as one (SPEC §11 update)."""
    zero = (0.0, 0.0, 0.0)
    (w0, w1, w2, w3), (r0, r1, r2, r3), (y0, y1, y2, y3) = w, rejected, innov
    y0, y1, y2, y3 = (zero if r0 else y0, zero if r1 else y1, zero if r2 else y2,
                      zero if r3 else y3)  # fmt: skip
    return (
        w0 * y0[0] + w1 * y1[0] + w2 * y2[0] + w3 * y3[0],
        w0 * y0[1] + w1 * y1[1] + w2 * y2[1] + w3 * y3[1],
        w0 * y0[2] + w1 * y1[2] + w2 * y2[2] + w3 * y3[2],
    )


def _update_gain(w_sum, pvv, r):
    """A = (W P_vv⁻ + r I)⁻¹ (SPEC §11 update in information form, ``_filter``'s docstring).

    At W = 0 exactly I / r: there the definition's update leaves v⁻, P⁻ as they are.
    """
    if w_sum == 0.0:
        ia = 1.0 / r
        return (ia, 0.0, 0.0, ia, 0.0, ia)
    p00, p01, p02, p11, p12, p22 = pvv
    m = (w_sum * p00 + r, w_sum * p01, w_sum * p02, w_sum * p11 + r, w_sum * p12, w_sum * p22 + r)
    (j00, j01, j02, j11, j12, j22), det = _sym_adj(m)
    ia = 1.0 / det
    return (j00 * ia, j01 * ia, j02 * ia, j11 * ia, j12 * ia, j22 * ia)


class StreamingFilter:
    """SPEC §11's filter, one sample at a time, hard gate (``step`` mirrored).

    Example::

        f = StreamingFilter(params)
        out = f.step(dt, gyro_b, acc_b, gravity_b, foot_pos_b, foot_vel_b, contact)
        out.innovation_b[leg]  # (3,) tuple, as FilterOutput but of Python floats

    Args:
      params: FilterParams (scalars; read once as Python floats).
      state: initial FilterState; None: ``init_state(params)`` (at rest).
      vel_std_mps: prior velocity std when ``state`` is None [m/s].
      bias_std_mps2: prior bias std when ``state`` is None and σ_bias > 0.
    """

    def __init__(
        self,
        params: FilterParams,
        state: FilterState | None = None,
        vel_std_mps: float = INIT_VEL_STD_MPS,
        bias_std_mps2: float = INIT_BIAS_STD_MPS2,
    ):
        p = FilterParams(*(float(x) for x in params))
        self._q_acc = p.sigma_acc**2
        self._q_bias = p.sigma_bias**2
        self._r = p.sigma_leg**2
        self._gate = p.gate
        self._rho = p.restore_weight
        bias_var = bias_std_mps2**2 if p.sigma_bias > 0 else 0.0
        # a reset's covariance (init_state's), P_vv, P_vb, P_bb as stored below
        vel_var = vel_std_mps**2
        self._reset_cov = (
            [vel_var, 0.0, 0.0, vel_var, 0.0, vel_var],
            [0.0] * 9,
            [bias_var, 0.0, 0.0, bias_var, 0.0, bias_var],
        )
        if state is None:
            cov = np.diag([vel_std_mps**2] * 3 + [bias_var] * 3)
            state = FilterState(np.zeros(3), np.zeros(3), cov)
        self.set_state(state)

    def set_state(self, state: FilterState) -> None:
        """Replaces the state (e.g. with a state from the JAX ``run``)."""
        c = np.asarray(state.cov, np.float64)
        self._v = [float(x) for x in np.asarray(state.vel_b)]
        self._b = [float(x) for x in np.asarray(state.bias_acc_b)]
        # upper triangle of P_vv, full P_vb (row-major), upper triangle of P_bb
        upper = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
        self._pvv = [float(c[i, j]) for i, j in upper]
        self._pvb = [float(c[i, 3 + j]) for i in range(3) for j in range(3)]
        self._pbb = [float(c[3 + i, 3 + j]) for i, j in upper]
        # without a random walk, a zero bias covariance stays exactly zero
        self._bias_active = self._q_bias > 0.0 or any(self._pvb) or any(self._pbb)

    @property
    def state(self) -> FilterState:
        """The current state as a FilterState of float64 numpy arrays."""
        vv = np.array(_sym_rows(self._pvv))
        bb = np.array(_sym_rows(self._pbb))
        vb = np.reshape(self._pvb, (3, 3))
        cov = np.block([[vv, vb], [vb.T, bb]])
        return FilterState(np.array(self._v), np.array(self._b), cov)

    def cpp_constants(self) -> dict:
        """What a port of this step needs, as this stepper's doubles (the C++ export's).

        The C++ template's ``EstimatorParams`` filter fields (``jaxslip.detect.export_cpp``):
        ``q_acc`` σ_acc², ``q_bias`` σ_bias², ``r`` σ_leg², ``gate`` γ, ``restore_weight`` ρ;
        the current state as the initial one, ``vel0_b``, ``bias0_b`` (3,), ``pvv0`` (6,)
        and ``pbb0`` (6,) upper triangles, ``pvb0`` (9,) row-major, ``bias_active``; and
        the recovery's squared bounds ``max_gyro2``, ``max_acc2``, ``max_speed2``,
        ``max_innov2``. Values are floats, bools and tuples of floats. The C++ resets a
        diverged state to ``pvv0``, ``pvb0``, ``pbb0``: this filter's reset is the same
        only while it holds its initial state (as the export builds it, at rest).
        """
        return {
            "q_acc": self._q_acc,
            "q_bias": self._q_bias,
            "r": self._r,
            "gate": self._gate,
            "restore_weight": self._rho,
            "vel0_b": tuple(self._v),
            "bias0_b": tuple(self._b),
            "pvv0": tuple(self._pvv),
            "pvb0": tuple(self._pvb),
            "pbb0": tuple(self._pbb),
            "bias_active": self._bias_active,
            "max_gyro2": _MAX_GYRO2,
            "max_acc2": _MAX_ACC2,
            "max_speed2": _MAX_SPEED2,
            "max_innov2": _MAX_INNOV2,
        }

    def step(self, dt, gyro_b, acc_b, gravity_b, foot_pos_b, foot_vel_b, contact) -> FilterOutput:
        """One sample (``jaxslip.estimate.step`` with temperature None).

        Args:
          dt: time since the previous sample [s].
          gyro_b: (3,) gyro in B [rad/s] (sequence or array).
          acc_b: (3,) specific force in B [m/s^2].
          gravity_b: (3,) unit gravity direction in B.
          foot_pos_b: (4, 3) or (12,) foot positions in B [m].
          foot_vel_b: (4, 3) or (12,) foot velocities in B [m/s].
          contact: (4,) bool or in [0, 1].

        Returns:
          FilterOutput of Python floats: base_vel_b (3-tuple), innovation_b
          (4 3-tuples), mahalanobis (4-tuple), weight (4-tuple); and ints: rejected
          (4-tuple of 0/1), imu_rejected and reset (0/1).
        """
        dt = float(dt)
        w, f, g_hat, alpha = _seq(gyro_b), _seq(acc_b), _seq(gravity_b), _seq(contact)
        # recovery: an IMU sample out of bounds or not finite is rejected (a NaN compares
        # False), its prediction skipped; z_i then reads ω = 0
        imu_ok = (
            _dot(w, w) <= _MAX_GYRO2
            and _dot(f, f) <= _MAX_ACC2
            and _isfinite(g_hat[0] + g_hat[1] + g_hat[2])
        )
        if not imu_ok:
            w = f = g_hat = (0.0, 0.0, 0.0)
        z = _leg_velocities(w, _legs(foot_pos_b), _legs(foot_vel_b))
        # a diverged state is reset from this sample's leg odometry, if plausible
        v, b, bias = self._v, self._b, self._bias_active
        total = sum(self._pvv) + b[0] + b[1] + b[2]
        if bias:  # else P_vb, P_bb are exact zeros
            total += sum(self._pvb) + sum(self._pbb)
        reset = 0
        dtn = dt  # the process noise's dt: time passes, except at a reset
        if not (_dot(v, v) <= _MAX_SPEED2 and _isfinite(total)) and imu_ok:
            v_odo = _odometry(alpha, z)
            if v_odo is not None:
                reset, v, b, dtn = 1, v_odo, [0.0, 0.0, 0.0], 0.0
                pvv0, pvb0, pbb0 = self._reset_cov  # init_state's
                self._b, self._pvv, self._pvb, self._pbb = b, list(pvv0), list(pvb0), list(pbb0)
        dtp = dtn if imu_ok else 0.0  # the prediction's dt: 0 where skipped

        # predict: v⁻ = v + dt (f − b − ω × v + g^b); P⁻ = F P Fᵀ + Q dt, F = I − dt [ω]×
        v_pred = _predict_velocity(v, b, f, w, g_hat, dtp)
        e = (dtp * w[0], dtp * w[1], dtp * w[2])
        pvv = _times_f_t(_f_times(e, _sym_rows(self._pvv)), e, self._q_acc * dtn)  # F P Fᵀ + Q dt
        if bias:
            pvv, pvb, pbb = _predict_bias_cov(e, dtp, pvv, _rows(self._pvb), self._pbb,
                                              self._q_bias * dtn)  # fmt: skip

        # innovations y_i = z_i − v⁻, d_i = y_iᵀ S⁻¹ y_i, S = P_vv⁻ + r I (r = σ_leg²)
        r = self._r
        s_adj, s_det = _sym_adj(_sym_add_diag(pvv, r))
        innov, dist = _innovations(z, v_pred, s_adj, 1.0 / s_det)
        # recovery: an innovation not finite or absurd (or of a rejected IMU sample) is
        # rejected: weight 0, never restored, (0, 0, 0) in the update's sum
        rejected = _rejected(innov, dist) if imu_ok else (1, 1, 1, 1)

        # hard gate with LSE's restoration of the most consistent stance leg
        weight = _gate_weights(alpha, dist, rejected, self._gate, self._rho)
        w_sum = weight[0] + weight[1] + weight[2] + weight[3]

        # update: A = (W P_vv⁻ + r I)⁻¹, s = Σ w_i y_i; v = v⁻ + P_vv⁻ A s, P_vv = r P_vv⁻ A
        s = (0.0, 0.0, 0.0) if w_sum == 0.0 else _fused(weight, innov, rejected)
        a = _update_gain(w_sum, pvv, r)
        k_v = _sym_matmul(pvv, a)  # P_vv⁻ A
        self._v = _add_matvec(v_pred, k_v, s)
        self._pvv = _sym_part(r, k_v)
        if bias:  # k_b = P_bv A; b += k_b s; P_bb −= W k_b P_vb; P_vb = r A P_vb
            a = _sym_rows(a)
            k_b = _matmul(_transpose(pvb), a)
            self._b = _add_matvec(b, k_b, s)
            self._pbb = _sym_sub(pbb, _sym_part(w_sum, _matmul(k_b, pvb)))
            self._pvb = _flat(_scale(r, _matmul(a, pvb)))
        return FilterOutput(
            base_vel_b=self._v,
            innovation_b=innov,
            mahalanobis=dist,
            weight=weight,
            rejected=rejected,
            imu_rejected=0 if imu_ok else 1,
            reset=reset,
        )
