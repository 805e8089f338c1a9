import jax
import numpy as np
import pytest

from jaxslip.detect import metrics

DT = 0.001


def _mask(n, *runs):
    m = np.zeros(n, bool)
    for a, b in runs:
        m[a:b] = True
    return m


def test_slip_events_merges_short_gaps_and_drops_short_runs():
    labels = _mask(40, (2, 10), (12, 20), (25, 27), (30, 35))
    # gap 10..11 (2 ms) < 3 ms merged; gap 20..24 (5 ms) kept; run 25..26 (2 ms) < 4 ms dropped
    got = metrics.slip_events(labels, DT, merge_gap_s=0.003, min_duration_s=0.004)
    np.testing.assert_array_equal(got, _mask(40, (2, 20), (30, 35)))


def test_slip_events_boundaries_are_exclusive():
    labels = _mask(20, (0, 3), (6, 9))  # gap of exactly 3 ms
    np.testing.assert_array_equal(metrics.slip_events(labels, DT, 0.003, 0.0), labels)
    np.testing.assert_array_equal(metrics.slip_events(labels, DT, 0.0031, 0.0), _mask(20, (0, 9)))
    np.testing.assert_array_equal(metrics.slip_events(labels, DT, 0.0, 0.003), labels)
    assert not metrics.slip_events(labels, DT, 0.0, 0.0031).any()


@pytest.fixture(scope="module")
def metrics_jit():
    return jax.jit(metrics.detection_metrics, static_argnums=(3, 4, 5))


def test_metrics_hand_computed(metrics_jit):
    """SPEC §9 over all samples: a flag in true swing is a false positive and an alarm."""
    n = 100
    stance = np.ones((n, 4), bool)
    stance[80:, :] = False
    label = np.zeros((n, 4), bool)
    pred = np.zeros((n, 4), bool)
    label[10:30, 0] = True  # one event on LF: 20 samples
    pred[13:35, 0] = True  # rises 3 ms late, flags 17 of its 20 samples, 5 extra
    pred[50:52, 0] = True  # a false alarm in stance
    label[40:60, 1] = True  # RF event never detected
    pred[85:90, 2] = True  # flag in swing: 5 false positives and a swing alarm
    label[70:73, 3] = True  # a 3 ms slip on RH, shorter than an event (5 ms) ...
    pred[71:73, 3] = True  # ... flagged: a short-slip detection, neither alarm nor event
    per_leg, pooled = metrics_jit(pred, label, stance, DT, 0.003, 0.005)
    np.testing.assert_array_equal(per_leg.tp, [17, 0, 0, 2])
    np.testing.assert_array_equal(per_leg.fp, [7, 0, 5, 0])
    np.testing.assert_array_equal(per_leg.fn, [3, 20, 0, 1])
    np.testing.assert_allclose(per_leg.precision[0], 17 / 24, rtol=1e-6)
    np.testing.assert_allclose(per_leg.recall[:2], [17 / 20, 0.0], rtol=1e-6)
    np.testing.assert_allclose(per_leg.f1[0], 2 * 17 / (2 * 17 + 7 + 3), rtol=1e-6)
    assert np.isnan(per_leg.precision[1]) and np.isnan(per_leg.event_recall[2])
    np.testing.assert_allclose(per_leg.precision[2], 0.0)  # all its flags are in swing
    np.testing.assert_array_equal(per_leg.n_events, [1, 1, 0, 0])
    np.testing.assert_allclose(per_leg.event_recall[:2], [1.0, 0.0])
    np.testing.assert_allclose(per_leg.latency_median_s[0], 0.003, rtol=1e-5)
    np.testing.assert_allclose(per_leg.flagged_fraction[:2], [17 / 20, 0.0], rtol=1e-6)
    minute = n * DT / 60  # every sample of the leg counts
    np.testing.assert_allclose(per_leg.false_alarms_per_min, [1 / minute, 0, 1 / minute, 0],
                               rtol=1e-5)  # fmt: skip
    np.testing.assert_allclose(per_leg.false_alarms_stance_per_min, [1 / minute, 0, 0, 0],
                               rtol=1e-5)  # fmt: skip
    np.testing.assert_allclose(per_leg.false_alarms_swing_per_min, [0, 0, 1 / minute, 0],
                               rtol=1e-5)  # fmt: skip
    np.testing.assert_array_equal(per_leg.short_slip_detections, [0, 0, 0, 1])
    np.testing.assert_allclose(np.asarray(per_leg.swing_flag_fraction)[[0, 2, 3]], [0, 1, 0])
    np.testing.assert_array_equal(pooled.tp, 19)
    np.testing.assert_array_equal(pooled.fp, 12)
    np.testing.assert_allclose(pooled.event_recall, 0.5)
    np.testing.assert_allclose(pooled.recall, 19 / 43, rtol=1e-6)
    np.testing.assert_allclose(pooled.latency_p95_s, 0.003, rtol=1e-5)
    np.testing.assert_allclose(pooled.false_alarms_per_min, 2 / (4 * minute), rtol=1e-5)
    np.testing.assert_allclose(pooled.swing_flag_fraction, 5 / 31, rtol=1e-6)
    # samples marked not valid (padding, burn-in) count nowhere
    valid = np.ones((n, 4), bool)
    valid[80:] = False
    per_leg, _ = metrics_jit(pred, label, stance, DT, 0.003, 0.005, valid=valid)
    np.testing.assert_array_equal(per_leg.fp, [7, 0, 0, 0])
    np.testing.assert_allclose(per_leg.false_alarms_per_min[0], 1 / (80 * DT / 60), rtol=1e-5)


