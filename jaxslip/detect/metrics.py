"""Detection metrics (SPEC §9) and slip-event extraction (SPEC §8), jit-able.

A robot sees every flag, in stance and in swing, so every metric is taken over
**all samples** of a leg (those marked ``valid``: padding and a tuning window's
burn-in are not); the simulator's true contact only splits the report.
Definitions, per leg and pooled over legs (and over any leading rollout axes):

* sample level: precision TP/(TP+FP), recall TP/(TP+FN), F1 (NaN where a
  denominator is 0), against the per-step labels; a flag in true swing is a
  false positive (a label is only ever in true stance);
* events: maximal runs of the label after gap merging and minimum-duration
  filtering (``slip_events``);
* event recall: fraction of events the flag detects (``event_detection``, the
  one place the rule is written): the flag *rises* (a 0 → 1 edge) at a sample
  of the event, or it rose at most ``early_s`` (20 ms) before the event's
  first sample and stays up into it — an early detection, with negative
  latency (the label is a speed threshold; a detector may see the foot start
  to move first);
* detection latency: event start → the detecting rise [s] (negative for an
  early detection), median and 95th percentile over detected events;
* flagged fraction: flagged samples / samples of each event, averaged over events;
* false alarms per leg-minute of walking: every flag rise outside any event
  that is not an event's early detection (re-rises after an event included: a
  robot reacts to each), in stance or in swing, per minute of valid samples;
  reported split into stance and swing alarms (by the true contact at the
  rise). A rise during a labelled slip shorter than an event's minimum
  duration is a "short-slip detection", counted apart, neither an alarm nor an
  event. (Before 2026-12-23 alarms counted in true stance only, per
  stance-minute outside events: ``false_alarms_per_stance_min``.)

Time is uniformly sampled with interval ``dt`` here (simulated rollouts).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

MERGE_GAP_S = 0.005  # default: gaps shorter than 5 ms inside an event are merged
MIN_DURATION_S = 0.010  # default: events shorter than 10 ms are dropped
EARLY_S = 0.020  # default: a rise at most 20 ms before an event that stays up into it detects it
_STEP_TOL = 1e-6  # tolerance, in steps, when converting durations to step counts


def _shift_right(x: jax.Array, fill) -> jax.Array:
    return jnp.concatenate([jnp.full((1,), fill, x.dtype), x[:-1]])


def _shift_left(x: jax.Array, fill) -> jax.Array:
    return jnp.concatenate([x[1:], jnp.full((1,), fill, x.dtype)])


def _runs(mask: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Per sample of a (T,) bool mask: run start index, run end index, is-start."""
    idx = jnp.arange(mask.shape[0])
    n = mask.shape[0]
    is_start = mask & ~_shift_right(mask, False)
    is_end = mask & ~_shift_left(mask, False)
    start = lax.cummax(jnp.where(is_start, idx, -1))
    end = lax.cummin(jnp.where(is_end, idx, n), reverse=True)
    return start, end, is_start


def slip_events(
    labels: jax.Array,
    dt: float,
    merge_gap_s: float = MERGE_GAP_S,
    min_duration_s: float = MIN_DURATION_S,
) -> jax.Array:
    """Slip events of one leg's per-step labels (SPEC §8), as a cleaned mask.

    First every gap (run of False between two True samples) lasting less than
    ``merge_gap_s`` (n_gap dt < merge_gap_s) is filled, then every run lasting
    less than ``min_duration_s`` (n_run dt < min_duration_s) is dropped. The
    events are the maximal True runs of the result.

    Args:
      labels: (T,) bool per-step slip labels.
      dt: sample interval [s].
      merge_gap_s: gaps shorter than this are merged [s].
      min_duration_s: events shorter than this are dropped [s].

    Returns:
      (T,) bool event mask.
    """
    labels = jnp.asarray(labels, bool)
    n = labels.shape[0]
    idx = jnp.arange(n)
    prev_true = lax.cummax(jnp.where(labels, idx, -1))
    next_true = lax.cummin(jnp.where(labels, idx, n), reverse=True)
    gap = next_true - prev_true - 1
    fill = ~labels & (prev_true >= 0) & (next_true < n) & (gap < merge_gap_s / dt - _STEP_TOL)
    merged = labels | fill
    start, end, _ = _runs(merged)
    return merged & (end - start + 1 >= min_duration_s / dt - _STEP_TOL)


