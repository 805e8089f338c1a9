"""The filter's hard-gate ``step`` in plain Python floats, for a 1 kHz loop.

``jaxslip.estimate.step`` (temperature None) is the definition; this module
unrolls the same arithmetic on Python floats (no numpy call per operation, no
JAX dispatch), so one sample costs microseconds. ``tests/test_estimate.py``
checks it against the float64 ``run`` to 1e-12. When the bias is not
estimated (σ_bias = 0 and a zero bias covariance, as ``init_state`` makes
it), the bias terms are skipped: they are exact zeros in the definition too.

The step stays one function, written out term by term: the same algebra as named helpers
(one 3x3 product or SPEC §11 equation each, as the C++ template's ``detail`` namespace has
them, ``jaxslip/detect/cpp/jaxslip_detector.hpp.in``) gave bit-identical doubles but cost
1.5x per sample in CPython (p50 16.5 -> 24.6 us, σ_bias 0, paired on one CPU, 2026-12-24;
BENCHMARKS.md "The house"), which put the 1 kHz detector's p99 past its 50 us target.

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
        a00, a01, a02, a11, a12, a22 = self._pvv
        e00, e01, e02, e11, e12, e22 = self._pbb
        vv = [[a00, a01, a02], [a01, a11, a12], [a02, a12, a22]]
        bb = [[e00, e01, e02], [e01, e11, e12], [e02, e12, e22]]
        vb = np.reshape(self._pvb, (3, 3))
        cov = np.block([[np.array(vv), vb], [vb.T, np.array(bb)]])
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
        wx, wy, wz = _seq(gyro_b)
        fx, fy, fz = _seq(acc_b)
        gx, gy, gz = _seq(gravity_b)
        a0, a1, a2, a3 = _seq(contact)

        # recovery: an IMU sample out of bounds or not finite is rejected (a NaN compares
        # False), its prediction skipped; z_i then reads ω = 0
        imu_ok = (
            wx * wx + wy * wy + wz * wz <= _MAX_GYRO2
            and fx * fx + fy * fy + fz * fz <= _MAX_ACC2
            and _isfinite(gx + gy + gz)
        )
        if not imu_ok:
            wx = wy = wz = fx = fy = fz = gx = gy = gz = 0.0
        pos, vel = _legs(foot_pos_b), _legs(foot_vel_b)
        # a diverged state is reset from this sample's leg odometry, if plausible
        vx, vy, vz = self._v
        bx, by, bz = self._b
        bias = self._bias_active
        total = sum(self._pvv) + bx + by + bz
        if bias:  # else P_vb, P_bb are exact zeros
            total += sum(self._pvb) + sum(self._pbb)
        reset = 0
        dtn = dt  # the process noise's dt: time passes, except at a reset
        if not (vx * vx + vy * vy + vz * vz <= _MAX_SPEED2 and _isfinite(total)) and imu_ok:
            n = ox = oy = oz = 0.0
            for a, (px, py, pz), (qx, qy, qz) in zip((a0, a1, a2, a3), pos, vel, strict=True):
                # z_i = −(ẋ_f + ω × x_f), as the innovations below
                zx = -(qx + (wy * pz - wz * py))
                zy = -(qy + (wz * px - wx * pz))
                zz = -(qz + (wx * py - wy * px))
                if a > 0.0 and zx * zx + zy * zy + zz * zz <= _MAX_SPEED2:
                    n += a
                    ox += a * zx
                    oy += a * zy
                    oz += a * zz
            if n > 0.0:
                reset = 1
                vx, vy, vz = ox / n, oy / n, oz / n
                bx = by = bz = 0.0
                self._b = [0.0, 0.0, 0.0]
                pvv, pvb, pbb = self._reset_cov
                self._pvv, self._pvb, self._pbb = list(pvv), list(pvb), list(pbb)
                dtn = 0.0
        dtp = dtn if imu_ok else 0.0  # the prediction's dt: 0 where skipped

        # predict: v⁻ = v + dt (f − b − ω × v + g^b)
        g = GRAVITY_MPS2
        vx_ = vx + dtp * (((fx - bx) - (wy * vz - wz * vy)) + g * gx)
        vy_ = vy + dtp * (((fy - by) - (wz * vx - wx * vz)) + g * gy)
        vz_ = vz + dtp * (((fz - bz) - (wx * vy - wy * vx)) + g * gz)

        # P_vv⁻ = F P_vv Fᵀ (+ bias terms) + σ_acc² dt I, F = I − dt [ω]×
        e0, e1, e2 = dtp * wx, dtp * wy, dtp * wz
        a00, a01, a02, a11, a12, a22 = self._pvv
        x00 = a00 + e2 * a01 - e1 * a02
        x01 = a01 + e2 * a11 - e1 * a12
        x02 = a02 + e2 * a12 - e1 * a22
        x10 = -e2 * a00 + a01 + e0 * a02
        x11 = -e2 * a01 + a11 + e0 * a12
        x12 = -e2 * a02 + a12 + e0 * a22
        x20 = e1 * a00 - e0 * a01 + a02
        x21 = e1 * a01 - e0 * a11 + a12
        x22 = e1 * a02 - e0 * a12 + a22
        q = self._q_acc * dtn
        p00 = x00 + e2 * x01 - e1 * x02 + q
        p01 = -e2 * x00 + x01 + e0 * x02
        p02 = e1 * x00 - e0 * x01 + x02
        p11 = -e2 * x10 + x11 + e0 * x12 + q
        p12 = e1 * x10 - e0 * x11 + x12
        p22 = e1 * x20 - e0 * x21 + x22 + q
        if bias:
            c00, c01, c02, c10, c11, c12, c20, c21, c22 = self._pvb
            h00, h01, h02, h11, h12, h22 = self._pbb
            # F P_vb
            y00 = c00 + e2 * c10 - e1 * c20
            y01 = c01 + e2 * c11 - e1 * c21
            y02 = c02 + e2 * c12 - e1 * c22
            y10 = -e2 * c00 + c10 + e0 * c20
            y11 = -e2 * c01 + c11 + e0 * c21
            y12 = -e2 * c02 + c12 + e0 * c22
            y20 = e1 * c00 - e0 * c10 + c20
            y21 = e1 * c01 - e0 * c11 + c21
            y22 = e1 * c02 - e0 * c12 + c22
            dt2 = dtp * dtp
            p00 += -dtp * (y00 + y00) + dt2 * h00
            p01 += -dtp * (y01 + y10) + dt2 * h01
            p02 += -dtp * (y02 + y20) + dt2 * h02
            p11 += -dtp * (y11 + y11) + dt2 * h11
            p12 += -dtp * (y12 + y21) + dt2 * h12
            p22 += -dtp * (y22 + y22) + dt2 * h22
            c00, c01, c02 = y00 - dtp * h00, y01 - dtp * h01, y02 - dtp * h02
            c10, c11, c12 = y10 - dtp * h01, y11 - dtp * h11, y12 - dtp * h12
            c20, c21, c22 = y20 - dtp * h02, y21 - dtp * h12, y22 - dtp * h22
            qb = self._q_bias * dtn
            h00 += qb
            h11 += qb
            h22 += qb

        # innovations y_i = z_i − v⁻, z_i = −(ẋ_f + ω × x_f); d_i = yᵀ S⁻¹ y
        r = self._r
        s00, s11, s22 = p00 + r, p11 + r, p22 + r
        i00 = s11 * s22 - p12 * p12
        i01 = p02 * p12 - p01 * s22
        i02 = p01 * p12 - p02 * s11
        i11 = s00 * s22 - p02 * p02
        i12 = p01 * p02 - s00 * p12
        i22 = s00 * s11 - p01 * p01
        inv_det = 1.0 / (s00 * i00 + p01 * i01 + p02 * i02)
        innov = []
        dist = []
        for (px, py, pz), (qx, qy, qz) in zip(pos, vel, strict=True):
            ux = -(qx + (wy * pz - wz * py)) - vx_
            uy = -(qy + (wz * px - wx * pz)) - vy_
            uz = -(qz + (wx * py - wy * px)) - vz_
            innov.append((ux, uy, uz))
            dist.append(
                (
                    ux * (i00 * ux + i01 * uy + i02 * uz)
                    + uy * (i01 * ux + i11 * uy + i12 * uz)
                    + uz * (i02 * ux + i12 * uy + i22 * uz)
                )
                * inv_det
            )
        d0, d1, d2, d3 = dist
        (u0x, u0y, u0z), (u1x, u1y, u1z), (u2x, u2y, u2z), (u3x, u3y, u3z) = innov
        # recovery: an innovation not finite or absurd (or of a rejected IMU sample) is
        # rejected: weight 0, never restored, (0, 0, 0) in the update's sum
        if imu_ok:
            m = _MAX_INNOV2
            r0 = 0 if u0x * u0x + u0y * u0y + u0z * u0z <= m and _isfinite(d0) else 1
            r1 = 0 if u1x * u1x + u1y * u1y + u1z * u1z <= m and _isfinite(d1) else 1
            r2 = 0 if u2x * u2x + u2y * u2y + u2z * u2z <= m and _isfinite(d2) else 1
            r3 = 0 if u3x * u3x + u3y * u3y + u3z * u3z <= m and _isfinite(d3) else 1
        else:
            r0 = r1 = r2 = r3 = 1
        rejected = (r0, r1, r2, r3)

        # hard gate with LSE's restoration of the most consistent stance leg
        gate = self._gate
        w0 = a0 if (d0 < gate and a0 > 0.0 and not r0) else 0.0
        w1 = a1 if (d1 < gate and a1 > 0.0 and not r1) else 0.0
        w2 = a2 if (d2 < gate and a2 > 0.0 and not r2) else 0.0
        w3 = a3 if (d3 < gate and a3 > 0.0 and not r3) else 0.0
        none = (1.0 - w0) * (1.0 - w1) * (1.0 - w2) * (1.0 - w3)
        if none != 0.0 and self._rho != 0.0:
            best, d_best = -1, math.inf
            for i, (a, d) in enumerate(((a0, d0), (a1, d1), (a2, d2), (a3, d3))):
                if a > 0.0 and not rejected[i] and d < d_best:
                    best, d_best = i, d
            if best >= 0:
                extra = self._rho * none
                if best == 0:
                    w0 += extra * a0
                elif best == 1:
                    w1 += extra * a1
                elif best == 2:
                    w2 += extra * a2
                else:
                    w3 += extra * a3
        w_sum = w0 + w1 + w2 + w3

        # update: A = (W P_vv⁻ + r I)⁻¹, v = v⁻ + P_vv⁻ A s, P_vv = r P_vv⁻ A
        if w_sum == 0.0:
            # A = I / r exactly: the definition's update leaves v⁻, P⁻ unchanged up to rounding
            ia = 1.0 / r
            b00 = b11 = b22 = ia
            b01 = b02 = b12 = 0.0
            sx = sy = sz = 0.0
        else:
            if r0:
                u0x = u0y = u0z = 0.0
            if r1:
                u1x = u1y = u1z = 0.0
            if r2:
                u2x = u2y = u2z = 0.0
            if r3:
                u3x = u3y = u3z = 0.0
            sx = w0 * u0x + w1 * u1x + w2 * u2x + w3 * u3x
            sy = w0 * u0y + w1 * u1y + w2 * u2y + w3 * u3y
            sz = w0 * u0z + w1 * u1z + w2 * u2z + w3 * u3z
            m00, m11, m22 = w_sum * p00 + r, w_sum * p11 + r, w_sum * p22 + r
            m01, m02, m12 = w_sum * p01, w_sum * p02, w_sum * p12
            j00 = m11 * m22 - m12 * m12
            j01 = m02 * m12 - m01 * m22
            j02 = m01 * m12 - m02 * m11
            j11 = m00 * m22 - m02 * m02
            j12 = m01 * m02 - m00 * m12
            j22 = m00 * m11 - m01 * m01
            ia = 1.0 / (m00 * j00 + m01 * j01 + m02 * j02)
            b00, b01, b02 = j00 * ia, j01 * ia, j02 * ia
            b11, b12, b22 = j11 * ia, j12 * ia, j22 * ia
        k00 = p00 * b00 + p01 * b01 + p02 * b02
        k01 = p00 * b01 + p01 * b11 + p02 * b12
        k02 = p00 * b02 + p01 * b12 + p02 * b22
        k10 = p01 * b00 + p11 * b01 + p12 * b02
        k11 = p01 * b01 + p11 * b11 + p12 * b12
        k12 = p01 * b02 + p11 * b12 + p12 * b22
        k20 = p02 * b00 + p12 * b01 + p22 * b02
        k21 = p02 * b01 + p12 * b11 + p22 * b12
        k22 = p02 * b02 + p12 * b12 + p22 * b22
        nvx = vx_ + (k00 * sx + k01 * sy + k02 * sz)
        nvy = vy_ + (k10 * sx + k11 * sy + k12 * sz)
        nvz = vz_ + (k20 * sx + k21 * sy + k22 * sz)
        hr = 0.5 * r
        self._pvv = [
            r * k00,
            hr * (k01 + k10),
            hr * (k02 + k20),
            r * k11,
            hr * (k12 + k21),
            r * k22,
        ]
        self._v = [nvx, nvy, nvz]
        if bias:
            # k_b = P_bv A (P_bv = P_vbᵀ); b += k_b s; P_vb = r A P_vb; P_bb −= W k_b P_vb
            l00 = c00 * b00 + c10 * b01 + c20 * b02
            l01 = c00 * b01 + c10 * b11 + c20 * b12
            l02 = c00 * b02 + c10 * b12 + c20 * b22
            l10 = c01 * b00 + c11 * b01 + c21 * b02
            l11 = c01 * b01 + c11 * b11 + c21 * b12
            l12 = c01 * b02 + c11 * b12 + c21 * b22
            l20 = c02 * b00 + c12 * b01 + c22 * b02
            l21 = c02 * b01 + c12 * b11 + c22 * b12
            l22 = c02 * b02 + c12 * b12 + c22 * b22
            self._b = [
                bx + (l00 * sx + l01 * sy + l02 * sz),
                by + (l10 * sx + l11 * sy + l12 * sz),
                bz + (l20 * sx + l21 * sy + l22 * sz),
            ]
            n00 = l00 * c00 + l01 * c10 + l02 * c20
            n01 = l00 * c01 + l01 * c11 + l02 * c21
            n02 = l00 * c02 + l01 * c12 + l02 * c22
            n10 = l10 * c00 + l11 * c10 + l12 * c20
            n11 = l10 * c01 + l11 * c11 + l12 * c21
            n12 = l10 * c02 + l11 * c12 + l12 * c22
            n20 = l20 * c00 + l21 * c10 + l22 * c20
            n21 = l20 * c01 + l21 * c11 + l22 * c21
            n22 = l20 * c02 + l21 * c12 + l22 * c22
            hw = 0.5 * w_sum
            self._pbb = [
                h00 - w_sum * n00,
                h01 - hw * (n01 + n10),
                h02 - hw * (n02 + n20),
                h11 - w_sum * n11,
                h12 - hw * (n12 + n21),
                h22 - w_sum * n22,
            ]
            self._pvb = [
                r * (b00 * c00 + b01 * c10 + b02 * c20),
                r * (b00 * c01 + b01 * c11 + b02 * c21),
                r * (b00 * c02 + b01 * c12 + b02 * c22),
                r * (b01 * c00 + b11 * c10 + b12 * c20),
                r * (b01 * c01 + b11 * c11 + b12 * c21),
                r * (b01 * c02 + b11 * c12 + b12 * c22),
                r * (b02 * c00 + b12 * c10 + b22 * c20),
                r * (b02 * c01 + b12 * c11 + b22 * c21),
                r * (b02 * c02 + b12 * c12 + b22 * c22),
            ]
        return FilterOutput(
            base_vel_b=(nvx, nvy, nvz),
            innovation_b=tuple(innov),
            mahalanobis=tuple(dist),
            weight=(w0, w1, w2, w3),
            rejected=rejected,
            imu_rejected=0 if imu_ok else 1,
            reset=reset,
        )
