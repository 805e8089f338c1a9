"""Datasets (``jaxslip.data``) → batches of rollouts for tuning and evaluation.

A ``Batch`` is what every stage after the dataset reads: the time stamps, the
detector inputs as a dict of named (N, T, ...) arrays (SPEC §10/§11 names,
always with ``contact``, the detector's α), the true contact over which losses
and metrics are counted, and the slip labels. Only valid rollouts (not
fallen, not diverged) are loaded; the invalid ones are counted so that
reports can say how many were dropped.
"""

import functools
import os
from collections.abc import Iterable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip import data, robots, schema, sharding
from jaxslip.errors import InputError
from jaxslip.model import contact as contact_model

CONTACT_SOURCES = ("estimated", "true", "planned", "fused")
GAITS = ("crawl", "trot")
_CONTACT_KEYS = {
    "estimated": ("q", "qd", "tau", "gravity_b"),
    "true": (),
    "planned": ("stance_planned",),
    # the dynamic estimate told the gait's planned stance (SPEC §3; a log that carries it)
    "fused": ("q", "qd", "tau", "gravity_b", "stance_planned"),
}
_FACTOR_KEYS = ("contact_true", "slip_label", "foot_mu", "stance_planned", "base_vel_w")
# derived, not stored: ||F|| / F_min of the torque contact estimate (``contact_source``
# "estimated" only), for detectors that name it among their (optional) inputs
RATIO = "contact_force_ratio"


class Batch(NamedTuple):
    """Rollouts for tuning or evaluation.

    Attributes:
      t: (T,) time stamps [s], common to all rollouts.
      log: dict of (N, T, ...) detector inputs (SPEC §10/§11 names), always
        with ``contact`` (N, T, 4) bool, the detector's α (estimated from
        torques, SPEC §3, unless stated otherwise).
      stance: (N, T, 4) bool, the true contact: the samples losses and
        metrics are counted over (SPEC §9).
      label: (N, T, 4) bool ground-truth slip labels (SPEC §8).
      valid: (N, T, 4) bool (or broadcastable), the samples that losses and
        metrics count (SPEC §9: every sample a robot sees, swing included;
        padding and a window's burn-in excluded); None: all.
    """

    t: np.ndarray
    log: dict
    stance: np.ndarray
    label: np.ndarray
    valid: np.ndarray | None = None


def take(batch: Batch, index) -> Batch:
    """The rollouts ``index`` (an index array or slice) of a batch."""
    valid = None if batch.valid is None else batch.valid[index]
    return Batch(batch.t, {k: v[index] for k, v in batch.log.items()},
                 batch.stance[index], batch.label[index], valid)  # fmt: skip


def n_rollouts(batch: Batch) -> int:
    """Number of rollouts in a batch."""
    return int(batch.label.shape[0])


def pad(batch: Batch, size: int) -> Batch:
    """``batch`` with ``size`` − N inert rollouts appended (as it is when N ≥ ``size``).

    The one padding of the rollout axis after the dataset (the tuner's bucketed
    counts, a split over devices, the evaluation's float64 copies): each added
    rollout is a copy of rollout 0 with its contact input (and contact force
    ratio), true stance and labels all False (zero), so no loss, calibration,
    count or metric sees it (tested for every registered detector). Numpy
    stays numpy, JAX arrays stay JAX.
    """
    n = n_rollouts(batch)
    if size <= n:
        return batch
    log, stance, label = sharding.pad_rollouts((batch.log, batch.stance, batch.label), size)
    real = (np.arange(size) < n)[:, None, None]
    log = {**log, "contact": log["contact"] & real} if "contact" in log else log
    if RATIO in log:  # no flag gate either (the estimator's φ)
        log[RATIO] = log[RATIO] * real
    valid = np.broadcast_to(real, np.shape(label))
    if batch.valid is not None:
        valid = sharding.pad_rollouts(batch.valid, size) & valid
    return Batch(batch.t, log, stance & real, label & real, valid)


def counted(batch: Batch):
    """The samples a loss or metric counts (SPEC §9: all, swing included): ``batch.valid``."""
    if batch.valid is not None:
        return batch.valid
    like = jnp if isinstance(batch.label, jax.Array) else np
    return like.ones(batch.label.shape, bool)


def to_jax(batch: Batch) -> Batch:
    """Every array of ``batch`` as a JAX array (``jnp.asarray``: on the default device)."""
    return jax.tree.map(jnp.asarray, batch)


