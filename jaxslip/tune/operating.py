"""The event-level operating point, chosen after gradient tuning (issue 21; SPEC §9).

Gradient tuning optimises a sample-level loss (soft F1, ``jaxslip.tune.loss``),
but a robot reacts to each flag: what it feels is false alarms and missed
events. ``choose`` therefore sets the fields of the detector's
``operating_grid`` (the estimator's θ_on, debounce D and flag gate φ; SPEC
§11) on the validation rollouts by the event-level metrics of SPEC §9, per
gait (the targets hold in each gait):

1. targets: at most FA* = 1 false alarm per leg-minute of walking (SPEC §9:
   stance and swing alarms, every sample) and event recall R* = 0.95
   (``TARGETS``);
2. *feasible* points have FA_g ≤ FA* in every gait g of the validation set,
   and a sample F1_g that has not collapsed: F1_g ≥ 0.9 F1_g of the as-tuned
   parameters (``F1_KEEP``; on a user's robot an F1 0.396 point was once
   called feasible).
   Among them the point of highest worst-gait event recall min_g R_g wins
   (maximise event recall subject to the false-alarm target);
3. without a feasible point, the best trade-off: the least shortfall

       Σ_g  max(0, R* − R_g) / (1 − R*)  +  max(0, FA_g − FA*) / FA*,

   five points of event recall weighing as much as one false alarm per
   leg-minute over the target;
4. ties (exact, on the validation counts): the higher mean R_g, then the
   higher mean sample F1_g, then the fewer mean FA_g, then the earlier point:
   the as-tuned parameters first, then grid order.

A gait without events does not bound the recall, one without stance outside
events the false alarms. The candidates are the as-tuned parameters and the
Cartesian grid of the ``operating_grid`` values; a per-leg field's values are
its legs' mean, the tuned legs' ratios kept. The grid's fields act in the
detector's ``flags`` only, so the signals are computed once, in float64 (the
runtime's precision). What is chosen on the validation rollouts is not a
held-out result; the record says so.
"""

import itertools
import math
import time
from collections.abc import Mapping
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxslip.detect import core, metrics
from jaxslip.errors import InputError
from jaxslip.tune import dataset, evaluate
from jaxslip.tune import loss as loss_mod
from jaxslip.tune.dataset import Batch
from jaxslip.tune.tuner import to_float64

#: SPEC §9 targets of issue 21, per gait.
TARGETS = {"false_alarms_per_min": 1.0, "event_recall": 0.95}
#: A feasible point keeps at least this share of the as-tuned point's sample F1, per gait.
F1_KEEP = 0.9
#: ``jaxslip tune --operating-point``: as gradient tuning left it, or ``choose``.
OPERATING_POINTS = ("tuned", "events")
BLOCK = 8  # grid points per vmapped block


class OperatingPoint(NamedTuple):
    """The chosen parameters and what the choice saw.

    Attributes:
      params: the detector's parameters at the chosen point (float64 numpy).
      record: JSON-able account (criterion, grid, chosen values, validation
        metrics per gait of the chosen and the as-tuned point), for the config's
        provenance.
    """

    params: Any
    record: dict


def grid_fields(det: core.Detector, grid: Mapping | None = None) -> dict[str, tuple[float, ...]]:
    """The fields and values the search ranges over (default: ``det.operating_grid``).

    Raises:
      InputError: the detector has no operating-point fields, or a field is
        unknown, calibrated or given no values.
    """
    grid = dict(det.operating_grid) if grid is None else dict(grid)
    if not grid:
        raise InputError("tune", "operating_point", f"detector {det.name!r} has no "
                         "operating-point fields (Detector.operating_grid)")  # fmt: skip
    for name, values in grid.items():
        try:
            p = core.field(det, name)
        except KeyError:
            raise InputError("tune", "operating_point", f"detector {det.name!r} has no "
                             f"parameter {name!r}") from None  # fmt: skip
        if p.calibrated or not values:
            raise InputError("tune", name, "must be an uncalibrated field with values")
    return {k: tuple(float(v) for v in vals) for k, vals in grid.items()}