def test_contact_agreement_in_stance_and_swing():
    truth = np.zeros((10, 4), bool)
    truth[:6] = True
    est = truth.copy()
    est[0, 0] = False  # one stance sample missed on LF
    est[7:, 1] = True  # three swing samples called contact on RF
    agree = metrics.contact_agreement(est, truth)
    stance, swing = agree["per_leg"]
    np.testing.assert_allclose(stance, [5 / 6, 1, 1, 1])
    np.testing.assert_allclose(swing, [1, 1 / 4, 1, 1])
    np.testing.assert_allclose(agree["pooled"], [23 / 24, 13 / 16])


def _one_event(*flag_runs, n=120):
    """LF with one event at samples [50, 70), all legs in stance; flags on LF."""
    stance = np.ones((n, 4), bool)
    label = np.zeros((n, 4), bool)
    label[50:70, 0] = True
    pred = np.zeros((n, 4), bool)
    for a, b in flag_runs:
        pred[a:b, 0] = True
    return pred, label, stance


def test_rise_15ms_before_staying_up_is_an_early_detection(metrics_jit):
    pred, label, stance = _one_event((35, 60))  # rises 15 ms ahead, up into the event
    per_leg, pooled = metrics_jit(pred, label, stance, DT, 0.003, 0.005)
    assert per_leg.event_recall[0] == 1.0
    np.testing.assert_allclose(per_leg.latency_median_s[0], -0.015, rtol=1e-5)
    np.testing.assert_allclose(pooled.latency_p95_s, -0.015, rtol=1e-5)
    assert per_leg.false_alarms_per_min[0] == 0.0
    np.testing.assert_allclose(per_leg.flagged_fraction[0], 10 / 20)
    # the samples before the event are still sample-level false positives
    np.testing.assert_array_equal(per_leg.fp, [15, 0, 0, 0])
    d = metrics.event_detection(pred[:, 0], label[:, 0], DT, 0.003, 0.005)
    np.testing.assert_array_equal(np.nonzero(d.early_rise)[0], [35])
    assert bool(d.early[50]) and bool(d.detected[50]) and not d.outside_rise.any()


def test_rise_exactly_20ms_before_counts_21ms_does_not(metrics_jit):
    for start, detected in ((30, 1.0), (29, 0.0)):
        pred, label, stance = _one_event((start, 60))
        per_leg, _ = metrics_jit(pred, label, stance, DT, 0.003, 0.005)
        assert per_leg.event_recall[0] == detected, start
        assert (per_leg.false_alarms_per_min[0] > 0) == (not detected), start


