import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _detect_data import numpy_detector, synthetic_log
from jax.test_util import check_grads

from jaxslip.detect import thesis

FEET = ("foot_pos_b", "foot_vel_b", "foot_pos_des_b", "foot_vel_des_b")
detect_jit = jax.jit(thesis.detect, static_argnames=("form", "eps_v_mode"))


def _args(log):
    return [log[k] for k in FEET] + [log["contact"], log["t"]]


@pytest.fixture(scope="module")
def log():
    return synthetic_log(np.random.default_rng(7))


def test_hard_flags_hand_computed_case():
    # One leg, 3 samples, no filter. Sample 0: swing; 1: stance, both deviations large;
    # 2: stance, ΔV̄ large but ΔP small -> only sample 1 is flagged.
    vel_des = np.zeros((3, 3))
    vel = np.array([[1.0, 0, 0], [0.3, 0, 0], [0.3, 0, 0]])  # ΔV̄ = 0.3/0.3 = 1
    pos_des = np.tile([0.0, 0.0, -0.5], (3, 1))
    pos = np.array([[0, 0, -0.6], [0, 0, -0.6], [0, 0, -0.51]])  # ΔP = 0.1, 0.1, 0.01
    contact = np.array([False, True, True])
    params = thesis.make_params(margin_m=0.3, eps_v=0.5, eps_p=0.03, lowpass_cutoff_hz=None)
    out = thesis.detect_leg(
        pos, vel, pos_des, vel_des, contact, np.arange(3) * 1e-3, params._replace(eps_v=0.5)
    )
    np.testing.assert_allclose(out.dv_bar, [1 / 0.3, 1.0, 1.0], rtol=1e-6)
    np.testing.assert_allclose(out.dp, [0.1, 0.1, 0.01], rtol=1e-5)
    np.testing.assert_array_equal(out.slip, [False, True, False])


