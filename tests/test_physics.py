"""The physics implementation under a rollout (``jaxslip.model.physics``): MJX and MuJoCo Warp.

Everything here runs without warp-lang except the tests marked ``needs_warp``,
which skip without it (CI has none): they compare MuJoCo Warp, on the CPU,
with MJX and C MuJoCo — the per-foot normal-force reader against
``mj_contactForce`` after one step of two worlds, also with the shared contact
list shuffled (Warp fills it with atomics, in no fixed order), and a one-world
rollout through the library (planner, controller, friction, labels, record).
Warp on the CPU compiles its kernels once (minutes; cached in Warp's kernel
cache), then takes about 45 ms a step.
"""

import copy
import importlib.util
import os

import _csim
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxslip import cli, data, generate, robots
from jaxslip.errors import InputError
from jaxslip.model import physics, scenarios, simulate
from jaxslip.model._mjx import mjx

HYQ = robots.load("hyq")
HAVE_WARP = importlib.util.find_spec("warp") is not None and physics.warp_missing() is None
needs_warp = pytest.mark.skipif(
    not HAVE_WARP, reason="needs warp-lang (pip install jaxslip[warp]) for MuJoCo Warp"
)
MISSING = "the package warp-lang is not installed"


def test_cli_physics_choices_are_the_implementations():
    parser = cli._build_parser()
    for command in (["simulate", "--scenario", "random", "--out", "x"],
                    ["tune", "--simulate", "random", "--out", "x.json"]):  # fmt: skip
        assert parser.parse_args(command).physics == physics.DEFAULT == "mjx"
        for name in physics.IMPLEMENTATIONS:
            assert parser.parse_args([*command, "--physics", name]).physics == name