def test_rise_25ms_before_is_a_false_alarm_and_a_miss(metrics_jit):
    pred, label, stance = _one_event((25, 60))  # 25 ms ahead, up into the event
    per_leg, _ = metrics_jit(pred, label, stance, DT, 0.003, 0.005)
    assert per_leg.event_recall[0] == 0.0 and np.isnan(per_leg.latency_median_s[0])
    minute = 120 * DT / 60  # all samples
    np.testing.assert_allclose(per_leg.false_alarms_per_min[0], 1 / minute, rtol=1e-5)
    np.testing.assert_allclose(per_leg.flagged_fraction[0], 10 / 20)
    # with a rise inside as well, the event is detected by that one; the early rise stays false
    pred, label, stance = _one_event((25, 55), (60, 65))
    per_leg, _ = metrics_jit(pred, label, stance, DT, 0.003, 0.005)
    assert per_leg.event_recall[0] == 1.0
    np.testing.assert_allclose(per_leg.latency_median_s[0], 0.010, rtol=1e-5)
    np.testing.assert_allclose(per_leg.false_alarms_per_min[0], 1 / minute, rtol=1e-5)


def test_rise_10ms_before_that_drops_before_the_event_is_a_false_alarm(metrics_jit):
    pred, label, stance = _one_event((40, 48))  # up 10 ms ahead, down 2 ms before the start
    per_leg, _ = metrics_jit(pred, label, stance, DT, 0.003, 0.005)
    assert per_leg.event_recall[0] == 0.0
    minute = 120 * DT / 60  # all samples
    np.testing.assert_allclose(per_leg.false_alarms_per_min[0], 1 / minute, rtol=1e-5)
    # ... and a re-rise inside the event detects it, the early one still a false alarm
    pred, label, stance = _one_event((40, 48), (52, 60))
    per_leg, _ = metrics_jit(pred, label, stance, DT, 0.003, 0.005)
    assert per_leg.event_recall[0] == 1.0
    np.testing.assert_allclose(per_leg.latency_median_s[0], 0.002, rtol=1e-5)
    np.testing.assert_allclose(per_leg.false_alarms_per_min[0], 1 / minute, rtol=1e-5)


def test_early_rise_in_swing_detects_without_a_false_alarm(metrics_jit):
    pred, label, stance = _one_event((38, 60))
    stance[:45, 0] = False  # the foot touches down 5 ms before the event, after the rise
    per_leg, _ = metrics_jit(pred, label, stance, DT, 0.003, 0.005)
    assert per_leg.event_recall[0] == 1.0 and per_leg.false_alarms_per_min[0] == 0.0
    np.testing.assert_allclose(per_leg.latency_median_s[0], -0.012, rtol=1e-5)


def test_early_window_is_a_parameter(metrics_jit):
    pred, label, stance = _one_event((35, 60))
    jit = jax.jit(metrics.detection_metrics, static_argnums=(3, 4, 5, 6))
    per_leg, _ = jit(pred, label, stance, DT, 0.003, 0.005, 0.0)  # the old rule
    assert per_leg.event_recall[0] == 0.0 and per_leg.false_alarms_per_min[0] > 0


def test_metrics_pool_over_rollouts(metrics_jit, rng):
    pred, label = rng.random((2, 3, 200, 4)) > 0.7
    stance = rng.random((3, 200, 4)) > 0.2
    per_leg, pooled = metrics_jit(pred, label, stance, DT, 0.003, 0.005)
    singles = [metrics_jit(pred[i], label[i], stance[i], DT, 0.003, 0.005)[0] for i in range(3)]
    np.testing.assert_array_equal(per_leg.tp, sum(s.tp for s in singles))
    np.testing.assert_array_equal(per_leg.n_events, sum(s.n_events for s in singles))
    np.testing.assert_array_equal(pooled.fp, np.sum(per_leg.fp))
    tp = np.sum(pred & label, axis=(0, 1))  # all samples (SPEC §9)
    np.testing.assert_array_equal(per_leg.tp, tp)
