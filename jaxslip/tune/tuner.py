"""Gradient tuning of any detector with optax; calibration and export.

One optimisation step (``make_update_step``, jitted once, optax
``init``/``update``):

1. the soft detector (``loss.loss``) on a batch of training rollouts: the
   detector's signals at the current parameters, its calibrated fields from
   them (e.g. the thesis's ε_v, eq. 4.2.5), soft flags at temperature T;
2. soft-F1 (default) or class-weighted cross-entropy against ``slip_label``
   over true-stance samples; gradient w.r.t. the unconstrained reals of the
   detector's tuned fields (``core.to_unconstrained``); one Adam step.

Temperature: geometric schedule T_k = T_0 (T_end / T_0)^(k / (K − 1)); T_end
is small enough that soft and hard flags agree on almost every sample
(``soft_hard_agreement`` measures it). Every ``eval_every`` steps the *hard*
detector is run on the validation rollouts, calibrated on the training
rollouts, and the soft loss is computed on them at one fixed temperature
(``TunerConfig.val_temperature``). A check is better than the best so far if
its validation F1 is higher, or equal with a lower validation loss
(``better``): F1 on a small validation set is a step function of the
parameters, and ties on it must not end the search before the parameters have
moved. The best check's parameters are kept (step 0: the start) and tuning
stops after ``patience`` checks without a better one. When no check beats the
start, ``TuneResult.unchanged`` says so: the result *is* the starting point.

Everything is reproducible from ``TunerConfig.seed`` (rollout minibatches are
drawn from it; the train/validation split has its own seed).

Several devices (``tune(devices=...)``, ``jaxslip.sharding``): the rollouts
are copied to every device of a 1-D mesh and each step's minibatch, like
the calibration and validation passes, is split over the devices on the
rollout axis inside ``jit``; the loss and the metrics are sums and pooled
percentiles over rollouts, so the result is the same up to float32
reordering of those sums. One device runs exactly the unsharded programs.
"""

import dataclasses
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxslip import sharding
from jaxslip.detect import config as detect_config
from jaxslip.detect import core
from jaxslip.detect import metrics as metrics_mod
from jaxslip.tune import dataset
from jaxslip.tune import loss as loss_mod
from jaxslip.tune.dataset import Batch, sample_interval
from jaxslip.tune.dataset import pad as pad_rollouts  # the rollout-axis helpers: dataset's
from jaxslip.tune.dataset import to_jax as _to_jax


@dataclasses.dataclass(frozen=True)
class TunerConfig:
    """Settings of ``tune``.

    Attributes:
      steps: maximum number of optimisation steps.
      learning_rate: Adam step size (on the unconstrained parameters).
      loss: ``"soft_f1"`` or ``"weighted_ce"``.
      temperature_start: T_0, relative to the detector's soft scales.
      temperature_end: T_end.
      eval_every: steps between validation evaluations of the hard detector.
      patience: evaluations without a better one (``better``: higher validation F1,
        or equal F1 and lower validation loss) before stopping.
      batch_rollouts: training rollouts per step (None: all); with windows,
        windows per step.
      seed: seed of the minibatch draws.
      window_s: None (each step differentiates through whole rollouts) or the
        length [s] of the windows each step draws instead (any rollout, any
        window but the first): each window starts from the carry the hard
        detector has there (a warm-started filter), refreshed at every
        evaluation, so a step costs a window's scan, not the whole log's.
      burn_in_s: the first part of each window left out of the loss [s], while
        the warm start settles.
      per_leg: tune per-leg fields (the estimator's θ_on) leg by leg; False
        (default) moves the four together (``tie_legs``): hind-leg slips are
        rare in ``random``, and four free thresholds learnt to ignore them
        (held-out RH F1 0.20 free, 0.84 tied; BENCHMARKS.md).
      val_temperature: the fixed relative temperature of the validation loss
        (the secondary criterion of ``better``); None: the schedule's geometric
        middle √(T_0 T_end), soft enough to rank parameters whose hard flags tie.
    """

    steps: int = 200
    learning_rate: float = 0.05
    loss: str = "soft_f1"
    temperature_start: float = 0.3
    temperature_end: float = 0.003
    eval_every: int = 10
    patience: int = 6
    batch_rollouts: int | None = None
    seed: int = 0
    window_s: float | None = None
    burn_in_s: float = 0.2
    per_leg: bool = False
    val_temperature: float | None = None

    def __post_init__(self):
        if self.loss not in loss_mod.LOSSES:
            raise ValueError(f"loss must be one of {loss_mod.LOSSES}")
        if not (self.steps >= 1 and self.eval_every >= 1 and self.patience >= 1):
            raise ValueError("steps, eval_every and patience must be >= 1")
        if not 0.0 < self.temperature_end <= self.temperature_start:
            raise ValueError("need 0 < temperature_end <= temperature_start")
        if self.window_s is not None and not 0.0 <= self.burn_in_s < self.window_s:
            raise ValueError("need 0 <= burn_in_s < window_s")
        if self.val_temperature is not None and not self.val_temperature > 0.0:
            raise ValueError("need val_temperature > 0")

    def validation_temperature(self) -> float:
        """The relative temperature of the validation loss (``val_temperature``)."""
        if self.val_temperature is not None:
            return float(self.val_temperature)
        return float(np.sqrt(self.temperature_start * self.temperature_end))


