"""Sim-to-real factors (SPEC §14, issue 22): each changes what it should and nothing else.

One MJX compile: eight standing HyQ rollouts of one program in which every
device-side factor is active, rollout 0 at the nominal values, each other
rollout with one factor shifted; the host-side factors (IMU delay, bias walks,
the log's clock) and the parser are checked without simulating.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxslip import robots
from jaxslip.errors import InputError
from jaxslip.model import contact, randomize, scenarios, sensors, simulate
from jaxslip.tune import dataset

HYQ = robots.load("hyq")
STEPS = 400  # standing (gait.STAND_S = 0.5 s)
DEVICE_FACTORS = tuple(
    n for n, f in randomize.FACTORS.items() if f.group in ("robot", "actuators", "terrain")
) + ("encoder_resolution_rad",)
SHIFTS = (  # rollout i >= 1: one factor away from nominal
    ("mass_scale", 1.3),
    ("link_mass_scale", 1.3),
    ("slope_deg", 8.0),
    ("torque_gain", 0.8),
    ("encoder_resolution_rad", 0.01),
    ("foot_radius_scale", 1.2),
    ("com_offset_m", 0.04),
)


def _factors(n: int) -> dict:
    f = {name: np.full(n, randomize.FACTORS[name].nominal, np.float32) for name in DEVICE_FACTORS}
    for i, (name, value) in enumerate(SHIFTS, start=1):
        f[name][i] = value
    f["com_offset_m_dir"] = np.tile(np.float32([1.0, 0.0]), (n, 1))  # forward
    f["slope_deg_dir"] = np.tile(np.float32([1.0, 0.0]), (n, 1))  # falling towards +x
    return {k: jnp.asarray(v) for k, v in f.items()}


@functools.cache
def _standing():
    n = len(SHIFTS) + 1
    params = scenarios.uniform_ground(HYQ, "trot", 0.0, 1.0, n)._replace(factors=_factors(n))
    mx = simulate.make_model(HYQ)
    keys = scenarios.sim_keys(0, np.arange(n))
    out = simulate.simulate_batch(HYQ, mx, params, keys, STEPS, STEPS, devices=1)
    return out


def _row(name: str) -> int:
    return 1 + [n for n, _ in SHIFTS].index(name)


def _late(x):  # the last 100 ms of the stand
    return x[:, STEPS - 100 :]


def test_nominal_adds_no_factor():
    p = scenarios.rollout_params(HYQ, "random", 0, np.arange(2), 1.0)
    assert p.factors == {}
    p = scenarios.rollout_params(HYQ, "random", 0, np.arange(2), 1.0,
                                 randomization=randomize.parse("robot"))  # fmt: skip
    assert set(p.factors) >= {"mass_scale", "com_offset_m", "com_offset_m_dir"}
    assert "torque_lag_s" not in p.factors


def test_everyone_stands():
    out = _standing()
    assert out["valid"].all()
    assert np.isfinite(out["q"]).all()


def test_masses_carry_through_the_feet():
    """Impulse balance of the stand: mean normal force = M g + M dv_z / T, M the shifted mass."""
    out = _standing()
    model = HYQ.mj_model()
    ids = simulate._ids(HYQ)
    trunk = float(model.body_mass[ids.trunk])
    links = float(model.body_mass[ids.links].sum())
    mass = np.full(len(SHIFTS) + 1, trunk + links)
    mass[_row("mass_scale")] += 0.3 * trunk
    mass[_row("link_mass_scale")] += 0.3 * links
    fz = out["contact_force_n"].sum(-1).mean(-1)  # (n,) mean total normal force [N]
    dvz = out["base_vel_w"][:, -1, 2] - out["base_vel_w"][:, 0, 2]
    weight = (fz - mass * dvz / (STEPS * HYQ.timestep_s)) / HYQ.gravity_mps2
    cos_slope = np.ones_like(mass)
    cos_slope[_row("slope_deg")] = np.cos(np.radians(8.0))  # the ground carries m g cos(s)
    np.testing.assert_allclose(weight, mass * cos_slope, rtol=2e-3)


def test_com_offset_loads_the_front_legs():
    out = _standing()
    f = _late(out["contact_force_n"]).mean(1)  # (n, 4) LF RF LH RH
    front_minus_hind = f[:, :2].sum(-1) - f[:, 2:].sum(-1)
    model = HYQ.mj_model()
    trunk = float(model.body_mass[simulate._ids(HYQ).trunk])
    half_length = float(np.abs(_late(out["foot_pos_b"])[0, :, :, 0]).mean())
    expected = trunk * HYQ.gravity_mps2 * 0.04 / half_length  # moment balance about the trunk
    delta = front_minus_hind[_row("com_offset_m")] - front_minus_hind[0]
    assert delta == pytest.approx(expected, rel=0.3)


def test_slope_tilts_gravity_not_the_trunk():
    out = _standing()
    k = _row("slope_deg")
    g_b = _late(out["gravity_b"])[k].mean(0)
    angle = np.degrees(np.arccos(-g_b[2] / np.linalg.norm(g_b)))
    assert angle == pytest.approx(8.0, abs=1.0)  # the trunk stays parallel to the ground
    assert g_b[0] > 0  # gravity points towards +x (downhill) in the level trunk
    # the accelerometer's specific force a - g, on average dv / T - g (the level,
    # unturned trunk's B is W)
    acc = out["imu_acc_b"][k].mean(0)
    dv = out["base_vel_w"][k, -1] - out["base_vel_w"][k, 0]
    g_w = randomize.slope_gravity_w(
        HYQ.gravity_mps2, {"slope_deg": 8.0, "slope_deg_dir": np.float32([1, 0])}
    )
    np.testing.assert_allclose(acc, dv / (STEPS * HYQ.timestep_s) - np.asarray(g_w), atol=0.05)
    g0 = _late(out["gravity_b"])[0].mean(0)
    np.testing.assert_allclose(g0, [0.0, 0.0, -1.0], atol=2e-3)


def test_torque_gain_is_model_error_of_contact_from_torques():
    out = _standing()
    k = _row("torque_gain")
    args = [_late(out[x]) for x in ("q", "qd", "tau", "gravity_b")]
    grf = np.asarray(contact.estimate_grf(HYQ, *args))  # (n, T, 4, 3) in B
    fz_est = grf[..., 2].sum(-1).mean(-1)  # the ground pushes up on the feet of a level trunk
    fz_true = _late(out["contact_force_n"]).sum(-1).mean(-1)
    ratio = fz_est / fz_true
    assert ratio[0] == pytest.approx(1.0, abs=0.05)
    assert ratio[k] == pytest.approx(1.0 / 0.8, rel=0.05)  # the sensor reads u / g


def test_encoders_quantise():
    out = _standing()
    q = out["q"][_row("encoder_resolution_rad")]
    np.testing.assert_allclose(q / 0.01, np.round(q / 0.01), atol=1e-3)
    q0 = out["q"][0]
    assert np.abs(q0 / 0.01 - np.round(q0 / 0.01)).max() > 0.1  # nominal: not on a grid


def test_foot_radius_lifts_the_feet():
    """The foot centres stand higher above the ground by the radius added (level trunk)."""
    out = _standing()
    centre_z = _late(out["base_pos_w"])[:, :, None, 2] + _late(out["foot_pos_b"])[..., 2]
    k = _row("foot_radius_scale")
    dz = centre_z[k].mean() - centre_z[0].mean()
    assert dz == pytest.approx(0.2 * HYQ.foot_radius_m, abs=3e-4)


def test_torque_lag_is_first_order():
    limit = np.full(12, 100.0, np.float32)
    f = {"torque_lag_s": jnp.float32(0.01)}
    y = jnp.zeros(12)
    trace = []
    for _ in range(40):
        u, y = randomize.actuate(limit, 0.001, f, jnp.full(12, 10.0), y, jnp.bool_(False))
        trace.append(float(u[0]))
    # backward Euler of T dy/dt = 10 - y from 0: y_k = 10 (1 - (T / (T + dt))^k)
    expected = 10 * (1 - (0.01 / 0.011) ** np.arange(1, 41))
    np.testing.assert_allclose(trace, expected, rtol=1e-5)
    u, _ = randomize.actuate(limit, 0.001, {"torque_limit_scale": 0.5, "torque_gain": 0.9},
                             jnp.full(12, 80.0), y, jnp.bool_(False))  # fmt: skip
    np.testing.assert_allclose(u, 0.9 * 50.0, rtol=1e-6)


def test_model_fields_touch_only_their_field():
    mx = simulate.make_model(HYQ)
    ids = simulate._ids(HYQ)
    fields = randomize.model_fields(ids, mx, {"mass_scale": jnp.float32(1.5)}, HYQ.gravity_mps2)
    assert set(fields) == {"body_mass", "body_inertia"}
    mass = np.asarray(fields["body_mass"])
    nominal = np.asarray(mx.body_mass)
    changed = np.flatnonzero(mass != nominal)
    assert changed.tolist() == [ids.trunk]
    assert mass[ids.trunk] == pytest.approx(1.5 * nominal[ids.trunk])
    assert randomize.model_fields(ids, mx, {}, HYQ.gravity_mps2) == {}


def test_imu_delay_shifts_the_imu_by_whole_samples(rng):
    n, t = 2, 50
    arrays = {k: rng.normal(size=(n, t, 3)).astype(np.float32) for k in sensors.IMU_LOG_KEYS}
    arrays["q"] = rng.normal(size=(n, t, 12)).astype(np.float32)
    arrays["rollout_index"] = np.arange(n)
    before = {k: v.copy() for k, v in arrays.items()}
    sensors.imu_degrade(arrays, {"imu_delay_s": np.float32([0.003, 0.0])}, 0.001, 0)
    for key in sensors.IMU_LOG_KEYS:
        np.testing.assert_array_equal(arrays[key][0, 3:], before[key][0, :-3])
        np.testing.assert_array_equal(arrays[key][0, :3], np.repeat(before[key][0, :1], 3, 0))
        np.testing.assert_array_equal(arrays[key][1], before[key][1])
    np.testing.assert_array_equal(arrays["q"], before["q"])  # the encoders keep their time


def test_bias_walk_depends_on_seed_and_rollout_only(rng):
    def walk(index, seed):
        arrays = {
            "imu_acc_b": np.zeros((1, 2000, 3), np.float32),
            "rollout_index": np.array([index]),
        }
        sensors.imu_degrade(arrays, {"acc_bias_walk": np.float32([0.01])}, 0.001, seed)
        return arrays["imu_acc_b"][0]

    a = walk(5, 0)
    np.testing.assert_array_equal(a, walk(5, 0))
    assert not np.array_equal(a, walk(6, 0)) and not np.array_equal(a, walk(5, 1))
    # a random walk's spread after 2 s: 0.01 sqrt(2) per axis
    assert 0.001 < np.abs(a[-1]).max() < 0.06


def test_log_clock():
    t_sim = np.arange(1000) * 0.001
    rows, t = sensors.log_clock(t_sim, 500.0, 0.0, 0.0, 0)
    np.testing.assert_array_equal(rows, np.arange(0, 1000, 2))
    np.testing.assert_allclose(np.diff(t), 0.002)
    rows, t = sensors.log_clock(t_sim, 0.0, 2e-4, 0.05, 3)
    assert np.all(np.diff(t) > 0) and rows[:2].tolist() == [0, 1]
    assert 0.9 * 950 < len(rows) < 1.1 * 950
    assert dataset.sample_interval(t) == pytest.approx(0.001, rel=0.05)
    with pytest.raises(InputError, match="gap"):
        dataset.sample_interval(np.r_[t_sim[:10], t_sim[20:]])


def test_draw_is_per_rollout_and_fixed_values_hold():
    rand = randomize.parse("mass_scale=1.0:1.2,slope_deg=0:10", ("torque_lag_s=0.004",))
    keys = scenarios.rollout_keys(0, np.arange(4))
    f = jax.vmap(lambda k: randomize.draw(rand, k))(keys)
    assert set(f) == {"mass_scale", "torque_lag_s", "slope_deg", "slope_deg_dir"}
    assert np.all((f["mass_scale"] >= 1.0) & (f["mass_scale"] <= 1.2))
    np.testing.assert_allclose(f["torque_lag_s"], 0.004)
    np.testing.assert_allclose(np.linalg.norm(f["slope_deg_dir"], axis=-1), 1.0, rtol=1e-6)
    # rollout 2 alone draws what it drew in the batch
    one = randomize.draw(rand, scenarios.rollout_keys(0, np.array([2]))[0])
    assert float(one["mass_scale"]) == float(f["mass_scale"][2])


def test_parse():
    r = randomize.parse("robot,torque_lag_s=0:0.002", ("mass_scale=1.15", "log_rate_hz=500"))
    assert dict(r.fixed) == {"mass_scale": 1.15, "log_rate_hz": 500.0}
    assert "mass_scale" not in dict(r.ranges)  # a shift wins over a range
    assert dict(r.ranges)["torque_lag_s"] == (0.0, 0.002)
    assert r.dataset_value("log_rate_hz") == 500.0
    assert set(randomize.parse("all").active) == {
        n for n, f in randomize.FACTORS.items() if f.group != "timing"
    }
    assert not randomize.parse(None) and randomize.parse(None) == randomize.NOMINAL
    for bad, match in (
        ("nope", "unknown group"),
        ("timing", "per dataset"),
        ("log_rate_hz=500:1000", "--shift"),
        ("mass_scale=1.2", "LOW:HIGH"),
        ("mass_scale=1.2:1.0", "above"),
        ("mass_scale=-1:1", "> 0"),
        ("slope_deg=0:x", "not a number"),
    ):
        with pytest.raises(InputError, match=match):
            randomize.parse(bad)
    with pytest.raises(InputError, match="unknown factor"):
        randomize.parse(None, ("mass=1",))
    text = randomize.describe()
    assert all(name in text for name in randomize.FACTORS)
