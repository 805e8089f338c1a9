"""Gradient tuning of the thesis detector with optax; calibration and export.

One optimisation step (``make_update_step``, jitted once, optax
``init``/``update``):

1. the soft detector (``loss.loss``) on a batch of training rollouts: ΔV̄,
   ΔP filtered (eq. 4.2.3, 4.2.6, SPEC §10), ε_v = p-th percentile of stance
   ΔV̄ pooled over the batch (eq. 4.2.5), soft flags at temperature T;
2. soft-F1 (default) or class-weighted cross-entropy against ``slip_label``
   over true-stance samples; gradient w.r.t. the unconstrained parameters
   (``params``); one Adam step.

Temperature: geometric schedule T_k = T_0 (T_end / T_0)^(k / (K − 1)); T_end
is small enough that soft and hard flags agree on almost every sample
(``soft_hard_agreement`` measures it). Every ``eval_every`` steps the *hard*
detector is run on the validation rollouts with ε_v calibrated on the
training rollouts; the parameters with the best validation F1 are kept and
tuning stops after ``patience`` evaluations without improvement.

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
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxslip import sharding
from jaxslip.detect import metrics as metrics_mod
from jaxslip.detect import runtime
from jaxslip.tune import loss as loss_mod
from jaxslip.tune import params as params_mod
from jaxslip.tune.loss import Batch
from jaxslip.tune.params import Tunable

THESIS_DEFAULTS = {
    "crawl": params_mod.make_tunable(0.3, 99.0, 0.03, 20.0),
    "trot": params_mod.make_tunable(0.3, 95.0, 0.03, 20.0),
}


@dataclasses.dataclass(frozen=True)
class TunerConfig:
    """Settings of ``tune``.

    Attributes:
      steps: maximum number of optimisation steps.
      learning_rate: Adam step size (on the unconstrained parameters).
      loss: ``"soft_f1"`` or ``"weighted_ce"``.
      temperature_start: T_0, relative to the signal scales (``loss.signal_scales``).
      temperature_end: T_end.
      eval_every: steps between validation evaluations of the hard detector.
      patience: evaluations without improvement of validation F1 before stopping.
      batch_rollouts: training rollouts per step (None: all).
      seed: seed of the minibatch draws.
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

    def __post_init__(self):
        if self.loss not in loss_mod.LOSSES:
            raise ValueError(f"loss must be one of {loss_mod.LOSSES}")
        if not (self.steps >= 1 and self.eval_every >= 1 and self.patience >= 1):
            raise ValueError("steps, eval_every and patience must be >= 1")
        if not 0.0 < self.temperature_end <= self.temperature_start:
            raise ValueError("need 0 < temperature_end <= temperature_start")


def temperature_schedule(config: TunerConfig) -> np.ndarray:
    """(steps,) geometric temperatures from T_0 to T_end."""
    k = np.arange(config.steps) / max(config.steps - 1, 1)
    return config.temperature_start * (config.temperature_end / config.temperature_start) ** k


def _split(batch: Batch, mesh) -> Batch:
    """Inside jit: the batch's rollout axis split over ``mesh`` (None: as it is)."""
    if mesh is None:
        return batch
    return Batch(batch.t, *sharding.constrain_rollouts(tuple(batch[1:]), mesh))


def _multi(mesh):
    """The mesh if it has several devices, else None (one device: unsharded programs)."""
    return mesh if mesh is not None and mesh.devices.size > 1 else None