class Loaded(NamedTuple):
    """A dataset ready for tuning or evaluation.

    Attributes:
      batch: the valid rollouts as a ``Batch`` of numpy arrays (of JAX arrays on the
        device from ``reduce_simulation``).
      rollout_index: (N,) dataset indices of the valid rollouts.
      n_invalid: number of invalid rollouts dropped.
      manifest: the dataset's manifest.
      contact_source: how ``batch.log["contact"]`` was obtained.
      factors: per-rollout scenario factors (``rollout_factors``).
      extra: the ``extra_keys`` arrays of the valid rollouts.
      robot: the robot of the rollouts (``robot_of_manifest``): its kinematics
        and contact model; the exported config records it.
      contact_f_min: F_min [N] the contact input was estimated with.
    """

    batch: Batch
    rollout_index: np.ndarray
    n_invalid: int
    manifest: dict
    contact_source: str
    factors: dict
    extra: dict
    robot: robots.Robot
    contact_f_min: "float | contact_model.ContactParams"


# per-sample shapes of the dataset arrays (after the (N, T) axes)
SHAPES = {k: key.shape for k, key in schema.ALL_KEYS.items()}


robot_of_manifest = data.robot_of_manifest


#: Largest interval between two stamps, in nominal intervals, that a log may have
#: (a few dropped samples in a row); beyond it no nominal interval exists.
MAX_GAP_INTERVALS = 5.0


def sample_interval(t: np.ndarray, source: str = "rollouts") -> float:
    """The nominal sample interval of the time stamps ``t`` [s]: the median interval.

    Metrics and the tuner's windows count samples, and a duration is a count
    times this interval (SPEC §9). Real logs have jittered stamps and dropped
    samples (SPEC §14's timing factors): the median is their nominal rate, and a
    dropped sample shortens a duration by one interval.

    Raises:
      InputError: fewer than two stamps, a stamp not after the one before, or a
        gap beyond ``MAX_GAP_INTERVALS`` nominal intervals.
    """
    dt = np.diff(np.asarray(t, np.float64))
    if dt.size == 0 or not np.all(dt > 0):
        raise InputError(source, "t", "time stamps must be strictly increasing, T >= 2")
    if np.allclose(dt, dt[0], rtol=1e-6, atol=1e-9):
        return float(dt[0])  # uniform: its first interval (the value before SPEC §14)
    nominal = float(np.median(dt))
    if dt.max() > MAX_GAP_INTERVALS * nominal:
        k = int(np.argmax(dt))
        raise InputError(source, "t", f"a gap of {dt[k]:.4g} s after t = {t[k]:.4g} s is over "
                         f"{MAX_GAP_INTERVALS:g} nominal intervals ({nominal:.4g} s)")  # fmt: skip
    return nominal


def _check_shapes(arrays: dict, source: str, n: int, t_len: int) -> None:
    for key, shape in SHAPES.items():
        if key in arrays and arrays[key].shape != (n, t_len) + shape:
            raise InputError(
                source, key, f"must have shape {(n, t_len) + shape}, got {arrays[key].shape}"
            )


def _check_finite(valid_arrays: dict, source: str) -> None:
    """Every float array of the valid rollouts (already selected) is finite."""
    for key, value in valid_arrays.items():
        if key in ("t", "valid", "rollout_index", "gait") or value.dtype == bool:
            continue
        if not _xp(value).isfinite(value).all():
            raise InputError(source, key, "NaN or inf in a valid rollout")