#: a validation loss must be lower by more than this (relative) to count as better
LOSS_TOLERANCE = 1e-6


def better(f1: float, loss: float, best_f1: float, best_loss: float) -> bool:
    """Whether a validation check beats the best so far: higher F1, or equal F1 and lower loss.

    F1 is primary (what the tuner is for); the validation loss (soft, at a fixed
    temperature) breaks exact ties, which on a small validation set are the
    rule rather than the exception. The loss must drop by more than
    ``LOSS_TOLERANCE`` relative, so float rounding of an unchanged detector is
    not progress.
    """
    if f1 != best_f1:
        return f1 > best_f1
    return loss < best_loss - LOSS_TOLERANCE * max(1.0, abs(best_loss))


def tie_legs(det: core.Detector) -> optax.GradientTransformation:
    """Replaces the gradient of each tuned per-leg field by its mean over the legs.

    Chained before Adam, the legs of such a field get identical updates (Adam
    keeps one state per element, and their gradients and states stay equal),
    so legs that start equal stay equal and their common value is tuned; legs
    that start apart keep their offsets.
    """
    names = [n for n in core.tunable_names(det) if core.field(det, n).per_leg]

    def update(grads, state, params=None):
        del params
        tied = {n: jnp.broadcast_to(jnp.mean(grads[n], -1, keepdims=True), grads[n].shape)
                for n in names if n in grads}  # fmt: skip
        return {**grads, **tied}, state

    return optax.GradientTransformation(lambda params: optax.EmptyState(), update)


def make_optimizer(det: core.Detector, config: TunerConfig) -> optax.GradientTransformation:
    """Adam at ``config.learning_rate``, after ``tie_legs`` unless ``config.per_leg``."""
    adam = optax.adam(config.learning_rate)
    return adam if config.per_leg else optax.chain(tie_legs(det), adam)


def temperature_schedule(config: TunerConfig) -> np.ndarray:
    """(steps,) geometric temperatures from T_0 to T_end."""
    k = np.arange(config.steps) / max(config.steps - 1, 1)
    return config.temperature_start * (config.temperature_end / config.temperature_start) ** k


def split(batch: Batch, mesh) -> Batch:
    """Inside jit: the batch's rollout axis split over ``mesh`` (None: as it is).

    Windows (``t`` with a leading axis too) are split with their time stamps.
    """
    if mesh is None:
        return batch
    if jnp.ndim(batch.t) == 2:
        return Batch(*sharding.constrain_rollouts(tuple(batch), mesh))
    return Batch(batch.t, *sharding.constrain_rollouts(tuple(batch[1:]), mesh))


def multi(mesh):
    """The mesh if it has several devices, else None (one device: unsharded programs)."""
    return mesh if mesh is not None and mesh.devices.size > 1 else None