def make_update_step(
    optimizer: optax.GradientTransformation, kind: str, mesh: sharding.Mesh | None = None
) -> Callable:
    """The whole update step, jitted: soft loss, gradient, optax update.

    Args:
      optimizer: the optax optimiser.
      kind: loss name (``loss.LOSSES``).
      mesh: 1-D rollout mesh (``jaxslip.sharding``): the step's minibatch is
        split over it; None: unsharded.

    Returns:
      ``step(u, opt_state, batch, index, temperature, scales) ->
      (u, opt_state, loss, eps_v)``, with ``index`` (B,) the training
      rollouts of this step. Shapes and dtypes stay fixed between steps, so
      it is traced once (``step.traces`` counts traces, for tests).
    """
    traces = [0]

    def step(u, opt_state, batch: Batch, index, temperature, scales):
        traces[0] += 1  # runs at trace time only
        sub = _split(loss_mod.take(batch, index), mesh)

        def objective(u_):
            return loss_mod.loss(params_mod.to_constrained(u_), sub, temperature, scales, kind)

        (value, eps_v), grads = jax.value_and_grad(objective, has_aux=True)(u)
        updates, opt_state = optimizer.update(grads, opt_state, u)
        return optax.apply_updates(u, updates), opt_state, value, eps_v

    jitted = jax.jit(step)
    jitted.traces = traces
    return jitted


@jax.jit(static_argnames="mesh")
def _calibrate(tunable: Tunable, batch: Batch, mesh=None) -> jax.Array:
    batch = _split(batch, mesh)
    dv_bar, _ = loss_mod.signals(batch, tunable)
    return loss_mod.calibrate_eps_v(dv_bar, batch.contact, tunable.eps_v_percentile)


def calibrate(tunable: Tunable, batch: Batch, mesh: sharding.Mesh | None = None) -> jax.Array:
    """Per-leg absolute ε_v: p-th percentile of stance ΔV̄ over ``batch`` (SPEC §4).

    Args:
      tunable: parameters (m, p, f_c are used).
      batch: the calibration (training) rollouts.
      mesh: rollout mesh to split the rollouts over (None: unsharded).

    Returns:
      (4,) ε_v.
    """
    return _calibrate(tunable, batch, _multi(mesh))


@jax.jit(static_argnames="mesh")
def _hard_counts(
    tunable: Tunable, eps_v: jax.Array, batch: Batch, dt, mesh=None
) -> metrics_mod.Metrics:
    batch = _split(batch, mesh)
    flags = loss_mod.hard_flags(batch, tunable, eps_v)
    return metrics_mod.detection_metrics(flags, batch.label, batch.stance, dt)[1]


def hard_metrics(
    tunable: Tunable, eps_v: jax.Array, batch: Batch, mesh: sharding.Mesh | None = None
) -> dict[str, float]:
    """Pooled SPEC §9 metrics of the hard detector with absolute ε_v on ``batch``.

    ``mesh``: rollout mesh to split the rollouts over (None: unsharded).
    """
    dt = float(batch.t[1] - batch.t[0])
    eps_v = jnp.asarray(eps_v, jnp.result_type(float))
    m = _hard_counts(tunable, eps_v, batch, dt, _multi(mesh))
    return {k: float(v) for k, v in m._asdict().items()}


def signal_scales(tunable: Tunable, batch: Batch) -> jax.Array:
    """(s_v, s_p): ``loss.signal_scales`` at ``tunable``, raised to the starting thresholds.

    A start with ε_p far above every ΔP (or ε_v far above every ΔV̄) would
    otherwise put all samples deep in the sigmoids' flat tails, with no
    gradient to move the threshold back: s = max(data scale, threshold).
    """
    dv_bar, dp = jax.jit(loss_mod.signals)(batch, tunable)
    s = loss_mod.signal_scales(dv_bar, dp, batch.stance)
    eps_v = jnp.mean(calibrate(tunable, batch))
    return jnp.stack([jnp.maximum(s[0], eps_v), jnp.maximum(s[1], tunable.eps_p)])