def estimate_contact(
    robot: robots.Robot,
    q,
    qd,
    tau,
    gravity_b,
    f_min,
    chunk: int | None = None,
    with_ratio: bool = False,
    rows: np.ndarray | None = None,
    source: str = "dataset",
    t: np.ndarray | None = None,
    stance_planned=None,
):
    """Contact α from joint torques (SPEC §3) via ``jaxslip.model.contact``, chunked over rollouts.

    One device program per chunk: the torque inputs of ``chunk`` rollouts go
    to the device and only α (and the ratio) come back, so the (N, T, 4, 3)
    forces never reach the host; the same program checks that the inputs are
    finite. ``rows`` picks the rollouts chunk by chunk (the valid ones), with
    no host copy of the whole torque arrays.

    Args:
      robot: the robot (its chain and gravity).
      q: (N, T, 12) joint angles [rad].
      qd: (N, T, 12) joint velocities [rad/s].
      tau: (N, T, 12) joint torques [Nm].
      gravity_b: (N, T, 3) gravity direction in B.
      f_min: the contact model: F_min [N] of the quasi-static estimate, or the
        dynamic estimate's ``contact.ContactParams`` (which needs ``t``).
      chunk: rollouts per call (default: 4 on the CPU, 256 on an accelerator).
      with_ratio: also return ||F|| / F_min (``contact.force_ratio``, float32; the
        dynamic estimate's F_n / f_on).
      rows: the rollouts to estimate (an index array; None: all N).
      source: the dataset's name, for the error.
      t: (T,) time stamps [s] (the dynamic estimate's dt).
      stance_planned: (N, T, 4) the gait's planned stance, told to the dynamic
        estimate (contact source "fused"); None: robot-only inputs.

    Returns:
      (M, T, 4) bool for M = len(rows) (or N); with ``with_ratio``,
      (contact, (M, T, 4) float32 ratio). JAX inputs give JAX arrays, on their device.

    Raises:
      InputError: NaN or inf in one of the torque inputs of a selected rollout.
    """
    xp = _xp(q)  # JAX arrays (on the device) stay there
    host = np.asarray if xp is np else (lambda x: x)
    if chunk is None:
        chunk = 4 if jax.default_backend() == "cpu" else 256
    rows = np.arange(q.shape[0]) if rows is None else np.asarray(rows)
    inputs = {"q": q, "qd": qd, "tau": tau, "gravity_b": gravity_b}
    if stance_planned is not None:
        if not isinstance(f_min, contact_model.ContactParams):
            raise InputError(source, "stance_planned", "the planned stance is told to the dynamic "
                             "contact estimate only (not to a quasi-static F_min)")  # fmt: skip
        inputs["stance_planned"] = stance_planned
    out, ratio = [], []
    for i in range(0, len(rows), chunk):
        r = rows[i : i + chunk]
        part = {k: (v[r[0] : r[-1] + 1] if _consecutive(r) else v[r]) for k, v in inputs.items()}
        if isinstance(f_min, contact_model.ContactParams):
            contact, r_f, finite = _dynamic_contact_chunk(robot, f_min, with_ratio, t, **part)
        else:
            contact, r_f, finite = _contact_chunk(robot, float(f_min), with_ratio, **part)
        bad = [k for k, ok in zip(inputs, np.asarray(finite), strict=False) if not ok]  # 4 checked
        if bad:
            raise InputError(source, bad[0], "NaN or inf in a valid rollout")
        out.append(host(contact))
        if with_ratio:
            ratio.append(host(r_f))
    shape = (len(rows), q.shape[1], 4)
    contact = xp.concatenate(out, axis=0) if out else xp.zeros(shape, bool)
    if not with_ratio:
        return contact
    return contact, xp.concatenate(ratio, axis=0) if ratio else xp.zeros(shape, np.float32)


def _xp(x):
    """The array module of ``x``: ``numpy`` (host) or ``jax.numpy`` (it stays on its device)."""
    return np if isinstance(x, np.ndarray) else jnp


def _consecutive(rows: np.ndarray) -> bool:
    """True if ``rows`` is a run of consecutive indices (then a slice, not a copy, reads it)."""
    return len(rows) > 0 and bool(np.all(np.diff(rows) == 1))


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def _contact_chunk(robot, f_min, with_ratio, q, qd, tau, gravity_b):
    """One chunk of ``estimate_contact``: (α, ratio or None, (4,) all-finite per input)."""
    force, contact = contact_model.estimate_contact(robot, q, qd, tau, gravity_b, f_min=f_min)
    ratio = contact_model.force_ratio(force, f_min).astype(jnp.float32) if with_ratio else None
    finite = jnp.stack([jnp.isfinite(x).all() for x in (q, qd, tau, gravity_b)])
    return contact, ratio, finite


@functools.partial(jax.jit, static_argnums=(0, 2))
def _dynamic_contact_chunk(robot, params, with_ratio, t, q, qd, tau, gravity_b,
                           stance_planned=None):  # fmt: skip
    """``_contact_chunk`` of the dynamic estimate (``contact.dynamic_contact``)."""

    def one(q1, qd1, tau1, g1, planned):
        log = {"t": t, "q": q1, "qd": qd1, "tau": tau1, "gravity_b": g1,
               "stance_planned": planned}  # fmt: skip
        contact, normal, height, _ = contact_model.dynamic_contact(robot, params, log)
        return contact, contact_model.gate_ratio(params, normal, height)

    contact, ratio = jax.vmap(one)(q, qd, tau, gravity_b, stance_planned)
    ratio = ratio.astype(jnp.float32) if with_ratio else None
    finite = jnp.stack([jnp.isfinite(x).all() for x in (q, qd, tau, gravity_b)])
    return contact, ratio, finite


