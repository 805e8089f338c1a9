"""C MuJoCo as referee (issue 31 item 4): the label-statistics rule and the shared closed loop.

The rule (``csim.referee_verdict``) on hand-made statistics; ``csim.label_statistics``
from counts and from time series; and one seed's rollouts through the C closed loop
(``csim.closed_loop``, a converged solve, as ``benchmarks/referee.py``'s referee) and
through MJX, whose statistics the rule compares (at this size they need not pass).
The MJX rollout has ``tests/test_simulate.py``'s shapes (batch 4, 250-step chunks, every
record field): one compile for both files.
"""

import _csim
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxslip import generate, robots
from jaxslip import referee as csim
from jaxslip.model import scenarios, simulate

HYQ = robots.load("hyq")
BATCH, CHUNK = 4, 250  # test_simulate.py's
N_STEPS = 1000  # 1 s
SEED = 1


def _stats(slip=(0.1, 0.2, 0.0, 0.05), events=(2.0, 3.0, 0.0, 1.0), valid=1.0):
    return {
        "rollouts": 100,
        "valid_rollouts": int(100 * valid),
        "valid_fraction": valid,
        "slip_fraction": list(slip),
        "events_per_rollout": list(events),
    }


def test_rule_passes_within_tolerance_and_both_zero_legs():
    ref = {"crawl": _stats(), "trot": _stats()}
    # +9 % / -9 % on every leg, LH 0 on both sides (ratio 1), valid -0.5 pp
    cand = {
        "crawl": _stats((0.109, 0.182, 0.0, 0.0545), (2.18, 2.73, 0.0, 0.91), 0.995),
        "trot": _stats(),
    }
    v = csim.referee_verdict(cand, ref)
    assert v["pass"], v
    crawl = v["gaits"]["crawl"]
    np.testing.assert_allclose(crawl["slip_fraction_ratio"], [1.09, 0.91, 1.0, 1.09])
    np.testing.assert_allclose(crawl["events_ratio"], [1.09, 0.91, 1.0, 0.91])
    assert crawl["valid_fraction_diff_pp"] == pytest.approx(-0.5)
    assert crawl["failures"] == [] and v["tolerance"] == 0.10 and v["valid_pp"] == 1.0
    # a ratio of exactly 1 ± tol passes
    assert csim.referee_verdict({"trot": _stats(events=(2.2, 2.7, 0.0, 1.1))}, {"trot": _stats()})[
        "pass"
    ]


def test_rule_fails_by_ratio_where_only_the_reference_is_zero_and_by_valid_pp():
    ref = {"crawl": _stats(), "trot": _stats()}
    by_ratio = csim.referee_verdict(
        {"crawl": _stats(slip=(0.115, 0.2, 0.0, 0.05)), "trot": _stats()}, ref
    )
    assert not by_ratio["pass"] and by_ratio["gaits"]["trot"]["pass"]
    assert by_ratio["gaits"]["crawl"]["failures"] == ["slip fraction LF: ratio 1.150"]
    # LH: the reference has no slip, the candidate some: an infinite ratio (None in JSON)
    inf = csim.referee_verdict(
        {"crawl": _stats(events=(2.0, 3.0, 0.5, 1.0)), "trot": _stats()}, ref
    )
    assert not inf["pass"] and inf["gaits"]["crawl"]["events_ratio"][2] is None
    assert inf["gaits"]["crawl"]["failures"] == ["events per rollout LH: ratio inf"]
    by_valid = csim.referee_verdict({"crawl": _stats(), "trot": _stats(valid=0.985)}, ref)
    assert not by_valid["pass"]
    assert by_valid["gaits"]["trot"]["failures"] == ["valid fraction: -1.50 pp"]
    np.testing.assert_allclose(by_valid["gaits"]["trot"]["slip_fraction_ratio"], 1.0)
    # a gait the candidate lacks fails
    missing = csim.referee_verdict({"crawl": _stats()}, ref)
    assert not missing["pass"] and missing["gaits"]["trot"]["failures"]


def test_label_statistics_of_time_series_and_of_counts():
    """Slip fraction of true-contact samples, SPEC §8 events (merged gaps, short runs
    dropped) per valid rollout; an invalid rollout counts only in the valid fraction."""
    t = 100
    contact = np.zeros((3, t, 4), bool)
    contact[:, :80] = True
    slip = np.zeros((3, t, 4), bool)
    slip[0, 10:30, 0] = True  # one 20 ms event ...
    slip[0, 32:40, 0] = True  # ... that a 2 ms gap merges with this run
    slip[0, 50:55, 1] = True  # 5 ms: labelled, but no event
    slip[1, 10:30, 3] = True
    slip[2, :, :] = True  # invalid: ignored
    arrays = {
        "slip_label": slip,
        "contact_true": contact,
        "valid": np.array([1, 1, 0], bool),
        "gait": np.array(["crawl", "crawl", "crawl"]),
        "t": np.arange(t) * 1e-3,
    }
    st = csim.label_statistics(arrays)
    assert list(st) == ["crawl"]
    c = st["crawl"]
    assert (c["rollouts"], c["valid_rollouts"]) == (3, 2)
    assert c["valid_fraction"] == pytest.approx(2 / 3)
    assert c["slip_samples"] == [28, 5, 0, 20] and c["contact_samples"] == [160] * 4
    np.testing.assert_allclose(c["slip_fraction"], np.array([28, 5, 0, 20]) / 160)
    assert c["events"] == [1, 0, 0, 1]
    np.testing.assert_allclose(c["events_per_rollout"], [0.5, 0, 0, 0.5])
    counts = csim.label_counts(slip, contact, arrays["valid"], 1e-3)
    assert sorted(counts) == sorted(csim.COUNT_KEYS)
    assert csim.label_statistics({**counts, "is_trot": np.zeros(3, bool)}) == st


