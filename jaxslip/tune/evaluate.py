"""Evaluation of any detector on dataset rollouts (SPEC §9), as the runtime runs it.

The hard detector runs in float64 (the runtime's precision) through the
protocol, vmapped over rollouts, with its calibrated fields either as given
(``"config"``), recomputed per rollout from the rollout itself (``"log"``,
e.g. the thesis's offline percentile ε_v) or pooled over calibration
rollouts (``"pooled"``, what the tuner exports). Metrics are counted over
true-stance samples against ``slip_label``
(``jaxslip.detect.metrics.detection_metrics``), pooled over rollouts and legs
and per leg.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip import estimate, rotations
from jaxslip.detect import config as detect_config
from jaxslip.detect import core, metrics
from jaxslip.errors import InputError
from jaxslip.schema import LEGS
from jaxslip.tune import loss as loss_mod
from jaxslip.tune.dataset import Batch, pad, sample_interval
from jaxslip.tune.tuner import bucket_size, to_float64

TRUTH_KEYS = ("base_vel_w", "base_quat_w")  # what the base-velocity error is measured against
METRIC_KEYS = (
    "f1",
    "precision",
    "recall",
    "event_recall",
    "latency_ms_median",
    "latency_ms_p95",
    "false_alarms_per_min",
)
CALIBRATIONS = ("config", "log", "pooled")


@jax.jit(static_argnames=("det", "calibration"))
def _flags(det: core.Detector, params, batch: Batch, calib: Batch | None, calibration: str):
    sig = loss_mod.signals(det, batch, params)
    if calibration == "log":
        one = jax.vmap(lambda s: det.calibrate(jax.tree.map(lambda x: x[None], s), params))
        per_rollout = one(sig)
        return jax.vmap(lambda s, p: det.flags(s, p)[0])(sig, per_rollout)
    if calibration == "pooled":
        params = loss_mod.calibrated(det, batch if calib is None else calib, params)
    return core.batch_flags(det, sig, params)


def detector_flags(
    det: core.Detector,
    params,
    batch: Batch,
    calibration: str = "config",
    calib: Batch | None = None,
) -> np.ndarray:
    """Hard flags of a detector on every rollout, in float64, as ``runtime.detect_log``.

    The program is compiled for N rounded up (``tuner.bucket_size``, inert
    padding rollouts whose flags are dropped), as the tuner's are.

    Args:
      det: the detector.
      params: its parameters.
      batch: rollouts (``log["contact"]`` is the detector input).
      calibration: ``"config"`` (``params`` as they are), ``"log"`` (calibrated
        fields from each rollout itself) or ``"pooled"`` (calibrated on ``calib``,
        default ``batch``, pooled over its rollouts).
      calib: calibration rollouts for ``"pooled"``.

    Returns:
      (N, T, 4) bool.
    """
    if calibration not in CALIBRATIONS:
        raise InputError("evaluation", "calibration", f"must be one of {CALIBRATIONS}")
    core.check_inputs(det, {"t": None, **batch.log}, "evaluation rollouts")

    def padded64(b: Batch) -> Batch:
        return pad(to_float64(b), bucket_size(b.label.shape[0]))

    with jax.enable_x64(True):
        b64 = padded64(batch)
        c64 = None if calib is None else padded64(calib)
        p64 = core.astype(params, jnp.float64)
        flags = np.asarray(_flags(det, p64, b64, c64, calibration))
        return flags[: batch.label.shape[0]]


def _clean(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def metrics_dict(m: metrics.Metrics, index=None) -> dict:
    """SPEC §9 metrics as JSON-ready floats (None where undefined).

    Args:
      m: ``Metrics`` (pooled, or per leg with ``index`` the leg).
      index: leg index into (4,) fields, or None for () fields.
    """
    get = (lambda v: v) if index is None else (lambda v: v[index])
    return {
        "f1": _clean(get(m.f1)),
        "precision": _clean(get(m.precision)),
        "recall": _clean(get(m.recall)),
        "event_recall": _clean(get(m.event_recall)),
        "latency_ms_median": _clean(1e3 * get(m.latency_median_s)),
        "latency_ms_p95": _clean(1e3 * get(m.latency_p95_s)),
        "false_alarms_per_min": _clean(get(m.false_alarms_per_min)),
        "false_alarms_stance_per_min": _clean(get(m.false_alarms_stance_per_min)),
        "false_alarms_swing_per_min": _clean(get(m.false_alarms_swing_per_min)),
        "short_slip_detections": int(get(m.short_slip_detections)),
        "swing_flag_fraction": _clean(get(m.swing_flag_fraction)),
        "flagged_fraction": _clean(get(m.flagged_fraction)),
        "n_events": int(get(m.n_events)),
        "tp": int(get(m.tp)),
        "fp": int(get(m.fp)),
        "fn": int(get(m.fn)),
    }


_detection_metrics = jax.jit(metrics.detection_metrics, static_argnums=(3,))


def flag_metrics(flags: np.ndarray, batch: Batch) -> dict:
    """SPEC §9 metrics of (N, T, 4) flags on a batch: pooled at top level, ``per_leg`` by name."""
    dt = sample_interval(batch.t)
    n = flags.shape[0]
    size = bucket_size(n)  # compiled for the rounded-up count; the padding is all False

    def pad(x):
        x = np.asarray(x, bool)
        return np.concatenate([x, np.zeros((size - n,) + x.shape[1:], bool)])

    valid = pad(np.ones(flags.shape, bool) if batch.valid is None else batch.valid)
    per_leg, pooled = _detection_metrics(pad(flags), pad(batch.label), pad(batch.stance), dt,
                                         valid=valid)  # fmt: skip
    out = metrics_dict(pooled)
    out["per_leg"] = {leg: metrics_dict(per_leg, i) for i, leg in enumerate(LEGS)}
    if "contact" in batch.log:  # SPEC §9: the contact estimate against true contact
        agree = metrics.contact_agreement(batch.log["contact"], batch.stance, batch.valid)
        stance, swing = agree["pooled"]
        out["contact_agreement"] = {"stance": _clean(stance), "swing": _clean(swing)}
        for i, leg in enumerate(LEGS):
            out["per_leg"][leg]["contact_agreement"] = {
                "stance": _clean(agree["per_leg"][0][i]),
                "swing": _clean(agree["per_leg"][1][i]),
            }
    return out


def evaluate_config(
    config: detect_config.Config, batch: Batch, calibration: str = "config"
) -> dict:
    """SPEC §9 metrics of a config on rollouts (``detector_flags`` + ``flag_metrics``)."""
    return flag_metrics(detector_flags(config.det, config.params, batch, calibration), batch)


def estimates_base_velocity(det: core.Detector) -> bool:
    """Whether ``det``'s signals hold a base-velocity estimate (``base_vel_b``)."""
    from jaxslip.tune.dataset import SHAPES

    log = {k: jax.ShapeDtypeStruct((2, *SHAPES[k]), jnp.float32) for k in det.inputs}
    log["contact"] = jax.ShapeDtypeStruct((2, 4), bool)
    log["t"] = jax.ShapeDtypeStruct((2,), jnp.float32)
    sig = jax.eval_shape(lambda lg: det.signals(lg, core.make_params(det))[0], log)
    return hasattr(sig, "base_vel_b")