def rollout_factors(arrays: dict) -> dict[str, np.ndarray]:
    """Scenario factors of each rollout.

    * ``gait``: the dataset's recorded ``gait`` ("crawl"/"trot"); datasets
      written before it was recorded: "trot" if the mean number of planned
      stance legs is below 3, else "crawl";
    * ``speed_mps``: mean horizontal trunk speed in W [m/s];
    * ``ice_mu``: lowest friction coefficient under a foot in true contact
      (the ground's when the robot never touched ice);
    * ``ice_fraction``: fraction of stance samples on μ < 0.3;
    * ``slip_fraction``: fraction of stance samples labelled slipping.

    Args:
      arrays: dict with (N, T, ...) ``stance_planned``, ``base_vel_w``,
        ``foot_mu``, ``contact_true``, ``slip_label`` and optionally (N,) ``gait``.

    Returns:
      dict of (N,) arrays.
    """
    xp = _xp(arrays["contact_true"])  # on the device: computed there
    stance = arrays["contact_true"].astype(bool)
    n_stance = xp.maximum(stance.sum(axis=(1, 2)), 1)
    mu = xp.where(stance, arrays["foot_mu"], np.inf)
    if "gait" in arrays:
        gait = np.asarray(arrays["gait"]).astype(str)
    else:
        legs = np.asarray(arrays["stance_planned"].sum(-1).mean(-1))
        gait = np.where(legs < 3.0, "trot", "crawl")
    factors = {
        "speed_mps": xp.linalg.norm(arrays["base_vel_w"][..., :2], axis=-1).mean(-1),
        "ice_mu": xp.where(xp.isfinite(mu.min(axis=(1, 2))), mu.min(axis=(1, 2)), np.nan),
        "ice_fraction": ((arrays["foot_mu"] < 0.3) & stance).sum(axis=(1, 2)) / n_stance,
        "slip_fraction": (arrays["slip_label"] & stance).sum(axis=(1, 2)) / n_stance,
    }
    return {"gait": gait} | {k: np.asarray(v) for k, v in factors.items()}