def soft_hard_agreement(
    tunable: Tunable, batch: Batch, temperature: float, scales: jax.Array
) -> dict[str, float]:
    """How far the soft detector at ``temperature`` is from the hard one on ``batch``.

    Returns:
      ``disagree_fraction``: stance samples where round(soft) ≠ hard;
      ``soft_f1`` and ``hard_f1`` (soft F1 = 1 − soft-F1 loss).
    """

    @jax.jit
    def run(tunable, batch, temperature, scales):
        dv_bar, dp = loss_mod.signals(batch, tunable)
        eps_v = loss_mod.calibrate_eps_v(dv_bar, batch.contact, tunable.eps_v_percentile)
        soft = loss_mod.soft_flags(
            dv_bar, dp, batch.contact, eps_v, tunable.eps_p, temperature, scales
        )
        hard = batch.contact & (dv_bar > eps_v) & (dp > tunable.eps_p)
        stance = batch.stance
        disagree = jnp.sum(((soft > 0.5) != hard) & stance) / jnp.maximum(jnp.sum(stance), 1)
        soft_f1 = 1.0 - loss_mod.soft_f1_loss(soft, batch.label, stance)
        hard_f1 = 1.0 - loss_mod.soft_f1_loss(hard.astype(soft.dtype), batch.label, stance)
        return disagree, soft_f1, hard_f1

    d, s, h = run(tunable, batch, jnp.asarray(temperature, jnp.result_type(float)), scales)
    return {"disagree_fraction": float(d), "soft_f1": float(s), "hard_f1": float(h)}


class TuneResult(NamedTuple):
    """Outcome of ``tune``.

    Attributes:
      tunable: the parameters with the best validation F1 (hard detector).
      eps_v: (4,) ε_v calibrated on the training rollouts at ``tunable``.
      best_step: the step those parameters come from (0: the start).
      steps_run: steps taken before stopping.
      history: ``step``, ``loss``, ``temperature`` per step; ``eval_step``,
        ``val_f1``, ``val_precision``, ``val_recall``, ``val_event_recall``,
        ``train_f1`` per evaluation.
      val_metrics: pooled validation metrics at ``tunable`` (``hard_metrics``).
      scales: (2,) signal scales used by the soft flags.
      seconds: wall-clock time of tuning, including compilation [s].
    """

    tunable: Tunable
    eps_v: np.ndarray
    best_step: int
    steps_run: int
    history: dict
    val_metrics: dict
    scales: np.ndarray
    seconds: float


def tune(
    train: Batch,
    val: Batch,
    init: Tunable,
    config: TunerConfig = TunerConfig(),
    on_step: Callable[[dict], None] | None = None,
    devices: sharding.Devices = None,
) -> TuneResult:
    """Tunes m, p, ε_p and f_c of the thesis detector against the labels.

    Args:
      train: training rollouts (soft loss, ε_v calibration).
      val: validation rollouts (early stopping on the hard detector's F1).
      init: starting parameters.
      config: ``TunerConfig``.
      on_step: optional progress callback, called after each step with a dict
        (``step``, ``loss``, ``temperature``, and after evaluations
        ``val_f1``, ``best_val_f1``).
      devices: device selection (``sharding.rollout_mesh``; default: all
        local devices): minibatches, calibration and validation are split
        over them on the rollout axis.

    Returns:
      ``TuneResult``.
    """
    start = time.perf_counter()
    mesh = _multi(sharding.rollout_mesh(devices))
    train, val = (Batch(*(jnp.asarray(x) for x in b)) for b in (train, val))
    if mesh is not None:
        train, val = sharding.replicate((train, val), mesh)
    n_train = int(train.label.shape[0])
    size = n_train if config.batch_rollouts is None else min(config.batch_rollouts, n_train)
    temps = temperature_schedule(config)
    init = Tunable(*(jnp.asarray(x, jnp.result_type(float)) for x in init))
    scales = signal_scales(init, train)
    optimizer = optax.adam(config.learning_rate)
    u = params_mod.to_unconstrained(init)
    opt_state = optimizer.init(u)
    update = make_update_step(optimizer, config.loss, mesh)
    key = jax.random.key(config.seed)
    history = {k: [] for k in ("step", "loss", "temperature")}
    history.update(
        {
            k: []
            for k in (
                "eval_step",
                "val_f1",
                "val_precision",
                "val_recall",
                "val_event_recall",
                "train_f1",
            )
        }
    )

    def evaluate(step, tunable):
        eps_v = calibrate(tunable, train, mesh)
        m = hard_metrics(tunable, eps_v, val, mesh)
        history["eval_step"].append(step)
        history["val_f1"].append(_nan0(m["f1"]))
        history["val_precision"].append(m["precision"])
        history["val_recall"].append(m["recall"])
        history["val_event_recall"].append(m["event_recall"])
        history["train_f1"].append(_nan0(hard_metrics(tunable, eps_v, train, mesh)["f1"]))
        return _nan0(m["f1"])

    best_tunable = init
    best_f1 = evaluate(0, init)
    best_step, since_best, steps_run = 0, 0, 0
    for k in range(config.steps):
        if size < n_train:
            key, sub = jax.random.split(key)
            index = jnp.sort(jax.random.choice(sub, n_train, (size,), replace=False))
        else:
            index = jnp.arange(n_train)
        u, opt_state, value, _ = update(
            u, opt_state, train, index, jnp.asarray(temps[k], jnp.result_type(float)), scales
        )
        steps_run = k + 1
        history["step"].append(steps_run)
        history["loss"].append(float(value))
        history["temperature"].append(float(temps[k]))
        info = {"step": steps_run, "loss": float(value), "temperature": float(temps[k])}
        if steps_run % config.eval_every == 0 or steps_run == config.steps:
            tunable = params_mod.to_constrained(u)
            f1 = evaluate(steps_run, tunable)
            if f1 > best_f1:
                best_f1, best_tunable, best_step, since_best = f1, tunable, steps_run, 0
            else:
                since_best += 1
            info.update(val_f1=f1, best_val_f1=best_f1)
        if on_step is not None:
            on_step(info)
        if since_best >= config.patience:
            break
    eps_v = calibrate(best_tunable, train, mesh)
    return TuneResult(
        tunable=best_tunable,
        eps_v=np.asarray(eps_v),
        best_step=best_step,
        steps_run=steps_run,
        history=history,
        val_metrics=hard_metrics(best_tunable, eps_v, val, mesh),
        scales=np.asarray(scales),
        seconds=time.perf_counter() - start,
    )