def params_at(det: core.Detector, params, values: Mapping[str, float]):
    """``params`` with ``values`` set; a per-leg field is scaled to the given legs' mean.

    Float64 numpy leaves, as a config holds them.
    """
    out = {}
    for name, v in values.items():
        x = np.asarray(getattr(params, name), np.float64)
        if core.field(det, name).per_leg:
            mean = float(np.mean(x))
            x = x * (v / mean) if mean > 0 else np.full(x.shape, v)
        else:
            x = np.float64(v)
        out[name] = x
    p = params._replace(**out)
    return jax.tree.map(lambda a: np.asarray(a, np.float64), p)


def _value(det: core.Detector, params, name: str) -> float:
    x = np.asarray(getattr(params, name), np.float64)
    return float(np.mean(x)) if core.field(det, name).per_leg else float(x)


def _nan_to(x, fill):
    x = np.asarray(x, np.float64)
    return np.where(np.isfinite(x), x, fill)


def rank(recall: np.ndarray, false_alarms: np.ndarray, f1: np.ndarray) -> tuple[int, str, int]:
    """The criterion of the module docstring on (P, G) metrics (P points, G gaits).

    Point 0 is the as-tuned one (the F1 reference of ``F1_KEEP``). NaN recall (a
    gait without events) does not bound it; NaN false alarms (no
    stance outside events) count as 0; NaN F1 as 0.

    Returns:
      (index of the chosen point, ``"feasible"`` or ``"trade-off"``, number of
      feasible points).
    """
    fa_t, r_t = TARGETS["false_alarms_per_min"], TARGETS["event_recall"]
    recall = np.asarray(recall, np.float64)
    r_min = np.min(_nan_to(recall, np.inf), axis=1)
    r_min = np.where(np.isfinite(r_min), r_min, 1.0)  # no gait has events
    finite = np.isfinite(recall)
    count = finite.sum(axis=1)
    r_mean = np.where(count > 0, np.where(finite, recall, 0.0).sum(axis=1) / np.maximum(count, 1),
                      1.0)  # fmt: skip
    fa = _nan_to(false_alarms, 0.0)
    f1_mean = np.mean(_nan_to(f1, 0.0), axis=1)
    fa_mean = np.mean(fa, axis=1)
    f1 = np.asarray(f1, np.float64)
    with np.errstate(invalid="ignore"):  # NaN F1 (a gait without positives) bounds nothing
        collapsed = f1 < F1_KEEP * f1[:1]
    feasible = np.all(fa <= fa_t, axis=1) & ~np.any(collapsed, axis=1)
    order = np.arange(recall.shape[0])
    if feasible.any():
        primary, rule = -r_min, "feasible"
    else:
        short = _nan_to(np.maximum(0.0, r_t - recall), 0.0) / (1.0 - r_t)
        primary = np.sum(short + np.maximum(0.0, fa - fa_t) / fa_t, axis=1)
        rule = "trade-off"
    keys = [order, fa_mean, -f1_mean, -r_mean, primary]  # np.lexsort: the last key first
    if feasible.any():
        keys.append(~feasible)  # feasible points before all others
    best = int(np.lexsort(keys)[0])
    return best, rule, int(feasible.sum())


@jax.jit(static_argnames=("det", "dt"))
def _block_metrics(det: core.Detector, sig, params, label, stance, valid, masks, dt):
    """SPEC §9 metrics (B points × G gait groups) of stacked parameters on fixed signals."""

    def one(p):
        flags = core.batch_flags(det, sig, p)

        def group(mask):
            keep = mask[:, None, None]
            _, pooled = metrics.detection_metrics(flags, label, stance, dt, valid=keep & valid)
            return pooled

        return lax.map(group, masks)

    return jax.vmap(one)(params)