class EventDetection(NamedTuple):
    """SPEC §9's detection rule on one leg's (T,) stream, per sample (``event_detection``).

    Attributes:
      events: (T,) bool, the SPEC §8 event mask (``slip_events``).
      event_start: (T,) bool, True at each event's first sample.
      event_end: (T,) int, at event samples the index of the event's last sample.
      rise: (T,) bool, the flag's 0 → 1 edges (a flag up at sample 0 rose there).
      detected: (T,) bool, at event starts: the event is detected.
      latency_s: (T,) at detected event starts the latency [s] (event start →
        the detecting rise; negative for an early detection), NaN elsewhere.
      early: (T,) bool, at event starts: detected by a rise before the event.
      early_rise: (T,) bool, rises outside events that are an event's early
        detection (never false alarms).
      outside_rise: (T,) bool, every other rise outside events: the false
        alarms where the leg is in stance.
    """

    events: jax.Array
    event_start: jax.Array
    event_end: jax.Array
    rise: jax.Array
    detected: jax.Array
    latency_s: jax.Array
    early: jax.Array
    early_rise: jax.Array
    outside_rise: jax.Array


def event_detection(
    pred: jax.Array,
    label: jax.Array,
    dt: float,
    merge_gap_s: float = MERGE_GAP_S,
    min_duration_s: float = MIN_DURATION_S,
    early_s: float = EARLY_S,
) -> EventDetection:
    """Which events a leg's flags detect, with which rise, and which rises are false (SPEC §9).

    An event (``slip_events``) is detected if the flag rises at one of its
    samples (latency: first such rise − event start ≥ 0), or if the flag is up
    at the event's first sample in a run of flags that rose at most
    ``early_s`` before it (n dt ≤ early_s, n the samples between rise and
    start; latency −n dt). Such an early rise is the event's detection, not a
    false alarm; a rise further ahead, or one whose flag drops before the
    event starts, is a rise outside events like any other. When both apply
    the early rise is the detection (the first flag the robot acts on). A flag
    that rose inside an event and stays up through a gap into the next event,
    at most ``early_s`` before it, detects that one too (it never dropped).

    Args:
      pred: (T,) bool flags.
      label: (T,) bool per-step labels.
      dt: sample interval [s].
      merge_gap_s: gaps in the labels shorter than this are merged [s] (``slip_events``).
      min_duration_s: events shorter than this are dropped [s] (``slip_events``).
      early_s: how long before an event a rise that stays up into it may come [s].

    Returns:
      ``EventDetection``.
    """
    pred, label = jnp.asarray(pred, bool), jnp.asarray(label, bool)
    n = pred.shape[0]
    idx = jnp.arange(n)
    events = slip_events(label, dt, merge_gap_s, min_duration_s)
    _, end, is_start = _runs(events)
    p_start, p_end, rise = _runs(pred)  # flag runs (valid where pred)
    early_n = early_s / dt + _STEP_TOL  # rise at most this many samples ahead
    first_rise = lax.cummin(jnp.where(rise & events, idx, n), reverse=True)
    inside = is_start & (first_rise <= end)
    early = is_start & pred & (p_start < idx) & (idx - p_start <= early_n)
    detected = inside | early
    lag = jnp.where(early, p_start - idx, first_rise - idx)
    latency = jnp.where(detected, lag * dt, jnp.nan)
    next_start = lax.cummin(jnp.where(is_start, idx, n), reverse=True)
    early_rise = (rise & ~events & (next_start < n) & (next_start - idx <= early_n)
                  & (p_end >= next_start))  # fmt: skip
    return EventDetection(
        events=events,
        event_start=is_start,
        event_end=end,
        rise=rise,
        detected=detected,
        latency_s=latency,
        early=early,
        early_rise=early_rise,
        outside_rise=rise & ~events & ~early_rise,
    )


class _StreamCounts(NamedTuple):
    tp: jax.Array
    fp: jax.Array
    fn: jax.Array
    fp_swing: jax.Array  # flagged samples in true swing
    n_events: jax.Array
    n_detected: jax.Array
    latency_s: jax.Array  # (T,) at detected event starts, NaN elsewhere
    flagged_fraction: jax.Array  # (T,) at event starts, NaN elsewhere
    alarms_stance: jax.Array
    alarms_swing: jax.Array
    short_slip: jax.Array
    walking_s: jax.Array