@pytest.fixture(scope="module")
def rollouts():
    """Rollouts 0-3 of seed 1 of ``random`` (1 s) in MJX; its first crawl and first trot in C."""
    idx = np.arange(BATCH)  # test_simulate.py's batch: one MJX compile for both files
    params = scenarios.rollout_params(HYQ, "random", SEED, idx, N_STEPS * 1e-3)
    out = simulate.simulate_batch(
        HYQ, simulate.make_model(HYQ), params, scenarios.sim_keys(SEED, idx), N_STEPS, CHUNK
    )
    names = generate.gait_names(params)
    pick = [int(np.argmax(names == "crawl")), int(np.argmax(names == "trot"))]
    keys = ("slip_label", "contact_true", "valid", "base_pos_w")
    mjx = {k: out[k][pick] for k in keys} | {"gait": names[pick]}
    model = HYQ.mj_model()
    model.opt.iterations, model.opt.ls_iterations, model.opt.tolerance = 100, 50, 1e-12
    params = jax.tree.map(lambda x: x[np.asarray(pick)], params)
    c = [
        csim.closed_loop(HYQ, jax.tree.map(lambda x, i=i: x[i], params), N_STEPS, model)
        for i in range(2)
    ]
    return params, mjx, c


def test_c_closed_loop_and_mjx_give_statistics_the_rule_compares(rollouts):
    params, mjx, c = rollouts
    assert mjx["gait"].tolist() == ["crawl", "trot"]
    for r in c:
        assert r["valid"] and r["ok"].all() and r["qpos"].shape == (N_STEPS, 19)
        assert r["slip_label"].shape == r["contact_true"].shape == (N_STEPS, 4)
        np.testing.assert_array_equal(r["contact_true"], r["contact_force_n"] > 10.0)
    ref = csim.label_statistics(
        {
            "slip_label": np.stack([r["slip_label"] for r in c]),
            "contact_true": np.stack([r["contact_true"] for r in c]),
            "valid": np.array([r["valid"] for r in c]),
            "gait": mjx["gait"],
        },
        dt=HYQ.timestep_s,
    )
    cand = csim.label_statistics(mjx, dt=HYQ.timestep_s)  # the extra keys are not read
    assert list(ref) == list(cand) == ["crawl", "trot"]
    for g in ("crawl", "trot"):
        assert cand[g]["valid_fraction"] == ref[g]["valid_fraction"] == 1.0
        # the same gait and contacts: true-contact samples within 5 % per leg
        np.testing.assert_allclose(cand[g]["contact_samples"], ref[g]["contact_samples"], rtol=0.05)
    v = csim.referee_verdict(cand, ref)
    assert set(v["gaits"]) == {"crawl", "trot"}
    for g in v["gaits"].values():
        assert len(g["slip_fraction_ratio"]) == len(g["events_ratio"]) == 4
        assert g["valid_fraction_diff_pp"] == 0.0
    # the same start, and the same trunk path while the robot stands (float32 vs float64)
    for i in range(2):
        m0 = jax.tree.map(lambda x, i=i: x[i], params)
        qpos0 = simulate.initial_qpos(HYQ, m0.init_xy_w, m0.init_yaw)
        np.testing.assert_allclose(c[i]["qpos"][0], qpos0, atol=1e-7)
        err = np.abs(c[i]["qpos"][:400, :3] - mjx["base_pos_w"][i, :400]).max()
        assert err < 1e-4, err


def test_c_closed_loop_stops_at_a_fall_and_refuses_factors(rollouts):
    params = jax.tree.map(lambda x: x[0], rollouts[0])
    limp = _csim.limp(params)
    out = csim.closed_loop(HYQ, limp, N_STEPS, stop_when_fallen=True)
    assert not out["valid"] and out["ok"].size < N_STEPS and not out["ok"][-1]
    assert out["ok"][:-1].all() and out["slip_label"].shape == (out["ok"].size, 4)
    with pytest.raises(ValueError, match="nominal robot"):
        csim.closed_loop(HYQ, params._replace(factors={"torque_lag_s": jnp.float32(0.002)}), 2)