def choose(
    det: core.Detector,
    params,
    val: Batch,
    gaits: np.ndarray | None = None,
    grid: Mapping | None = None,
    block: int = BLOCK,
) -> OperatingPoint:
    """The event-level operating point of ``params`` on the validation rollouts ``val``.

    Args:
      det: the detector (its ``operating_grid`` unless ``grid`` is given).
      params: the tuned (and calibrated) parameters; the fields not in the
        grid stay as they are.
      val: the validation rollouts.
      gaits: (N,) gait of each rollout (``dataset.rollout_factors``), or None
        (one group: all rollouts).
      grid: values per field (default ``det.operating_grid``; per-leg fields:
        the legs' mean).
      block: grid points per vmapped block.

    Returns:
      ``OperatingPoint`` (module docstring: the criterion).

    Raises:
      InputError: no operating-point fields, an unknown field, or ``gaits``
        of the wrong length.
    """
    t0 = time.perf_counter()
    fields = grid_fields(det, grid)
    names = tuple(fields)
    n = val.label.shape[0]
    gaits = np.full(n, "all") if gaits is None else np.asarray(gaits).astype(str)
    if gaits.shape != (n,):
        raise InputError("tune", "gaits", f"must hold one gait per rollout ({n}): {gaits.shape}")
    groups = sorted(set(gaits.tolist()))
    masks = np.stack([gaits == g for g in groups])
    as_tuned = {k: _value(det, params, k) for k in names}
    points = [as_tuned] + [dict(zip(names, v, strict=True))
                           for v in itertools.product(*fields.values())]  # fmt: skip
    dt = evaluate.sample_interval(val.t, "validation rollouts")
    with jax.enable_x64(True):
        b64 = to_float64(val)
        base = core.astype(params, jnp.float64)
        sig = jax.jit(loss_mod.signals, static_argnums=0)(det, b64, base)
        label, stance = jnp.asarray(b64.label), jnp.asarray(b64.stance)
        valid = jnp.asarray(dataset.counted(b64))
        parts = []
        for start in range(0, len(points), block):
            chunk = [params_at(det, base, p) for p in points[start : start + block]]
            chunk += [chunk[-1]] * (block - len(chunk))  # one compiled shape
            stacked = jax.tree.map(lambda *x: jnp.stack(x), *chunk)
            m = _block_metrics(det, sig, stacked, label, stance, valid, jnp.asarray(masks), dt)
            parts.append(jax.tree.map(np.asarray, m))
    m = jax.tree.map(lambda *x: np.concatenate(x)[: len(points)], *parts)
    best, rule, n_feasible = rank(m.event_recall, m.false_alarms_per_min, m.f1)

    def per_group(i):
        out = {}
        for j, g in enumerate(groups):
            at = metrics.Metrics(*(np.asarray(x)[i, j] for x in m))
            out[g] = evaluate.metrics_dict(at) | {"n_rollouts": int(masks[j].sum())}
        return out

    chosen = params_at(det, params, points[best])
    record = {
        "criterion": "events",
        "targets": dict(TARGETS),
        "rule": rule,
        "rule_text": _RULES[rule],
        "grid": {k: list(v) for k, v in fields.items()},
        "n_points": len(points),
        "n_feasible": n_feasible,
        "chosen": {k: core.as_floats(det, chosen)[k] for k in names} | {"point": best},
        "chosen_values": points[best],
        "as_tuned_values": as_tuned,
        "validation": per_group(best),
        "validation_as_tuned": per_group(0),
        "seconds": time.perf_counter() - t0,
        "note": "chosen on the validation rollouts (point 0: as tuned): not held-out numbers",
    }
    return OperatingPoint(chosen, record)


_FA, _R = TARGETS["false_alarms_per_min"], TARGETS["event_recall"]
_RULES = {
    "feasible": f"highest worst-gait event recall among the points with <= {_FA:g} false alarm "
    f"per leg-minute and F1 >= {F1_KEEP:g} x as tuned in every gait",
    "trade-off": f"no point has <= {_FA:g} false alarm per leg-minute and F1 >= {F1_KEEP:g} x "
    "as tuned in every gait: least "
    f"shortfall sum_g max(0, {_R:g} - recall_g) / {1 - _R:.2g} + max(0, FA_g - {_FA:g}) / {_FA:g}",
}


def summary(record: dict) -> str:
    """One line of a ``choose`` record: the chosen values and the validation numbers."""
    values = ", ".join(f"{k} {v:.4g}" for k, v in record["chosen_values"].items())
    gaits = "; ".join(
        f"{g}: event recall {_fmt(m['event_recall'])}, false alarms/leg-min "
        f"{_fmt(m['false_alarms_per_min'])}, F1 {_fmt(m['f1'])}"
        for g, m in record["validation"].items()
    )  # fmt: skip
    head = f"operating point ({record['rule']}, {record['n_points']} points)"
    return f"{head}: {values}; validation {gaits}"


def _fmt(x) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3f}"