@pytest.mark.parametrize("mode", ["absolute", "percentile"])
def test_hard_matches_numpy_reference(log, mode):
    with jax.enable_x64(True):
        params = thesis.make_params(
            margin_m=0.3, eps_v=[0.4, 0.5, 0.6, 0.7], eps_v_percentile=90.0, eps_p=0.005,
            lowpass_cutoff_hz=25.0, dtype=jnp.float64,
        )  # fmt: skip
        out = detect_jit(*_args(log), params, form="hard", eps_v_mode=mode)
    ref_flags, ref_dv, ref_dp, ref_eps = numpy_detector(
        log, 0.3, [0.4, 0.5, 0.6, 0.7], 0.005, 25.0, 90.0 if mode == "percentile" else None
    )
    np.testing.assert_allclose(out.dv_bar, ref_dv, rtol=1e-12)
    np.testing.assert_allclose(out.dp, ref_dp, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(out.eps_v, ref_eps, rtol=1e-12)
    np.testing.assert_array_equal(out.slip, ref_flags)
    assert ref_flags.any() and not ref_flags.all()


def test_detector_flags_only_the_slipping_leg_during_its_slip(log):
    params = thesis.make_params(eps_v=0.5, eps_p=0.005, lowpass_cutoff_hz=30.0)
    out = detect_jit(*_args(log), params, form="hard", eps_v_mode="absolute")
    slip = np.asarray(out.slip)
    assert not slip[:, 1:].any()  # RF, LH, RH never flagged
    assert not slip[:150, 0].any() and slip[150:260, 0].any()
    assert slip[150:260, 0][log["contact"][150:260, 0]].mean() > 0.5


@pytest.mark.parametrize("n,p", [(1, 50.0), (2, 30.0), (7, 0.0), (7, 100.0), (40, 95.0)])
def test_masked_percentile_is_numpys(rng, n, p):
    x = rng.normal(size=60)
    mask = np.zeros(60, bool)
    mask[rng.choice(60, n, replace=False)] = True
    with jax.enable_x64(True):
        got = thesis.masked_percentile(x, mask, p)
    np.testing.assert_allclose(got, np.percentile(x[mask], p), rtol=1e-13)


def test_masked_percentile_of_nothing_is_inf():
    assert np.isinf(thesis.masked_percentile(jnp.ones(5), jnp.zeros(5, bool), 50.0))


@pytest.mark.parametrize("mode", ["absolute", "percentile"])
def test_soft_tends_to_hard_as_temperature_goes_to_zero(log, mode):
    with jax.enable_x64(True):
        params = thesis.make_params(eps_v=0.5, eps_p=0.005, eps_v_percentile=95.0,
                                    dtype=jnp.float64)  # fmt: skip
        hard = detect_jit(*_args(log), params, form="hard", eps_v_mode=mode)
        gaps = []
        for temp in (1e-2, 1e-4, 1e-9):
            soft = detect_jit(
                *_args(log), params._replace(temperature=jnp.float64(temp)),
                form="soft", eps_v_mode=mode,
            )  # fmt: skip
            gaps.append(float(jnp.max(jnp.abs(soft.slip - hard.slip))))
    assert gaps[-1] < 1e-6
    assert gaps[0] > gaps[-1]
    assert np.asarray(hard.slip).any()


@pytest.fixture(scope="module")
def small_log():
    return synthetic_log(np.random.default_rng(3), n=120, slip=(40, 100))


@pytest.mark.parametrize(
    "field,value",
    [("margin_m", 0.3), ("eps_p", 0.004), ("lowpass_cutoff_hz", 20.0), ("eps_v_percentile", None)],
)
def test_soft_gradients_are_correct(small_log, field, value):
    log = small_log
    with jax.enable_x64(True):
        if value is None:  # p halfway between two kinks of the piecewise-linear percentile
            n = int(log["contact"][:, 0].sum())
            value = 100.0 * (int(0.9 * (n - 1)) + 0.5) / (n - 1)
        base = thesis.make_params(eps_v=0.5, eps_p=0.004, temperature=0.05, dtype=jnp.float64)
        mode = "percentile" if field == "eps_v_percentile" else "absolute"
        weights = np.random.default_rng(0).uniform(0.5, 1.5, (120, 4))

        @jax.jit
        def loss(x):
            out = thesis.detect(
                *_args(log), base._replace(**{field: x}), form="soft", eps_v_mode=mode
            )
            return jnp.sum(weights * out.slip) + jnp.sum(out.eps_v) * (mode == "percentile")

        x0 = jnp.float64(value)
        g = jax.grad(loss)(x0)
        assert np.isfinite(g) and abs(g) > 1e-8
        check_grads(loss, (x0,), order=1, modes=("fwd", "rev"), atol=1e-5, rtol=1e-5)


def test_no_retracing_across_new_parameter_values(small_log):
    traces = []

    @functools.partial(jax.jit, static_argnames=("form",))
    def run(params, form):
        traces.append(1)
        return thesis.detect(*_args(small_log), params, form=form).slip

    for i in range(4):
        params = thesis.make_params(
            margin_m=0.2 + 0.1 * i, eps_v=[0.3 + i, 0.4, 0.5, 0.6], eps_v_percentile=90.0 + i,
            eps_p=0.01 * i, lowpass_cutoff_hz=10.0 + i, temperature=0.1 / (i + 1),
        )  # fmt: skip
        run(params, form="soft").block_until_ready()
    assert len(traces) == 1


def test_vmap_over_rollouts_and_parameter_sets(rng):
    logs = [synthetic_log(rng, n=120, slip=(40, 100)) for _ in range(3)]
    stacked = [np.stack([lg[k] for lg in logs]) for k in (*FEET, "contact", "t")]
    params = jax.tree.map(
        lambda *xs: jnp.stack(xs),
        *[thesis.make_params(eps_v=0.3 + 0.2 * j, eps_p=0.002 * j) for j in range(2)],
    )
    run = jax.vmap(  # parameter sets (outer) x rollouts (inner)
        jax.vmap(thesis.detect, in_axes=(0,) * 6 + (None,)), in_axes=(None,) * 6 + (0,)
    )
    out = jax.jit(run)(*stacked, params)
    assert out.slip.shape == (2, 3, 120, 4) and out.eps_v.shape == (2, 3, 4)
    for j in range(2):
        p_j = jax.tree.map(lambda x, j=j: x[j], params)
        for r in range(3):
            single = detect_jit(*_args(logs[r]), p_j)
            np.testing.assert_array_equal(out.slip[j, r], single.slip)
            np.testing.assert_allclose(out.dv_bar[j, r], single.dv_bar, rtol=1e-5)


def test_bad_static_arguments_raise(small_log):
    with pytest.raises(ValueError, match="form"):
        thesis.detect(*_args(small_log), thesis.make_params(), form="fuzzy")
    with pytest.raises(ValueError, match="eps_v_mode"):
        thesis.detect(*_args(small_log), thesis.make_params(), eps_v_mode="median")