def _stream_counts(pred, label, stance, valid, dt, merge_gap_s, min_duration_s,
                   early_s=EARLY_S) -> _StreamCounts:  # fmt: skip
    """Counts and per-event values of one leg's (T,) stream, over its ``valid`` samples."""
    pred, label, stance, valid = (jnp.asarray(x, bool) for x in (pred, label, stance, valid))
    pred = pred & valid
    n = pred.shape[0]
    idx = jnp.arange(n)
    d = event_detection(pred, label, dt, merge_gap_s, min_duration_s, early_s)
    events, end, is_start = d.events, d.event_end, d.event_start
    flagged_cum = jnp.cumsum(pred & events)
    end_c = jnp.clip(end, 0, n - 1)
    flagged = flagged_cum[end_c] - jnp.where(idx > 0, flagged_cum[jnp.maximum(idx - 1, 0)], 0)
    fraction = jnp.where(is_start, flagged / (end_c - idx + 1), jnp.nan)
    short = d.outside_rise & label & valid  # a rise in a slip too short to be an event
    alarm = d.outside_rise & ~short & valid
    return _StreamCounts(
        tp=jnp.sum(pred & label),
        fp=jnp.sum(pred & ~label),
        fn=jnp.sum(valid & ~pred & label),
        fp_swing=jnp.sum(pred & ~stance),
        n_events=jnp.sum(is_start & valid),
        n_detected=jnp.sum(d.detected & valid),
        latency_s=jnp.where(valid, d.latency_s, jnp.nan),
        flagged_fraction=jnp.where(valid, fraction, jnp.nan),
        alarms_stance=jnp.sum(alarm & stance),
        alarms_swing=jnp.sum(alarm & ~stance),
        short_slip=jnp.sum(short),
        walking_s=jnp.sum(valid) * dt,
    )


class Metrics(NamedTuple):
    """Detection metrics (SPEC §9) over all samples; each field is (4,) per leg or () pooled.

    Attributes:
      precision, recall, f1: sample level over all samples (NaN if undefined).
      event_recall: detected events / events (NaN if no event).
      n_events: number of events.
      latency_median_s, latency_p95_s: event start → detecting rise [s], negative for
        early detections (NaN if none detected).
      flagged_fraction: mean over events of the flagged fraction of the event.
      false_alarms_per_min: rises outside events, early detections and short-slip
        detections excepted, in stance or swing, per leg-minute of walking.
      false_alarms_stance_per_min, false_alarms_swing_per_min: its two parts.
      short_slip_detections: rises in labelled slips shorter than an event (count).
      swing_flag_fraction: flagged samples in true swing / flagged samples.
      tp, fp, fn: sample counts.
    """

    precision: jax.Array
    recall: jax.Array
    f1: jax.Array
    event_recall: jax.Array
    n_events: jax.Array
    latency_median_s: jax.Array
    latency_p95_s: jax.Array
    flagged_fraction: jax.Array
    false_alarms_per_min: jax.Array
    false_alarms_stance_per_min: jax.Array
    false_alarms_swing_per_min: jax.Array
    short_slip_detections: jax.Array
    swing_flag_fraction: jax.Array
    tp: jax.Array
    fp: jax.Array
    fn: jax.Array


def _ratio(num, den):
    num, den = jnp.asarray(num, jnp.result_type(float)), jnp.asarray(den, jnp.result_type(float))
    return jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), jnp.nan)


def _summarise(c: _StreamCounts, axes: tuple[int, ...]) -> Metrics:
    """Sums counts over the leading ``axes``; pools per-event values over them and time."""
    tot = lambda x: jnp.sum(x, axis=axes)  # noqa: E731
    tp, fp, fn = tot(c.tp), tot(c.fp), tot(c.fn)
    precision, recall = _ratio(tp, tp + fp), _ratio(tp, tp + fn)
    f1 = _ratio(2 * tp, 2 * tp + fp + fn)
    n_events = tot(c.n_events)
    keep = c.tp.shape[: c.tp.ndim - len(axes)]  # ``axes`` are the leading ones
    lat = c.latency_s.reshape(keep + (-1,))
    frac = c.flagged_fraction.reshape(keep + (-1,))
    minutes = tot(c.walking_s) / 60.0
    stance_fa, swing_fa = tot(c.alarms_stance), tot(c.alarms_swing)
    return Metrics(
        precision=precision,
        recall=recall,
        f1=f1,
        event_recall=_ratio(tot(c.n_detected), n_events),
        n_events=n_events,
        latency_median_s=jnp.nanmedian(lat, axis=-1),
        latency_p95_s=jnp.nanpercentile(lat, 95.0, axis=-1),
        flagged_fraction=jnp.nanmean(frac, axis=-1),
        false_alarms_per_min=_ratio(stance_fa + swing_fa, minutes),
        false_alarms_stance_per_min=_ratio(stance_fa, minutes),
        false_alarms_swing_per_min=_ratio(swing_fa, minutes),
        short_slip_detections=tot(c.short_slip),
        swing_flag_fraction=_ratio(tot(c.fp_swing), tp + fp),
        tp=tp,
        fp=fp,
        fn=fn,
    )