def from_arrays(
    arrays: dict,
    inputs: Iterable[str],
    contact_source: str = "estimated",
    contact_f_min: "float | contact_model.ContactParams | None" = None,
    extra_keys: tuple[str, ...] = (),
    manifest: dict | None = None,
    source: str = "dataset",
) -> Loaded:
    """``Loaded`` from a dict of dataset arrays (``jaxslip.data.load_rollouts``' layout).

    Used by ``load`` and by pipelines that simulate in memory. The robot is the
    manifest's (``robot_of_manifest``); ``contact_f_min`` None: the robot's default.

    Raises:
      InputError: a missing or malformed array (naming ``source`` and the
        field), no valid rollout.
    """
    if contact_source not in CONTACT_SOURCES:
        raise InputError(source, "contact_source", f"must be one of {CONTACT_SOURCES}")
    for key in ("t", "valid", "rollout_index", *_needed(inputs, contact_source, extra_keys)):
        if key not in arrays:
            raise InputError(source, key, "no such array in the dataset")
    t = np.asarray(arrays["t"], np.float64)
    valid = np.asarray(arrays["valid"], bool)
    n = valid.shape[0]
    if t.ndim != 1 or t.shape[0] < 2 or not np.all(np.diff(t) > 0):
        raise InputError(source, "t", "must be (T,) strictly increasing with T >= 2")
    _check_shapes(arrays, source, n, t.shape[0])
    if not valid.any():
        raise InputError(source, "valid", f"no valid rollout among {n}")
    robot = robot_of_manifest(manifest or {}, source)
    if contact_f_min is None:
        contact_f_min = contact_model.default_contact_params(robot)
    elif not isinstance(contact_f_min, contact_model.ContactParams):
        contact_f_min = float(contact_f_min)
    inputs = tuple(inputs)
    # the valid rollouts of the arrays kept (none copied if all are valid); the torque inputs
    # of the contact estimate are read chunk by chunk, never copied whole
    rows = None if valid.all() else np.flatnonzero(valid)
    kept = set(_needed(inputs, contact_source, extra_keys)) - set(_CONTACT_KEYS["estimated"])
    kept |= {k for k in ("rollout_index", "gait", *inputs, *extra_keys) if k in arrays}
    kept -= {"contact", RATIO}
    arrays_all = arrays
    arrays = {k: (arrays_all[k] if rows is None else arrays_all[k][rows]) for k in sorted(kept)}
    arrays["t"] = t
    _check_finite(arrays, source)
    ratio = None
    if contact_source in ("estimated", "fused"):
        planned = arrays_all["stance_planned"] if contact_source == "fused" else None
        contact = estimate_contact(
            robot, *(arrays_all[k] for k in _CONTACT_KEYS["estimated"]), contact_f_min,
            with_ratio=RATIO in inputs, rows=rows, source=source, t=t, stance_planned=planned,
        )  # fmt: skip
        if RATIO in inputs:
            contact, ratio = contact
    elif contact_source == "true":
        contact = arrays["contact_true"].astype(bool)
    else:
        contact = arrays["stance_planned"].astype(bool)
    xp = _xp(arrays["contact_true"])  # JAX arrays stay on their device
    log = {k: xp.asarray(arrays[k], np.float32) for k in inputs if k not in ("contact", RATIO)}
    log["contact"] = contact
    if ratio is not None:  # only where contact is estimated from torques (SPEC §3)
        log[RATIO] = ratio
    batch = Batch(
        t=t,
        log=log,
        stance=xp.asarray(arrays["contact_true"], bool),
        label=xp.asarray(arrays["slip_label"], bool),
    )
    return Loaded(
        batch=batch,
        rollout_index=np.asarray(arrays["rollout_index"]),
        n_invalid=int(n - valid.sum()),
        manifest=manifest or {},
        contact_source=contact_source,
        factors=rollout_factors(arrays),
        extra={k: arrays[k] for k in extra_keys},
        robot=robot,
        contact_f_min=contact_f_min,
    )


def concatenate(parts: list[Loaded], manifest: dict, n_invalid: int = 0) -> Loaded:
    """One ``Loaded`` of the rollouts of several (chunks of one dataset, in order).

    JAX arrays are joined on their device, numpy ones on the host. ``n_invalid``:
    invalid rollouts of chunks that gave no part (none of their rollouts valid).
    """
    first = parts[0]

    def join(xs):
        return _xp(xs[0]).concatenate(xs, axis=0)

    batch = Batch(
        t=first.batch.t,
        log={k: join([p.batch.log[k] for p in parts]) for k in first.batch.log},
        stance=join([p.batch.stance for p in parts]),
        label=join([p.batch.label for p in parts]),
    )
    return first._replace(
        batch=batch,
        rollout_index=np.concatenate([p.rollout_index for p in parts]),
        n_invalid=n_invalid + sum(p.n_invalid for p in parts),
        manifest=manifest,
        factors={k: np.concatenate([p.factors[k] for p in parts]) for k in first.factors},
        extra={k: join([p.extra[k] for p in parts]) for k in first.extra},
    )


def reduce_simulation(
    simulation,
    inputs: Iterable[str],
    contact_source: str = "estimated",
    contact_f_min: "float | contact_model.ContactParams | None" = None,
    extra_keys: tuple[str, ...] = (),
) -> Loaded:
    """``load`` of rollouts simulated on the device (``jaxslip.on_device.Simulation``).

    Each chunk is reduced where it was simulated to what ``load`` gives (the inputs
    asked for, the contact estimate, labels, factors; float32 as a dataset holds them):
    the same ``Loaded`` as ``load`` of the dataset the simulation would write, its
    arrays JAX arrays on the device. A chunk with no valid rollout gives none.

    Raises:
      InputError: as ``from_arrays``; no valid rollout in any chunk.
    """
    name = str(simulation)
    keys = _needed(inputs, contact_source, extra_keys)
    invalid = 0

    def one(arrays, manifest):
        nonlocal invalid
        if not np.any(arrays["valid"]):
            invalid += int(arrays["valid"].shape[0])
            return None
        arrays = data.with_derived(arrays, None, manifest, name)
        return from_arrays(arrays, inputs, contact_source, contact_f_min, extra_keys, manifest,
                           name)  # fmt: skip

    missing = [k for k in keys if k not in simulation.keys()]
    if missing:
        raise InputError(name, missing[0], "not recorded by this simulation (--record)")
    manifest, parts = simulation.reduce(one)
    parts = [p for p in parts if p is not None]
    if not parts:
        raise InputError(name, "valid", f"no valid rollout among {manifest['rollouts']}")
    return concatenate(parts, manifest, invalid)