def _nan0(x: float) -> float:
    return 0.0 if not np.isfinite(x) else float(x)


def calibrate_float64(tunable: Tunable, train: Batch) -> np.ndarray:
    """ε_v for export: numpy's linear percentile of float64 stance ΔV̄ (SPEC §10).

    The signals are recomputed in float64 (as the runtime does) so that the
    exported absolute thresholds sit where the runtime's ΔV̄ puts them.
    """
    with jax.enable_x64(True):
        t64 = Tunable(*(jnp.asarray(float(x), jnp.float64) for x in tunable))
        b64 = Batch(
            np.asarray(train.t, np.float64),
            *(np.asarray(x, np.float64) for x in train[1:5]),
            *train[5:],
        )
        dv_bar, _ = jax.jit(loss_mod.signals)(b64, t64)
        dv_bar = np.asarray(dv_bar)
    contact = np.asarray(train.contact, bool)
    p = float(tunable.eps_v_percentile)
    return np.array(
        [
            np.percentile(dv_bar[..., i][contact[..., i]], p) if contact[..., i].any() else np.inf
            for i in range(4)
        ]
    )


def to_config(tunable: Tunable, eps_v, contact_f_min: float, provenance: dict) -> runtime.Config:
    """The SPEC §10 config (schema version 1) of tuned parameters, validated.

    Args:
      tunable: tuned m, p, ε_p, f_c.
      eps_v: (4,) absolute ε_v (``calibrate_float64``).
      contact_f_min: F_min [N] the contact input was estimated with.
      provenance: record of data, seeds, metrics and versions.

    Raises:
      InputError: a value the runtime would not accept (e.g. ε_v not finite
        because a leg never touched the ground in the training data).
    """
    obj = {
        "schema_version": runtime.SCHEMA_VERSION,
        "margin_m": float(tunable.margin_m),
        "eps_v": [float(e) for e in eps_v],
        "eps_v_percentile": float(tunable.eps_v_percentile),
        "eps_p": float(tunable.eps_p),
        "lowpass_cutoff_hz": float(tunable.lowpass_cutoff_hz),
        "contact_f_min": float(contact_f_min),
        "provenance": provenance,
    }
    return runtime.validate_config(obj, "tuned config")