def detection_metrics(
    pred: jax.Array,
    label: jax.Array,
    stance: jax.Array,
    dt: float,
    merge_gap_s: float = MERGE_GAP_S,
    min_duration_s: float = MIN_DURATION_S,
    early_s: float = EARLY_S,
    valid: jax.Array | None = None,
) -> tuple[Metrics, Metrics]:
    """SPEC §9 metrics of slip flags against ground-truth labels, per leg and pooled.

    Args:
      pred: (..., T, 4) bool detector flags (leading axes: rollouts).
      label: (..., T, 4) bool per-step ground-truth slip labels.
      stance: (..., T, 4) bool true contact: splits false alarms into stance
        and swing ones (it hides no sample: every valid sample counts).
      dt: sample interval [s].
      merge_gap_s: gaps in the labels shorter than this are merged [s] (``slip_events``).
      min_duration_s: events shorter than this are dropped [s] (``slip_events``).
      early_s: a rise at most this long before an event that stays up into it
        detects the event (``event_detection``) [s].
      valid: (..., T, 4) bool (broadcast), the samples that count (padding and
        warm-up excluded); None: all.

    Returns:
      (per_leg, pooled): ``Metrics`` with (4,) fields pooled over rollouts, and
      with () fields pooled over rollouts and legs.
    """
    pred, label, stance = (jnp.asarray(x, bool) for x in (pred, label, stance))
    valid = jnp.ones_like(pred) if valid is None else jnp.broadcast_to(valid, pred.shape)
    flat = [x.reshape((-1,) + x.shape[-2:]) for x in (pred, label, stance, valid)]  # (N, T, 4)

    def stream(p, lab, s, v):
        return _stream_counts(p, lab, s, v, dt, merge_gap_s, min_duration_s, early_s)

    # Leg-major results: counts (4, N), per-sample values (4, N, T).
    per_stream = jax.vmap(jax.vmap(stream), in_axes=(2, 2, 2, 2))(*flat)
    per_leg = _summarise(per_stream, axes=(1,))
    pooled = _summarise(per_stream, axes=(0, 1))
    return per_leg, pooled


def contact_agreement(contact: jax.Array, truth: jax.Array, valid: jax.Array | None = None):
    """The contact estimate's agreement with true contact, in stance and in swing (SPEC §9).

    Args:
      contact: (..., T, 4) bool estimated contact (the detector's α).
      truth: (..., T, 4) bool true contact.
      valid: (..., T, 4) bool samples that count (broadcast); None: all.

    Returns:
      (stance, swing): the share of true-stance samples estimated in contact and
      of true-swing samples estimated in swing, each (4,) per leg and () pooled
      as a dict ``{"per_leg": (...), "pooled": (...)}``.
    """
    contact, truth = jnp.asarray(contact, bool), jnp.asarray(truth, bool)
    valid = jnp.ones_like(truth) if valid is None else jnp.broadcast_to(valid, truth.shape)
    axes = tuple(range(truth.ndim - 1))
    hit_st, n_st = contact & truth & valid, truth & valid
    hit_sw, n_sw = ~contact & ~truth & valid, ~truth & valid
    per_leg = (_ratio(jnp.sum(hit_st, axes), jnp.sum(n_st, axes)),
               _ratio(jnp.sum(hit_sw, axes), jnp.sum(n_sw, axes)))  # fmt: skip
    pooled = (_ratio(jnp.sum(hit_st), jnp.sum(n_st)), _ratio(jnp.sum(hit_sw), jnp.sum(n_sw)))
    return {"per_leg": per_leg, "pooled": pooled}