@jax.jit(static_argnames="det")
def _base_vel(det: core.Detector, params, batch: Batch):
    return loss_mod.signals(det, batch, params).base_vel_b


@jax.jit
def _odometry(log):
    return jax.vmap(estimate.leg_odometry)(
        log["foot_pos_b"], log["foot_vel_b"], log["imu_gyro_b"], log["contact"]
    )


def horizontal_rmse(base_vel_b, truth: dict, select=None) -> float | None:
    """Horizontal RMSE [m/s] of base-velocity estimates against the truth.

    The estimate (N, T, 3) in B is rotated into W with the true attitude
    (``base_quat_w``) and its x, y compared with ``base_vel_w`` (a yaw-free
    comparison: the norm of the horizontal error does not depend on heading),
    over all samples of the rollouts ``select`` ((N,) bool; None: all).

    Returns:
      The RMSE, or None when no rollout is selected.
    """
    sel = slice(None) if select is None else np.asarray(select, bool)
    vel_b = np.asarray(base_vel_b, np.float64)[sel]
    if vel_b.size == 0:
        return None
    rot = rotations.quat_to_mat(np.asarray(truth["base_quat_w"], np.float64)[sel])
    err = (
        np.einsum("ntij,ntj->nti", rot, vel_b)[..., :2]
        - np.asarray(truth["base_vel_w"], np.float64)[sel][..., :2]
    )
    return float(np.sqrt(np.mean(np.sum(err * err, axis=-1))))


def base_velocity_errors(
    det: core.Detector, params, batch: Batch, truth: dict, ice: np.ndarray
) -> dict:
    """Horizontal base-velocity RMSE of ``det``'s estimate and of plain leg odometry.

    Both in float64, with the batch's contact input; plain leg odometry is the
    contact-weighted mean of the stance legs' kinematic base velocities (no
    IMU, no gate: ``estimate.leg_odometry``).

    Args:
      det: a detector that estimates base velocity (``estimates_base_velocity``).
      params: its parameters.
      batch: the rollouts (with ``imu_gyro_b`` among the inputs).
      truth: (N, T, ...) ``base_vel_w`` and ``base_quat_w`` of the rollouts.
      ice: (N,) bool, rollouts with a stance foot on ice.

    Returns:
      ``{"base_vel_rmse_mps": {"all", "ice", "no_ice"}, "leg_odometry_rmse_mps": {...}}``.
    """
    with jax.enable_x64(True):
        b64 = to_float64(batch)
        est = np.asarray(_base_vel(det, core.astype(params, jnp.float64), b64))
        odo = np.asarray(_odometry(b64.log))
    out = {}
    for name, v in (("base_vel_rmse_mps", est), ("leg_odometry_rmse_mps", odo)):
        out[name] = {"all": horizontal_rmse(v, truth), "ice": horizontal_rmse(v, truth, ice),
                     "no_ice": horizontal_rmse(v, truth, ~np.asarray(ice, bool))}  # fmt: skip
    return out