def make_update_step(
    det: core.Detector,
    optimizer: optax.GradientTransformation,
    kind: str,
    mesh: sharding.Mesh | None = None,
) -> Callable:
    """The whole update step, jitted: soft loss, gradient, optax update.

    Args:
      det: the detector.
      optimizer: the optax optimiser.
      kind: loss name (``loss.LOSSES``).
      mesh: 1-D rollout mesh (``jaxslip.sharding``): the step's minibatch is
        split over it; None: unsharded.

    Returns:
      ``step(u, opt_state, base, batch, index, temperature, scale, windows=None)
      -> (u, opt_state, loss, calibrated params)``, with ``index`` (B,) the
      training rollouts of this step, or with ``windows`` = (carries, length,
      burn) (``loss.window_carries``) a pair (rollouts (B,), windows (B,)).
      Shapes and dtypes stay fixed between steps, so it is traced once
      (``step.traces`` counts traces, for tests).
    """
    traces = [0]

    def step(u, opt_state, base, batch: Batch, index, temperature, scale, windows=None):
        traces[0] += 1  # runs at trace time only
        if windows is None:
            sub, carry = split(take_jax(batch, index), mesh), None
        else:  # index: (rollout, window) pairs; windows: (carries, length, burn)
            carries, length, burn = windows
            sub, carry = loss_mod.window_batch(batch, carries, *index, length, burn)
            sub = split(sub, mesh)

        def objective(u_):
            return loss_mod.loss(det, u_, base, sub, temperature, scale, kind, carry)

        (value, params), grads = jax.value_and_grad(objective, has_aux=True)(u)
        updates, opt_state = optimizer.update(grads, opt_state, u)
        return optax.apply_updates(u, updates), opt_state, value, params

    jitted = jax.jit(step)
    windowed = jax.jit(
        lambda u, o, b, bt, i, t, s, c, length, burn: step(u, o, b, bt, i, t, s, (c, length, burn)),
        static_argnums=(8, 9),
    )

    def call(u, opt_state, base, batch, index, temperature, scale, windows=None):
        if windows is None:
            return jitted(u, opt_state, base, batch, index, temperature, scale)
        return windowed(u, opt_state, base, batch, index, temperature, scale, *windows)

    call.traces = traces
    return call


