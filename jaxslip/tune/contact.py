"""Tuning the dynamic contact estimate against the simulator's contact (SPEC §3, issue 29).

The contact estimate (``jaxslip.model.contact.dynamic_contact``) has its own
parameters — touch-down and lift-off forces, the swing height, the residuals'
cut-off, the torque bias's time constant and learning force — and a robot sees
its errors twice: a leg called "in contact" in swing can be flagged, one
called "in swing" in stance cannot. They are tuned like a detector's, with
optax on the soft form, against ``contact_true``:

* loss: 1 − balanced soft agreement, 1 − ½ (Σ_stance c / n_stance +
  Σ_swing (1 − c) / n_swing) over all samples of a minibatch of training
  rollouts, c the soft contact at relative temperature T (each comparison
  a > b → σ((a − b) / (T s)), ``dynamic_contact``);
* unconstrained reals: log f_on, logit(f_off / f_on), log height_max,
  log cut-off, log τ_b, logit(f_learn / f_on) (``to_reals`` / ``from_reals``);
  ``planned_gain`` is not tuned (robot-only logs have no plan);
* T from ``temperature_start`` down to ``temperature_end`` geometrically;
  every ``eval_every`` steps the *hard* estimate on the validation rollouts,
  scored by its worst balanced agreement over gaits (``score``); the best
  check is kept, the start (the robot's defaults) is check 0, so a result
  never scores below the start on validation.

Rollouts are run whole (the estimate's state — hysteresis, the learnt bias,
the stance heights — starts at rest at sample 0); the gradient is taken
through the whole scan (a 6 s rollout at 1 kHz: 6000 steps).
"""

import dataclasses
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxslip.detect import metrics
from jaxslip.model import contact

#: Arrays a contact tuning reads from a dataset.
KEYS = ("q", "qd", "tau", "gravity_b", "contact_true")


@dataclasses.dataclass(frozen=True)
class ContactTunerConfig:
    """Settings of ``tune_contact``.

    Attributes:
      steps: maximum optimisation steps.
      learning_rate: Adam step size on the unconstrained reals.
      temperature_start, temperature_end: the relative temperature's schedule.
      batch_rollouts: training rollouts per step.
      eval_every: steps between validation checks of the hard estimate.
      seed: seed of the minibatch draws.
    """

    steps: int = 40
    learning_rate: float = 0.05
    temperature_start: float = 0.1
    temperature_end: float = 0.01
    batch_rollouts: int = 4
    eval_every: int = 10
    seed: int = 0


def to_reals(p: contact.ContactParams) -> jax.Array:
    """(6,) unconstrained reals of the tuned fields (module docstring)."""
    logit = lambda x: jnp.log(x) - jnp.log1p(-x)  # noqa: E731
    return jnp.stack([
        jnp.log(p.f_on_n), logit(p.f_off_n / p.f_on_n), jnp.log(p.height_max_m),
        jnp.log(p.cutoff_hz), jnp.log(p.bias_time_s), logit(p.f_learn_n / p.f_on_n),
    ])  # fmt: skip


def from_reals(u: jax.Array, base: contact.ContactParams) -> contact.ContactParams:
    """The ``ContactParams`` of ``to_reals`` values (``planned_gain`` from ``base``)."""
    f_on = jnp.exp(u[0])
    return contact.ContactParams(
        f_on_n=f_on,
        f_off_n=f_on * jax.nn.sigmoid(u[1]),
        height_max_m=jnp.exp(u[2]),
        cutoff_hz=jnp.exp(u[3]),
        bias_time_s=jnp.exp(u[4]),
        f_learn_n=f_on * jax.nn.sigmoid(u[5]),
        planned_gain=jnp.asarray(base.planned_gain, u.dtype),
    )


def balanced_agreement(c: jax.Array, truth: jax.Array) -> jax.Array:
    """½ (share of true-stance samples in contact + share of true-swing samples in swing)."""
    truth = jnp.asarray(truth, c.dtype)
    stance = jnp.sum(c * truth) / jnp.maximum(jnp.sum(truth), 1.0)
    swing = jnp.sum((1.0 - c) * (1.0 - truth)) / jnp.maximum(jnp.sum(1.0 - truth), 1.0)
    return 0.5 * (stance + swing)


def _run(robot, params, arrays, t, temperature=None):
    """(N, T, 4) contact of every rollout of ``arrays`` (``dynamic_contact``)."""

    def one(q, qd, tau, g):
        log = {"t": t, "q": q, "qd": qd, "tau": tau, "gravity_b": g}
        return contact.dynamic_contact(robot, params, log, temperature)[0]

    return jax.vmap(one)(*(arrays[k] for k in ("q", "qd", "tau", "gravity_b")))