def _needed(inputs, contact_source, extra_keys) -> list[str]:
    keys = [k for k in inputs if k not in ("contact", RATIO)] + list(_FACTOR_KEYS)
    keys += list(_CONTACT_KEYS[contact_source]) + list(extra_keys)
    return sorted(set(keys))


def load(
    directory: data.Source,
    inputs: Iterable[str] = schema.FOOT_KEYS,
    contact_source: str = "estimated",
    contact_f_min: "float | contact_model.ContactParams | None" = None,
    extra_keys: tuple[str, ...] = (),
) -> Loaded:
    """Loads a dataset's valid rollouts as a ``Batch``.

    Args:
      directory: dataset directory (``jaxslip simulate --out``), or a
        ``data.MemoryDataset`` (simulated in this process, never written).
      inputs: the detector inputs to load (``core.Detector.inputs`` and
        ``optional_inputs``, or the union of several detectors'); the derived
        ``contact_force_ratio`` is added where contact is estimated.
      contact_source: the detector's contact input: ``"estimated"`` from
        torques (SPEC §3, the default: what a robot has), ``"true"``
        (simulator contact), ``"planned"`` (the gait's stance phase) or ``"fused"``
        (the dynamic estimate told the planned stance, SPEC §3).
      contact_f_min: the contact model of the estimate: F_min [N] of the quasi-static
        one, or the dynamic one's ``contact.ContactParams`` (None: the dynamic one
        with the dataset robot's defaults, ``contact.default_contact_params``).
      extra_keys: further arrays to load (returned in ``Loaded.extra``).

    Returns:
      ``Loaded``.

    Raises:
      InputError: not a dataset, a missing or malformed array (naming the
        file and field), no valid rollout.
    """
    if not isinstance(directory, data.MemoryDataset):
        directory = os.fspath(directory)
    source = data.describe(directory)
    if contact_source not in CONTACT_SOURCES:
        raise InputError(source, "contact_source", f"must be one of {CONTACT_SOURCES}")
    manifest = data.load_manifest(directory)
    keys = _needed(inputs, contact_source, extra_keys)
    if "gait" in manifest.get("keys", ()):  # datasets before it was recorded: guessed
        keys.append("gait")
    arrays = data.load_rollouts(directory, keys)
    return from_arrays(arrays, inputs, contact_source, contact_f_min, extra_keys, manifest, source)


def select_gait(loaded: Loaded, gait: str | None, source: str = "dataset") -> Loaded:
    """The rollouts of one gait (``rollout_factors``' ``gait``), or all for None.

    The thesis tunes crawl and trot separately (SPEC §4); one config for both
    is a compromise, since trot's stance feet move differently in B.

    Raises:
      InputError: unknown gait, or no valid rollout of that gait.
    """
    if gait is None:
        return loaded
    if gait not in GAITS:
        raise InputError(source, "gait", f"must be one of {GAITS}, got {gait!r}")
    idx = np.where(loaded.factors["gait"] == gait)[0]
    if len(idx) == 0:
        raise InputError(source, "gait", f"no valid {gait} rollout in the dataset")
    return loaded._replace(
        batch=take(loaded.batch, idx),
        rollout_index=loaded.rollout_index[idx],
        factors={k: v[idx] for k, v in loaded.factors.items()},
        extra={k: v[idx] for k, v in loaded.extra.items()},
    )


def split_rollouts(n: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random train/validation split by rollout, reproducible from ``seed``.

    Args:
      n: number of rollouts (>= 2).
      val_fraction: share of rollouts for validation, in (0, 1); at least one
        rollout goes to each side.
      seed: split seed.

    Returns:
      (train_index, val_index), sorted int arrays.
    """
    if n < 2:
        raise InputError("dataset", "valid", f"need at least 2 valid rollouts to split, got {n}")
    if not 0.0 < val_fraction < 1.0:
        raise InputError("split", "val_fraction", f"must be in (0, 1), got {val_fraction}")
    perm = np.asarray(jax.random.permutation(jax.random.key(seed), n))
    n_val = int(np.clip(round(val_fraction * n), 1, n - 1))
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])