@pytest.mark.parametrize("command", ["simulate", "tune"])
def test_warp_without_warp_lang_exits_2_naming_the_package(command, tmp_path, monkeypatch, capsys):
    """Also where warp-lang is installed: its absence is simulated."""
    monkeypatch.setattr(physics, "warp_missing", lambda: MISSING)
    out = tmp_path / "out"
    args = {
        "simulate": ["simulate", "--scenario", "random", "--out", str(out)],
        "tune": ["tune", "--simulate", "random", "--rollouts", "2", "--out", str(out) + ".json"],
    }[command]
    assert cli.main([*args, "--physics", "warp"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"jaxslip {command}: error: --physics:" in err
    assert "warp-lang" in err and "pip install jaxslip[warp]" in err, err
    assert not out.exists() and not (tmp_path / "out.json").exists()


@pytest.mark.skipif(HAVE_WARP, reason="warp-lang is installed here (its absence: the test above)")
def test_warp_is_refused_where_warp_lang_is_absent(tmp_path, capsys):
    assert "warp-lang" in physics.warp_missing()
    with pytest.raises(InputError, match=r"warp-lang.*pip install jaxslip\[warp\]"):
        simulate.make_model(HYQ, physics="warp")
    out = str(tmp_path / "d")
    assert cli.main(["simulate", "--scenario", "crawl-one", "--out", out, "--physics", "warp"]) == 2
    assert "pip install jaxslip[warp]" in capsys.readouterr().err


def test_unknown_physics_and_warp_on_several_devices_are_refused(monkeypatch):
    with pytest.raises(InputError, match="unknown physics 'bullet'"):
        physics.check("bullet")
    assert physics.rollout_devices("mjx", None) is None
    assert physics.rollout_devices("mjx", 2) == 2
    assert physics.rollout_devices("warp", None) == 1
    assert physics.rollout_devices("warp", jax.local_devices()[:1]) == jax.local_devices()[:1]
    with pytest.raises(InputError, match="--devices 1"):
        physics.rollout_devices("warp", 2)


def test_mjx_model_and_data_are_mjx():
    mx = simulate.make_model(HYQ)
    assert physics.implementation_of(mx) == "mjx"
    assert physics.data_sizes(HYQ, mx, 4096) is None
    assert physics.compiler_options(mx) == {}
    assert physics.implementation_of(simulate._standing_data(HYQ)) == "mjx"


def _header(implementation):
    job = generate.SimJob(HYQ, "random", 2, 0.01, 0, 2, 10, 0.05, 1.0, ("q",), implementation)
    return generate.header(job)


def test_physics_is_part_of_a_datasets_identity(tmp_path):
    """The manifest records the implementation; a resume with the other is refused."""
    head = _header("mjx")
    assert head["config"]["physics"]["implementation"] == "mjx"
    assert head["config"]["physics"]["iterations"] == HYQ.mj_model().opt.iterations
    assert _header("warp")["config"]["physics"]["implementation"] == "warp"
    data.DatasetWriter(tmp_path / "a", head)
    data.DatasetWriter(tmp_path / "a", head)  # the same run resumes
    with pytest.raises(InputError, match="holds a different dataset"):
        data.DatasetWriter(tmp_path / "a", _header("warp"))
    # a manifest written before the implementation was recorded is MJX's
    old = _header("mjx")
    del old["config"]["physics"]["implementation"]
    data.DatasetWriter(tmp_path / "b", old)
    data.DatasetWriter(tmp_path / "b", head)
    with pytest.raises(InputError, match="holds a different dataset"):
        data.DatasetWriter(tmp_path / "b", _header("warp"))


# --------------------------------------------------------------- with warp-lang


def _c_states():
    """Two C states after ``mj_forward``: the robot pressed 2 mm further into the ground,
    moving and pushed by its motors, on four feet, and the same with the right hind
    foot lifted off the ground (three contacts)."""
    model = HYQ.mj_model()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    states = []
    for lift in (0.0, 0.3):
        d = mujoco.MjData(model)
        d.qpos[:] = np.asarray(simulate.initial_qpos(HYQ, jnp.zeros(2), jnp.float32(0.3)))
        d.qpos[2] -= 0.002
        d.qpos[7 + 10] += lift  # RH hip flexion: the foot swings up
        d.qvel[:6] = [0.1, -0.05, 0.02, 0.1, -0.2, 0.05]
        d.ctrl[:] = np.linspace(-40, 40, 12)
        mujoco.mj_forward(model, d)
        states.append(d)
    assert [s.ncon for s in states] == [4, 3]
    return model, states


def _shuffled(data, rng):
    """Warp data with its shared contact list, and each world's live constraint rows, in
    another order (as Warp's atomics may leave them); the same contacts and rows."""
    im = data._impl
    naconmax = im.contact__dist.shape[0]
    nefc = np.asarray(im.nefc)
    nworld, njmax = im.efc__force.shape
    perm = rng.permutation(naconmax)  # new contact j is old contact perm[j]
    new_of_contact = np.argsort(perm)
    rows = [np.r_[rng.permutation(n), np.arange(n, njmax)] for n in nefc]  # new r: old rows[r]
    new_of_row = [np.argsort(r) for r in rows]
    fields = {
        name: jnp.asarray(np.asarray(getattr(im, name))[perm])
        for name in ("contact__dist", "contact__geom", "contact__worldid")
    }
    world = np.asarray(im.contact__worldid)[perm]
    adr = np.asarray(im.contact__efc_address)[perm]
    adr = np.array(
        [
            np.where(a >= 0, new_of_row[w][np.maximum(a, 0)], a)
            for a, w in zip(adr, world, strict=True)
        ]
    )
    fields["contact__efc_address"] = jnp.asarray(adr)
    for name in ("efc__force", "efc__type", "efc__id"):
        x = np.asarray(getattr(im, name))
        fields[name] = np.stack([x[w, rows[w]] for w in range(nworld)])
    kinds = [
        mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL,
        mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC,
    ]
    contact_row = np.isin(fields["efc__type"], [int(k) for k in kinds])
    fields["efc__id"] = np.where(contact_row, new_of_contact[fields["efc__id"]], fields["efc__id"])
    fields = {k: jnp.asarray(v) for k, v in fields.items()}
    return data.replace(_impl=im.replace(**fields)), perm


@needs_warp
@pytest.mark.slow
def test_warp_foot_normal_forces_match_mj_contact_force_in_any_contact_order():
    """Two worlds, one step: each world's per-foot normal force is C MuJoCo's
    (``mj_contactForce``), also with the contact list and the rows in another order."""
    model, states = _c_states()
    expect = []
    for d in states:
        c = copy.copy(d)
        mujoco.mj_step(model, c)
        expect.append(_csim.foot_normal_forces(model, c))
    expect = np.array(expect)
    assert np.all(expect[0] > 1) and np.all(expect[1, :3] > 1) and expect[1, 3] == 0

    mx = simulate.make_model(HYQ, physics="warp")
    sizes = physics.data_sizes(HYQ, mx, 2)
    assert sizes == (8, 4 * 3 + 12 + physics.WARP_ROW_SLACK)
    w0, w1 = (physics.put_data(model, d, sizes) for d in states)
    # world i's state; Warp's contact fields stay one unbatched list for both worlds
    batch = jax.jit(jax.vmap(lambda i: w0.where(i == 1, w1)))(jnp.arange(2))
    assert batch.qpos.shape == (2, model.nq) and batch._impl.contact__dist.shape == (8,)
    after = jax.jit(jax.vmap(mjx.step, in_axes=(None, 0)))(mx, batch)
    im = after._impl
    assert int(np.asarray(im.nacon).reshape(-1)[0]) == 7
    assert sorted(np.asarray(im.contact__worldid)[:7].tolist()) == [0, 0, 0, 0, 1, 1, 1]
    reader = jax.jit(jax.vmap(lambda d: physics.foot_normal_forces(HYQ, d)))
    got = np.asarray(reader(after))
    np.testing.assert_allclose(got, expect, rtol=1e-4, atol=1e-3)

    rng = np.random.default_rng(0)
    for _ in range(3):
        shuffled, perm = _shuffled(after, rng)
        assert not np.array_equal(perm, np.arange(perm.size))
        np.testing.assert_array_equal(np.asarray(reader(shuffled)), got)


N_ROLLOUT = 100


@pytest.fixture(scope="module")
def warp_and_mjx_rollouts():
    params = scenarios.uniform_ground(HYQ, "trot", 0.3, 0.9, n=1)
    keys = scenarios.sim_keys(1, np.arange(1))
    out = {}
    for name in ("warp", "mjx"):
        mx = simulate.make_model(HYQ, physics=name)
        out[name] = simulate.simulate_batch(HYQ, mx, params, keys, N_ROLLOUT, N_ROLLOUT)
    return params, out


def _qpos(rec):
    return np.concatenate([rec["base_pos_w"][0], rec["base_quat_w"][0], rec["q"][0]], axis=-1)


def _c_replay(rec):
    """C MuJoCo from the same start with the rollout's torques and foot friction."""
    model = HYQ.mj_model()
    d = mujoco.MjData(model)
    d.qpos[:] = np.asarray(simulate.initial_qpos(HYQ, jnp.zeros(2), jnp.float32(0.0)))
    feet = [model.geom(g).id for g in HYQ.foot_geoms]
    qpos, force = [], []
    for k in range(rec["tau"].shape[1]):
        model.geom_friction[feet, 0] = rec["foot_mu"][0, k]
        qpos.append(d.qpos.copy())
        d.ctrl[:] = rec["tau"][0, k]  # ideal sensors: measured = applied torque
        mujoco.mj_step(model, d)
        force.append(_csim.foot_normal_forces(model, d))
    return np.array(qpos), np.array(force)


@needs_warp
@pytest.mark.slow
def test_warp_rollout_matches_mjx_and_c_mujoco(warp_and_mjx_rollouts):
    """One world, 100 steps through the library's rollout: Warp, MJX and C MuJoCo agree."""
    params, out = warp_and_mjx_rollouts
    warp, jaxmjx = out["warp"], out["mjx"]
    assert warp["valid"].tolist() == [True] == jaxmjx["valid"].tolist()
    q_c, f_c = _c_replay(warp)
    q_w = _qpos(warp)
    # CPU, 150 steps, 2026-12-17: Warp (float32) 7.8e-7 from C MuJoCo in qpos, 0.0015 N in
    # the feet's normal forces; MJX's JAX implementation 1.8e-4 and 0.39 N
    assert np.abs(q_w - q_c).max() < 1e-5, np.abs(q_w - q_c).max()
    np.testing.assert_allclose(warp["contact_force_n"][0], f_c, atol=0.05)
    assert np.abs(q_w - _qpos(jaxmjx)).max() < 1e-3
    np.testing.assert_allclose(warp["contact_force_n"], jaxmjx["contact_force_n"], atol=2.0)
    for key in ("contact_true", "slip_label", "stance_planned", "foot_mu"):
        np.testing.assert_array_equal(warp[key], jaxmjx[key], err_msg=key)
    assert warp["contact_true"].all()  # standing on four feet in the first 0.1 s
    # the closed loop in C MuJoCo (JAX planner and controller in a Python loop)
    c = _csim.closed_loop(_csim.unbatch(params), N_ROLLOUT)
    assert np.abs(q_w - c["qpos"]).max() < 1e-5
    np.testing.assert_allclose(warp["contact_force_n"][0], c["contact_force_n"], atol=0.05)
    np.testing.assert_array_equal(
        warp["contact_true"][0], c["contact_force_n"] > HYQ.defaults.label_contact_min_n
    )


@needs_warp
@pytest.mark.slow
def test_warp_rollout_is_reproducible_and_its_manifest_says_warp(tmp_path):
    """The same dataset twice with Warp (CPU): bit for bit; the manifest records warp and
    a resume with MJX is refused."""
    # the shapes of the rollout test's programs: no compile of its own
    kw = dict(scenario="crawl-one", rollouts=1, seconds=N_ROLLOUT * HYQ.timestep_s, seed=0,
              batch=1, chunk_steps=N_ROLLOUT, record="all")  # fmt: skip
    a = generate.simulate_scenario(**kw, physics="warp", out_dir=tmp_path / "a")
    b = generate.simulate_scenario(**kw, physics="warp")
    assert a.manifest["config"]["physics"]["implementation"] == "warp"
    for k, v in a.arrays.items():
        np.testing.assert_array_equal(v, b.arrays[k], err_msg=k)
    with pytest.raises(InputError, match="holds a different dataset"):
        generate.generate_dataset(tmp_path / "a", **kw)


@pytest.mark.parametrize("name", ["hyq", "go1"])
def test_recorded_torque_is_mujocos_actuator_force(name):
    """``tau`` is computed from the controls (issue 31: Warp's GPU read-out held ~0), and
    equals C MuJoCo's ``actuator_force`` bit for bit, inside and beyond the motors' limits."""
    robot = robots.load(name)
    model = robot.mj_model()
    d = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    index = np.asarray(robot.actuator_index)
    for scale in (0.5, 3.0):  # inside the limits, and far beyond them
        ctrl = (rng.normal(0, scale, model.nu) * robot.torque_limit_nm.max()).astype(np.float32)
        d.ctrl[:] = ctrl
        mujoco.mj_forward(model, d)
        got = np.asarray(simulate.delivered_torque(model, jnp.asarray(ctrl), index))
        np.testing.assert_array_equal(got, d.actuator_force[index].astype(np.float32))
    assert np.abs(got).max() == pytest.approx(robot.torque_limit_nm.max())


def test_deterministic_refuses_warp_and_sets_the_xla_flag(monkeypatch):
    """--deterministic: XLA's deterministic GPU ops for MJX; MuJoCo Warp has no such mode."""
    with pytest.raises(InputError, match="--deterministic.*MuJoCo Warp has no deterministic"):
        physics.set_deterministic("warp")
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_thunk_runtime=true")
    assert not physics.deterministic()
    physics.set_deterministic("mjx")  # this CPU: its programs are deterministic already
    assert physics.deterministic()
    assert os.environ["XLA_FLAGS"].split() == ["--xla_cpu_use_thunk_runtime=true",
                                               physics.DETERMINISTIC_XLA_FLAG]  # fmt: skip