def bucket_size(n: int) -> int:
    """The rollout count the tuner's programs are compiled for: ``n`` rounded up.

    To a multiple of 2^(b − 4), b the bit length of n − 1: at most 1/8 more
    rollouts, and n itself up to 16. Datasets whose valid counts differ a
    little (another seed, a GPU rerun that loses a few more rollouts) then
    share shapes, so the compilation cache serves them (3044 and 3048 → 3072).
    """
    n = int(n)
    if n <= 16:
        return n
    step = 1 << ((n - 1).bit_length() - 4)
    return -(-n // step) * step


def take_jax(batch: Batch, index) -> Batch:
    """``dataset.take`` inside jit (an index array of rollouts)."""
    valid = None if batch.valid is None else batch.valid[index]
    return Batch(batch.t, {k: v[index] for k, v in batch.log.items()},
                 batch.stance[index], batch.label[index], valid)  # fmt: skip


@jax.jit(static_argnames=("det", "length"))
def _window_carries(det: core.Detector, params, batch: Batch, length: int):
    return loss_mod.window_carries(det, batch, params, length)


@jax.jit(static_argnames=("det", "mesh"))
def _calibrate(det: core.Detector, params, batch: Batch, mesh=None):
    return loss_mod.calibrated(det, split(batch, mesh), params)


def calibrate(det: core.Detector, params, batch: Batch, mesh: sharding.Mesh | None = None):
    """``params`` with ``det``'s calibrated fields set from ``batch`` (pooled over rollouts).

    Args:
      det: the detector.
      params: its parameters.
      batch: the calibration (training) rollouts.
      mesh: rollout mesh to split the rollouts over (None: unsharded).
    """
    return _calibrate(det, params, batch, multi(mesh))


@jax.jit(static_argnames=("det", "dt", "mesh"))
def _hard_counts(det: core.Detector, params, batch: Batch, dt, mesh=None) -> metrics_mod.Metrics:
    batch = split(batch, mesh)
    flags = loss_mod.hard_flags(det, batch, params)
    return metrics_mod.detection_metrics(flags, batch.label, batch.stance, dt,
                                         valid=batch.valid)[1]  # fmt: skip


def hard_metrics(
    det: core.Detector, params, batch: Batch, mesh: sharding.Mesh | None = None
) -> dict[str, float]:
    """Pooled SPEC §9 metrics of the hard detector with ``params`` as they are, on ``batch``.

    ``mesh``: rollout mesh to split the rollouts over (None: unsharded).
    """
    dt = sample_interval(np.asarray(batch.t))
    m = _hard_counts(det, params, batch, dt, multi(mesh))
    return {k: float(v) for k, v in m._asdict().items()}


@jax.jit(static_argnames=("det", "kind", "mesh"))
def _soft_loss(det: core.Detector, params, batch: Batch, temperature, scale, kind, mesh=None):
    batch = split(batch, mesh)
    temps = temperature * scale
    flags = core.batch_flags(det, loss_mod.signals(det, batch, params, temps), params, temps)
    return loss_mod.flag_loss(kind, flags, batch.label, dataset.counted(batch))


def validation_loss(
    det: core.Detector,
    params,
    batch: Batch,
    temperature: float,
    scale: jax.Array,
    kind: str = "soft_f1",
    mesh: sharding.Mesh | None = None,
) -> float:
    """The soft loss ``kind`` of ``params`` (already calibrated) on ``batch`` at ``temperature``.

    Unlike ``loss.loss`` it does not recalibrate on ``batch``: the validation
    rollouts are scored with the thresholds calibrated on the training ones, as
    the hard validation metrics are.
    """
    t = jnp.asarray(temperature, jnp.result_type(float))
    return float(_soft_loss(det, params, batch, t, scale, kind, multi(mesh)))


def signal_scales(det: core.Detector, params, batch: Batch) -> jax.Array:
    """(K,) soft scales of ``det`` on ``batch`` at ``params`` (``loss.scales``), jitted."""
    return jax.jit(loss_mod.scales, static_argnums=0)(det, batch, params)


def soft_hard_agreement(
    det: core.Detector, params, batch: Batch, temperature: float, scale: jax.Array
) -> dict[str, float]:
    """How far the soft detector at ``temperature`` is from the hard one on ``batch``.

    Both use ``params`` calibrated on ``batch``.

    Returns:
      ``disagree_fraction``: samples where round(soft) ≠ hard;
      ``soft_f1`` and ``hard_f1`` (soft F1 = 1 − soft-F1 loss).
    """

    @jax.jit
    def run(params, batch, temperature, scale):
        sig = loss_mod.signals(det, batch, params)
        params = det.calibrate(sig, params)
        temps = temperature * scale
        soft_sig = loss_mod.signals(det, batch, params, temps)
        soft = core.batch_flags(det, soft_sig, params, temps)
        hard = core.batch_flags(det, sig, params)
        stance = dataset.counted(batch)  # every sample (SPEC §9)
        disagree = jnp.sum(((soft > 0.5) != hard) & stance) / jnp.maximum(jnp.sum(stance), 1)
        soft_f1 = 1.0 - loss_mod.soft_f1_loss(soft, batch.label, stance)
        hard_f1 = 1.0 - loss_mod.soft_f1_loss(hard.astype(soft.dtype), batch.label, stance)
        return disagree, soft_f1, hard_f1

    d, s, h = run(params, batch, jnp.asarray(temperature, jnp.result_type(float)), scale)
    return {"disagree_fraction": float(d), "soft_f1": float(s), "hard_f1": float(h)}


class TuneResult(NamedTuple):
    """Outcome of ``tune``.

    Attributes:
      params: the parameters of the best validation check (``better``: hard
        validation F1, then validation loss), calibrated on the training rollouts.
      best_step: the step those parameters come from (0: the start).
      steps_run: steps taken before stopping.
      history: ``step``, ``loss``, ``temperature`` per step; ``eval_step``,
        ``val_f1``, ``val_loss``, ``val_precision``, ``val_recall``,
        ``val_event_recall``, ``train_f1`` per evaluation.
      val_metrics: pooled validation metrics at ``params`` (``hard_metrics``).
      scales: (K,) soft scales used by the soft flags.
      seconds: wall-clock time of tuning, including compilation [s].
    """

    params: Any
    best_step: int
    steps_run: int
    history: dict
    val_metrics: dict
    scales: np.ndarray
    seconds: float

    @property
    def unchanged(self) -> bool:
        """No validation check beat the start: the result is the starting point."""
        return self.best_step == 0

    def outcome(self) -> str:
        """One line saying what tuning did (printed by ``jaxslip tune``, kept in provenance)."""
        h = self.history
        f1, loss = h["val_f1"], h["val_loss"]
        checks = len(h["eval_step"]) - 1
        if self.unchanged:
            lo, hi = (min(f1[1:]), max(f1[1:])) if checks else (f1[0], f1[0])
            return (f"unchanged: the config equals its starting point (no validation check beat "
                    f"it: validation F1 {f1[0]:.4f} at the start, {lo:.4f}-{hi:.4f} at {checks} "
                    f"later checks; stopped after {self.steps_run} steps)")  # fmt: skip
        i = h["eval_step"].index(self.best_step)
        how = "F1" if f1[i] > f1[0] else "loss (F1 tied)"
        return (f"tuned: validation F1 {f1[0]:.4f} -> {f1[i]:.4f}, loss {loss[0]:.4f} -> "
                f"{loss[i]:.4f} at step {self.best_step} (better by {how}; stopped after "
                f"{self.steps_run} steps)")  # fmt: skip


class _Windows(NamedTuple):
    """A windowed tune's windows (``TunerConfig.window_s``), in samples."""

    length: int  # samples per window
    burn: int  # samples of each window's burn-in, left out of the loss
    n_windows: int  # windows a rollout holds past its first


def _windows(config: TunerConfig, train: Batch) -> _Windows | None:
    """The windows of a windowed tune (None: whole rollouts); rollouts need two or more."""
    if config.window_s is None:
        return None
    dt = sample_interval(np.asarray(train.t))
    length = int(round(config.window_s / dt))
    burn = int(round(config.burn_in_s / dt))
    n_windows = int(train.t.shape[0]) // length - 1
    if n_windows < 1:
        raise ValueError(f"window_s {config.window_s} s: rollouts need two windows or more")
    return _Windows(length, burn, n_windows)


def _minibatch(key: jax.Array, windows: _Windows | None, size: int, n_train: int, n_rows: int):
    """(next key, one step's minibatch index): ``size`` (rollout, window) pairs or rollouts."""
    if windows is not None:  # any rollout, any window (with replacement)
        key, k_r, k_w = jax.random.split(key, 3)
        index = (jax.random.randint(k_r, (size,), 0, n_train),
                 jax.random.randint(k_w, (size,), 0, windows.n_windows))  # fmt: skip
    elif size < n_train:
        key, sub = jax.random.split(key)
        index = jnp.sort(jax.random.choice(sub, n_train, (size,), replace=False))
    else:  # the whole set; its inert padding adds nothing to the loss
        index = jnp.arange(n_rows)
    return key, index


def tune(
    det: core.Detector,
    train: Batch,
    val: Batch,
    init,
    config: TunerConfig = TunerConfig(),
    on_step: Callable[[dict], None] | None = None,
    devices: sharding.Devices = None,
) -> TuneResult:
    """Tunes the detector's tuned fields (``core.tunable_names``) against the labels.

    Args:
      det: the detector.
      train: training rollouts (soft loss, calibration).
      val: validation rollouts (early stopping: ``better``).
      init: starting parameters (``core.make_params``).
      config: ``TunerConfig``.
      on_step: optional progress callback, called after each step with a dict
        (``step``, ``loss``, ``temperature``, and after evaluations
        ``val_f1``, ``val_loss``, ``best_val_f1``, ``best_val_loss``).
      devices: device selection (``sharding.rollout_mesh``; default: all
        local devices): minibatches, calibration and validation are split
        over them on the rollout axis.

    Returns:
      ``TuneResult``.
    """
    start = time.perf_counter()
    mesh = multi(sharding.rollout_mesh(devices))
    n_train = int(train.label.shape[0])  # real rollouts: minibatches come from these
    # compiled for bucketed counts (inert padding), so that nearby counts share programs
    train = pad_rollouts(_to_jax(train), bucket_size(n_train))
    val = pad_rollouts(_to_jax(val), bucket_size(int(val.label.shape[0])))
    if mesh is not None:
        train, val = sharding.replicate((train, val), mesh)
    n_rows = int(train.label.shape[0])
    size = n_train if config.batch_rollouts is None else min(config.batch_rollouts, n_train)
    temps = temperature_schedule(config)
    init = core.astype(init, jnp.result_type(float))
    scale = signal_scales(det, init, train)
    optimizer = make_optimizer(det, config)
    u = core.to_unconstrained(det, init)
    opt_state = optimizer.init(u)
    update = make_update_step(det, optimizer, config.loss, mesh)
    key = jax.random.key(config.seed)
    history = {k: [] for k in ("step", "loss", "temperature")}
    history.update({k: [] for k in ("eval_step", "val_f1", "val_loss", "val_precision",
                                    "val_recall", "val_event_recall", "train_f1")})  # fmt: skip
    t_val = config.validation_temperature()

    windows = _windows(config, train)
    if windows is not None:
        size = config.batch_rollouts or n_train
        carries = [_window_carries(det, init, train, windows.length)]

    def evaluate(step, params):
        if windows is not None:  # warm starts from the current parameters
            carries[0] = _window_carries(det, params, train, windows.length)
        params = calibrate(det, params, train, mesh)
        m = hard_metrics(det, params, val, mesh)
        val_loss = validation_loss(det, params, val, t_val, scale, config.loss, mesh)
        check = {"eval_step": step, "val_f1": _nan0(m["f1"]), "val_loss": val_loss,
                 "val_precision": m["precision"], "val_recall": m["recall"],
                 "val_event_recall": m["event_recall"],
                 "train_f1": _nan0(hard_metrics(det, params, train, mesh)["f1"])}  # fmt: skip
        for name, value in check.items():
            history[name].append(value)
        return check["val_f1"], val_loss

    best = init
    best_f1, best_loss = evaluate(0, init)
    best_step, since_best, steps_run = 0, 0, 0
    for k in range(config.steps):
        temperature = jnp.asarray(temps[k], jnp.result_type(float))
        key, index = _minibatch(key, windows, size, n_train, n_rows)
        window = () if windows is None else ((carries[0], windows.length, windows.burn),)
        u, opt_state, value, _ = update(u, opt_state, init, train, index, temperature, scale,
                                        *window)  # fmt: skip
        steps_run = k + 1
        history["step"].append(steps_run)
        history["loss"].append(float(value))
        history["temperature"].append(float(temps[k]))
        info = {"step": steps_run, "loss": float(value), "temperature": float(temps[k])}
        if steps_run % config.eval_every == 0 or steps_run == config.steps:
            params = core.to_constrained(det, u, init)
            f1, val_loss = evaluate(steps_run, params)
            if better(f1, val_loss, best_f1, best_loss):
                best_f1, best_loss, best, best_step = f1, val_loss, params, steps_run
                since_best = 0
            else:
                since_best += 1
            info.update(val_f1=f1, val_loss=val_loss, best_val_f1=best_f1,
                        best_val_loss=best_loss)  # fmt: skip
        if on_step is not None:
            on_step(info)
        if since_best >= config.patience:
            break
    best = calibrate(det, best, train, mesh)
    return TuneResult(
        params=sharding.to_host(best),
        best_step=best_step,
        steps_run=steps_run,
        history=history,
        val_metrics=hard_metrics(det, best, val, mesh),
        scales=np.asarray(sharding.to_host(scale)),
        seconds=time.perf_counter() - start,
    )


def _nan0(x: float) -> float:
    return 0.0 if not np.isfinite(x) else float(x)


def to_float64(batch: Batch) -> Batch:
    """The batch's float inputs as float64 numpy arrays (the runtime's precision)."""
    log = {k: (np.asarray(v, bool) if k == "contact" else np.asarray(v, np.float64))
           for k, v in batch.log.items()}  # fmt: skip
    return Batch(np.asarray(batch.t, np.float64), log, batch.stance, batch.label, batch.valid)


def calibrate_float64(det: core.Detector, params, train: Batch):
    """``params`` with calibrated fields set from ``train`` in float64, for export (SPEC §10).

    The signals are recomputed in float64, as the runtime computes them, so that
    exported thresholds (e.g. the thesis's absolute ε_v, numpy's linear
    percentile) sit where the runtime's signals put them. Returns float64 numpy
    values. A detector without calibrated fields (the estimator, Focchi's rules)
    skips the float64 copy of the rollouts and their signals.
    """
    with jax.enable_x64(True):
        p64 = core.astype(jax.device_get(params), jnp.float64)
        if not any(f.calibrated for f in det.fields):
            return jax.device_get(p64)
        out = jax.jit(loss_mod.calibrated, static_argnums=0)(det, to_float64(train), p64)
        return jax.device_get(out)


def to_config(det: core.Detector, params, contact_f_min: float, provenance: dict, robot=None):
    """The tuned parameters as a validated runtime ``detect.config.Config`` (SPEC §12).

    Args:
      det: the detector.
      params: its (calibrated) parameters.
      contact_f_min: F_min [N] the contact input was estimated with.
      provenance: record of data, seeds, settings and metrics.
      robot: the robot of the training data (recorded in the config).
    """
    return detect_config.make_config(det, params, contact_f_min, provenance, robot)