_hard = jax.jit(_run, static_argnums=0)


def score(robot, params, arrays, t, gaits) -> tuple[float, dict]:
    """Worst balanced agreement over gaits of the hard estimate; per gait (stance, swing)."""
    est = np.asarray(_hard(robot, tuple(params), arrays, t))
    truth = np.asarray(arrays["contact_true"], bool)
    per_gait = {}
    for g in sorted(set(gaits.tolist())):
        sel = gaits == g
        pooled = metrics.contact_agreement(est[sel], truth[sel])["pooled"]
        per_gait[g] = tuple(float(x) for x in pooled)
    return min(0.5 * (a + b) for a, b in per_gait.values()), per_gait


def tune_contact(
    robot,
    train: dict,
    val: dict,
    t: np.ndarray,
    val_gaits: np.ndarray,
    init: contact.ContactParams | None = None,
    config: ContactTunerConfig | None = None,
    on_check: Callable[[dict], None] | None = None,
) -> tuple[contact.ContactParams, dict]:
    """Tunes the dynamic contact estimate's parameters on rollouts (module docstring).

    Args:
      robot: the robot (its chain and joint terms).
      train: dict of (N, T, ...) ``KEYS`` arrays of the training rollouts.
      val: the same of the validation rollouts.
      t: (T,) time stamps [s].
      val_gaits: (M,) gait names of the validation rollouts (the score is per gait).
      init: starting parameters (default: ``contact.default_contact_params(robot)``).
      config: ``ContactTunerConfig``.
      on_check: called with each validation check's record.

    Returns:
      (the best check's ``ContactParams`` as floats, a JSON-able record: checks,
      the start's and the result's per-gait agreement on validation, seconds).
    """
    config = config or ContactTunerConfig()
    init = contact.default_contact_params(robot) if init is None else init
    t0 = time.perf_counter()
    dtype = jnp.float32
    tr = {k: jnp.asarray(v, bool if k == "contact_true" else dtype) for k, v in train.items()}
    t_j = jnp.asarray(t, dtype)
    base = contact.ContactParams(*(jnp.asarray(x, dtype) for x in init))
    u = to_reals(base)
    opt = optax.adam(config.learning_rate)
    state = opt.init(u)
    n = tr["q"].shape[0]
    b = min(config.batch_rollouts, n)

    @jax.jit
    def step(u, state, index, temperature, tr, t_j):  # the data as arguments, not constants
        def loss(u):
            batch = {k: v[index] for k, v in tr.items()}
            c = _run(robot, from_reals(u, base), batch, t_j, temperature)
            return 1.0 - balanced_agreement(c, batch["contact_true"])

        value, grad = jax.value_and_grad(loss)(u)
        updates, state = opt.update(grad, state, u)
        return optax.apply_updates(u, updates), state, value

    def as_floats(u):
        return contact.ContactParams(*(float(x) for x in from_reals(u, base)))

    val_j = {k: jnp.asarray(v, bool if k == "contact_true" else dtype) for k, v in val.items()}
    best_score, start_gaits = score(robot, init, val_j, t_j, val_gaits)
    best, best_u, checks = init, u, [{"step": 0, "score": best_score, "per_gait": start_gaits}]
    rng = np.random.default_rng(config.seed)
    ratio = config.temperature_end / config.temperature_start
    for k in range(config.steps):
        temp = config.temperature_start * ratio ** (k / max(config.steps - 1, 1))
        index = jnp.asarray(rng.choice(n, b, replace=False))
        u, state, value = step(u, state, index, jnp.asarray(temp, dtype), tr, t_j)
        if (k + 1) % config.eval_every == 0 or k + 1 == config.steps:
            params = as_floats(u)
            s, per_gait = score(robot, params, val_j, t_j, val_gaits)
            rec = {"step": k + 1, "loss": float(value), "temperature": temp, "score": s,
                   "per_gait": per_gait}  # fmt: skip
            checks.append(rec)
            if on_check:
                on_check(rec)
            if s > best_score:
                best, best_u, best_score = params, u, s
    del best_u
    record = {
        "loss": "1 - balanced soft agreement with contact_true (stance and swing shares)",
        "score": "worst-gait balanced agreement of the hard estimate on validation",
        "start": {"params": init._asdict(), "per_gait": start_gaits},
        "result": {
            "params": {k: float(v) for k, v in best._asdict().items()},
            "score": best_score,
        },  # fmt: skip
        "unchanged": best is init,
        "checks": checks,
        "seconds": time.perf_counter() - t0,
    }
    return best, record


__all__ = ["ContactTunerConfig", "KEYS", "balanced_agreement", "from_reals", "score",
           "to_reals", "tune_contact"]  # fmt: skip
