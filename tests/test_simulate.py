"""MJX simulation: walking, labels on the thesis layouts, invalid rollouts, oracles.

One MJX compile is shared by the whole module (fixed batch 4, fixed chunk):
every simulation here uses ``BATCH`` rollouts and ``CHUNK`` steps per call.
"""

import _csim
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxslip import (
    cli,
    generate,
    robots,  # noqa: E402
)
from jaxslip import data as dataset
from jaxslip.errors import InputError
from jaxslip.model import controller, gait, scenarios, sensors, simulate, terrain
from jaxslip.model._mjx import mjx

HYQ = robots.load("hyq")

BATCH = 4
CHUNK = 250
SECONDS = 6.0
N_STEPS = int(SECONDS * 1000)
START = 600  # steps of the start transient (stand 0.5 s) left out of label checks


def _stack(*params):
    return jax.tree.map(lambda *x: jnp.stack(x), *params)


@pytest.fixture(scope="module")
def mx():
    return simulate.make_model(HYQ)


@pytest.fixture(scope="module")
def batch_run(mx):
    """Four rollouts: crawl-one, trot-multi, trot on uniform ground, and a collapse."""
    crawl_one = _csim.unbatch(scenarios.rollout_params(HYQ, "crawl-one", 0, np.array([0])))
    trot_multi = _csim.unbatch(scenarios.rollout_params(HYQ, "trot-multi", 0, np.array([0])))
    trot_flat = _csim.unbatch(scenarios.uniform_ground(HYQ, "trot", 0.3, 0.9))
    limp = _csim.limp(trot_flat)
    params = _stack(crawl_one, trot_multi, trot_flat, limp)
    keys = scenarios.sim_keys(0, np.arange(BATCH))
    out = simulate.simulate_batch(HYQ, mx, params, keys, N_STEPS, chunk_steps=CHUNK)
    return params, out


def test_record_shapes_and_time(batch_run):
    _, out = batch_run
    assert out["t"].shape == (N_STEPS,)
    np.testing.assert_allclose(np.diff(out["t"]), 1e-3, rtol=1e-9)
    assert out["q"].shape == (BATCH, N_STEPS, 12)
    assert out["foot_vel_w"].shape == (BATCH, N_STEPS, 4, 3)
    assert out["slip_label"].dtype == bool and out["valid"].shape == (BATCH,)


def test_walks_and_collapse_is_marked_invalid(batch_run):
    _, out = batch_run
    assert out["valid"].tolist() == [True, True, True, False]
    for b in range(3):
        assert out["base_pos_w"][b, :, 2].min() > 0.5
    # trot at 0.3 m/s after 0.5 s standing and a 1 s ramp: >= 80 % of 1.35 m
    assert out["base_pos_w"][2, -1, 0] > 0.8 * 0.3 * (SECONDS - 0.5 - 0.5)
    # the collapsed robot's trunk sinks (only the feet collide)
    assert out["base_pos_w"][3, -1, 2] < HYQ.defaults.fall_height_m


def test_crawl_one_slips_on_lf_only(batch_run):
    _, out = batch_run
    slip = out["slip_label"][0, START:]
    per_leg = slip.sum(0)
    assert per_leg[0] > 100, per_leg  # LF slides on the ice for >= 0.1 s
    assert per_leg[0] >= 0.95 * per_leg.sum(), per_leg
    on_ice = out["foot_mu"][0, START:, 0] < 0.2
    assert slip[:, 0][~on_ice].sum() <= 0.05 * per_leg[0]


def test_trot_multi_slips_on_front_legs(batch_run):
    _, out = batch_run
    slip = out["slip_label"][1, START:]
    per_leg = slip.sum(0)
    assert per_leg[0] > 50 and per_leg[1] > 50, per_leg
    assert per_leg[:2].sum() >= 0.8 * per_leg.sum(), per_leg
    # the hind legs do not reach the slab within the preset's duration
    n = int(scenarios.DEFAULT_SECONDS["trot-multi"] * 1000)
    assert np.all(out["foot_mu"][1, :n, 2:] > 0.5), np.argmax(out["foot_mu"][1, :, 2:] < 0.5, 0)


def test_uniform_ground_trot_has_few_slip_labels(batch_run):
    _, out = batch_run
    frac = out["slip_label"][2, START:].mean(0)
    # short touchdown scuffs remain (see README "Known limitations")
    assert np.all(frac < 0.05), frac
    contact = out["contact_true"][2, START:].mean(0)
    assert np.all((contact > 0.4) & (contact < 0.9)), contact


def test_every_matrix_product_of_a_chunk_is_full_float32(mx):
    """The lowered chunk (closed loop and record post-pass) asks every ``dot`` for HIGHEST.

    JAX's default lets Ampere/Hopper GPUs use TF32 there (``simulate.MATMUL_PRECISION``).
    """
    params = _csim.unbatch(scenarios.uniform_ground(HYQ, "trot", 0.3, 0.9))
    state = simulate.init(HYQ, mx, params, scenarios.sim_keys(0, np.arange(1))[0])
    lowered = jax.jit(simulate.run_chunk, static_argnums=(0, 4)).lower(HYQ, mx, params, state, 2)
    dots = [line for line in lowered.as_text().splitlines() if "dot_general" in line]
    assert len(dots) > 10
    assert all("precision = [HIGHEST, HIGHEST]" in line for line in dots)


def _standing_contact(mx):
    """MJX's contacts (jitted ``mjx.forward``, one compile for both uses) of the standing robot."""
    model = HYQ.mj_model()
    d = mujoco.MjData(model)
    d.qpos[:] = np.asarray(simulate.initial_qpos(HYQ, jnp.zeros(2), jnp.float32(0.0)))
    mujoco.mj_forward(model, d)
    return _FORWARD(mx, mjx.put_data(model, d))._impl.contact


_FORWARD = jax.jit(mjx.forward)  # eager, mjx.forward took 57 s on the 2-core CPU


def test_contact_slots_map_to_feet(mx):
    """The foot -> MJX contact-slot map used by the simulator matches a real step."""
    geom = np.asarray(_standing_contact(mx).geom)
    ids = simulate._ids(HYQ)
    ground = HYQ.mj_model().geom("ground").id
    for leg in range(4):
        assert set(geom[ids.contact_of_foot[leg]]) == {ground, ids.foot_geoms[leg]}


def test_friction_is_the_patch_mu(mx):
    """A foot on a patch gets the patch's mu in the solver's contact (priority)."""
    ids = simulate._ids(HYQ)
    mus = jnp.array([0.08, 1.1, 0.6, 0.03])
    mx2 = mx.replace(geom_friction=mx.geom_friction.at[ids.foot_geoms, 0].set(mus))
    con = _standing_contact(mx2)
    np.testing.assert_allclose(np.asarray(con.friction)[ids.contact_of_foot, 0], mus, rtol=1e-6)
    t = terrain.with_patches(1.0, [((0.0, 0.0), (1.0, 1.0), 0.08), ((0.5, 0.5), (2.0, 2.0), 0.05)])
    np.testing.assert_allclose(
        np.asarray(terrain.friction_at(t, jnp.array([[0.2, 0.2], [0.7, 0.7], [1.5, 1.5], [3, 3]]))),
        [0.08, 0.05, 0.05, 1.0],
        rtol=1e-6,
    )


def test_imu_readings_equal_mujoco_sensors():
    """The rollout skips MuJoCo's sensor stage; its readings from the state are the sensors'."""
    model = HYQ.mj_model()
    d = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    site = model.site("imu")
    assert np.allclose(site.pos, 0.0) and np.allclose(site.quat, [1, 0, 0, 0])
    assert model.site_bodyid[site.id] == model.body("trunk").id
    gyro_adr, acc_adr = model.sensor("imu_gyro").adr[0], model.sensor("imu_acc").adr[0]
    tau_adr = model.sensor("lf_haa_torque").adr[0]
    for _ in range(20):
        yaw = jnp.float32(rng.uniform(-3, 3))
        d.qpos[:] = np.asarray(simulate.initial_qpos(HYQ, jnp.zeros(2), yaw))
        d.qpos[3:7] += rng.normal(scale=0.05, size=4)
        d.qpos[3:7] /= np.linalg.norm(d.qpos[3:7])
        d.qpos[7:] += rng.normal(scale=0.1, size=12)
        d.qvel[:] = rng.normal(scale=0.5, size=18)
        d.ctrl[:] = rng.normal(scale=50, size=12)
        mujoco.mj_forward(model, d)
        assert d.ncon > 0
        gyro, acc = simulate.imu_readings(
            HYQ, jnp.asarray(d.qpos[3:7]), jnp.asarray(d.qvel[3:6]), jnp.asarray(d.qacc[:3])
        )
        np.testing.assert_allclose(gyro, d.sensordata[gyro_adr : gyro_adr + 3], atol=1e-5)
        np.testing.assert_allclose(acc, d.sensordata[acc_adr : acc_adr + 3], atol=1e-4)
        np.testing.assert_allclose(d.actuator_force, d.sensordata[tau_adr : tau_adr + 12])
    mx = simulate.make_model(HYQ, model)
    assert mx.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR
    assert not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR  # left as it was


def test_mjx_matches_c_mujoco_first_100ms(mx):
    """Same initial state and torques: MJX (float32) and C MuJoCo agree for 100 ms."""
    params = scenarios.uniform_ground(HYQ, "trot", 0.3, 0.9, n=BATCH)
    keys = scenarios.sim_keys(1, np.arange(BATCH))
    n = 2 * CHUNK  # 0.5 s; compare the first 100 ms
    out = simulate.simulate_batch(HYQ, mx, params, keys, n, chunk_steps=CHUNK)
    model = HYQ.mj_model()
    d = mujoco.MjData(model)
    d.qpos[:] = np.asarray(simulate.initial_qpos(HYQ, jnp.zeros(2), jnp.float32(0.0)))
    feet = [model.geom(g).id for g in HYQ.foot_geoms]
    errs = []
    for k in range(100):
        model.geom_friction[feet, 0] = out["foot_mu"][0, k]
        q_mjx = np.concatenate([out["base_pos_w"][0, k], out["base_quat_w"][0, k], out["q"][0, k]])
        errs.append(np.abs(q_mjx - d.qpos).max())
        d.ctrl[:] = out["tau"][0, k]  # ideal sensors: measured = applied torque
        mujoco.mj_step(model, d)
    errs = np.asarray(errs)
    assert errs[:10].max() < 1e-5, errs[:10]
    assert errs.max() < 1e-3, errs.max()


@pytest.mark.slow
def test_label_statistics_match_c_mujoco_closed_loop(batch_run):
    """crawl-one closed-loop in C MuJoCo gives the same label statistics as MJX."""
    params, out = batch_run
    c = _csim.closed_loop(_csim.unbatch(params, 0), N_STEPS)
    contact_c = c["contact_force_n"] > 10.0
    slip_c = contact_c & (np.linalg.norm(c["foot_vel_w"][..., :2], axis=-1) > 0.05)
    contact_m = out["contact_true"][0]
    slip_m = out["slip_label"][0]
    print("contact C", contact_c[START:].mean(0), "MJX", contact_m[START:].mean(0))
    print("slip C", slip_c[START:].mean(0), "MJX", slip_m[START:].mean(0))
    np.testing.assert_allclose(contact_c[START:].mean(0), contact_m[START:].mean(0), atol=0.03)
    lf_c, lf_m = slip_c[START:, 0].mean(), slip_m[START:, 0].mean()
    assert abs(lf_c - lf_m) < 0.3 * max(lf_c, lf_m), (lf_c, lf_m)
    assert slip_c[START:, 1:].sum() <= 0.05 * slip_c[START:].sum()


@pytest.mark.slow
def test_foot_friction_equals_real_tiled_patches():
    """Per-foot friction on one plane == C MuJoCo with real flush tiles (pull test).

    The robot stands with LF on an ice tile; a lateral push slides LF. Contact
    forces and foot motion agree between the simulator's mechanism (plane, foot
    friction from the patch map) and a model whose ground is tiled boxes.
    """
    lf = np.asarray(gait.nominal_feet_b(HYQ))[0]
    i, j = _csim.tile_index(lf[0], lf[1])
    lo = (-4.0 + i * 0.25, -4.0 + j * 0.25)
    t = terrain.with_patches(1.0, [(lo, (lo[0] + 0.25, lo[1] + 0.25), 0.08)])
    params = simulate.RolloutParams(
        gait=gait.default_params(HYQ, "crawl", 0.0),
        ctrl=controller.default_params(HYQ),
        terrain=t,
        noise=sensors.ideal(),
        init_xy_w=jnp.zeros(2, jnp.float32),
        init_yaw=jnp.float32(0.0),
    )
    n = 400
    push = (100, 300, np.array([0.0, 120.0, 0.0]))
    plane = _csim.closed_loop(params, n, push=push)
    tiled = _csim.closed_loop(
        params, n, model=_csim.tiled_model(1.0, {(i, j)}), set_foot_friction=False, push=push
    )
    # compare while LF's contact lies inside its tile: a foot across a tile
    # edge touches two boxes, which the plane cannot represent. The sphere
    # (r 21.75 mm, ~0.5 mm deep) touches within sqrt(2 r d) ~ 5 mm of its
    # centre; keep 10 mm from the edges.
    margin = 0.01
    xy = plane["foot_pos_w"][:, 0, :2]
    inside = np.all((xy > np.asarray(lo) + margin) & (xy < np.asarray(lo) + 0.25 - margin), -1)
    k = int(np.argmin(inside)) if not inside.all() else n
    assert k > 340, k
    # the push (steps 100-300) and the slide it causes; later, the compliant
    # stance legs let the two closed loops drift apart (touchdown timing)
    k = 340
    assert np.all(plane["foot_mu"][:k, 0] == np.float32(0.08))
    np.testing.assert_allclose(plane["contact_force_n"][:k], tiled["contact_force_n"][:k], atol=5.0)
    np.testing.assert_allclose(plane["qpos"][:k], tiled["qpos"][:k], atol=2e-3)
    lf_speed = np.linalg.norm(plane["foot_vel_w"][:, 0, :2], axis=-1)
    assert lf_speed[150:300].max() > 0.05  # LF really slides on the ice tile
    assert np.linalg.norm(plane["foot_vel_w"][150:300, 1:, :2], axis=-1).max() < 0.05


def test_dataset_same_seed_same_arrays_and_resume(tmp_path, mx):
    """generate_dataset: deterministic, padded last batch, resumes after interruption."""
    kw = dict(scenario="random", rollouts=5, seconds=0.5, seed=3, batch=BATCH, chunk_steps=CHUNK)
    a = generate.generate_dataset(tmp_path / "a", **kw)
    assert a["complete"] and a["counts"]["rollouts"] == 5 and len(a["chunks"]) == 2
    first = dataset.load_rollouts(tmp_path / "a")
    assert first["q"].shape == (5, 500, 12)
    np.testing.assert_array_equal(first["rollout_index"], np.arange(5))
    # the default record: what the readers use, plus the per-rollout keys
    expected = sorted(generate.RECORD_DEFAULT + ("t", "valid", "rollout_index", "gait"))
    assert a["keys"] == expected  # stored; a reader adds the feet (data.DERIVED)
    assert sorted(first) == sorted(expected + list(dataset.DERIVED))
    assert a["config"]["record"] == list(generate.record_fields("default"))
    assert a["config"]["physics"]["iterations"] == HYQ.mj_model().opt.iterations
    # the gait of each rollout is recorded, not guessed
    params = scenarios.rollout_params(HYQ, "random", 3, np.arange(5), seconds=0.5)
    gaits = np.where(np.asarray(params.gait.gait) == gait.TROT, "trot", "crawl")
    assert first["gait"].dtype == np.dtype("<U5")
    np.testing.assert_array_equal(first["gait"], gaits)
    # interrupt: drop the second chunk and mark the run incomplete, then resume
    (tmp_path / "a" / dataset.chunk_name(1)).unlink()
    generate.generate_dataset(tmp_path / "a", **kw)
    again = dataset.load_rollouts(tmp_path / "a")
    for k in first:
        np.testing.assert_array_equal(first[k], again[k], err_msg=k)
    # rollout i depends only on (seed, i), not on the other rollouts in its batch
    generate.generate_dataset(tmp_path / "b", **{**kw, "rollouts": 3})
    fewer = dataset.load_rollouts(tmp_path / "b")
    for k in ("q", "slip_label", "foot_mu", "tau", "gait"):
        np.testing.assert_array_equal(fewer[k], first[k][:3], err_msg=k)
    # --compress and --deterministic: the same arrays; compressed chunks, reproducible bytes
    job = generate.SimJob.make(**kw, compress=True, deterministic=True)
    for name in ("c", "d"):
        m = generate.write_job(job, tmp_path / name)
        assert m["compression"] == "deflate" and m["config"]["deterministic"]
    for k, v in dataset.load_rollouts(tmp_path / "c").items():
        np.testing.assert_array_equal(v, first[k], err_msg=k)
    chunk = dataset.chunk_name(0)
    assert (tmp_path / "c" / chunk).stat().st_size < 0.9 * (tmp_path / "a" / chunk).stat().st_size
    assert (tmp_path / "c" / chunk).read_bytes() == (tmp_path / "d" / chunk).read_bytes()
    manifest = dataset.load_manifest(tmp_path / "a")
    assert manifest["labels"]["v_slip"] == 0.05 and manifest["seed"] == 3
    assert "compression" not in manifest and "deterministic" not in manifest["config"]
    assert "jax" in manifest["versions"] and manifest["device"]["backend"] == "cpu"
    assert not list((tmp_path / "a").glob("*.tmp"))
    # in memory: the same arrays as the directory, without writing one
    mem = generate.simulate_scenario(**kw)
    assert sorted(mem.arrays) == expected and mem.manifest["in_memory"]
    first = {k: v for k, v in first.items() if k not in dataset.DERIVED}
    assert mem.manifest["counts"] == manifest["counts"]
    for k in first:
        np.testing.assert_array_equal(mem.arrays[k], first[k], err_msg=k)
    # ... and with out_dir it writes the dataset too (here: resumes the complete one)
    both = generate.simulate_scenario(**kw, out_dir=tmp_path / "a")
    for k in first:
        np.testing.assert_array_equal(both.arrays[k], first[k], err_msg=k)


def test_record_all_keeps_every_field_and_the_same_rollouts(tmp_path, mx):
    kw = dict(scenario="random", rollouts=4, seconds=0.5, seed=3, batch=BATCH, chunk_steps=CHUNK)
    full = generate.simulate_scenario(**kw, record="all").arrays
    assert set(simulate.RECORD_FIELDS) < set(full)
    mem = generate.simulate_scenario(**kw)
    default = mem.arrays
    for k in default:
        np.testing.assert_array_equal(default[k], full[k], err_msg=k)
    # the default record leaves out the feet in B; a reader derives them from q and qd, the
    # same float32 numbers the simulator records (data.DERIVED)
    assert not set(dataset.DERIVED) & set(default)
    feet = dataset.load_rollouts(mem, list(dataset.DERIVED))
    for k in dataset.DERIVED:
        np.testing.assert_array_equal(feet[k], full[k], err_msg=k)
    assert "q" not in feet  # read to derive them, not returned
    with pytest.raises(InputError, match="--record.*'nope'"):
        generate.record_fields("q,nope")
    assert generate.record_fields("tau, q") == ("q", "tau")


def test_validity_without_base_pos_w(batch_run, mx):
    """The fallen/diverged check needs no recorded trunk position."""
    params, out = batch_run
    keys = scenarios.sim_keys(0, np.arange(BATCH))
    few = simulate.simulate_batch(
        HYQ, mx, params, keys, N_STEPS, chunk_steps=CHUNK, fields=generate.RECORD_DEFAULT
    )
    assert "base_pos_w" not in few
    np.testing.assert_array_equal(few["valid"], out["valid"])
    assert not few["valid"][3]  # the collapse


def test_dataset_refuses_other_run_in_same_dir(tmp_path, mx):
    kw = dict(scenario="random", rollouts=1, seconds=0.25, seed=0, batch=BATCH, chunk_steps=CHUNK)
    generate.generate_dataset(tmp_path, **kw)
    with pytest.raises(InputError, match="different dataset"):
        generate.generate_dataset(tmp_path, **{**kw, "seed": 1})
    # another --batch would lay rollouts out differently: refused before any compile
    with pytest.raises(InputError, match="different dataset"):
        generate.generate_dataset(tmp_path, **{**kw, "batch": 2 * BATCH})
    # another record set would mix layouts: refused
    with pytest.raises(InputError, match="different dataset"):
        generate.generate_dataset(tmp_path, **{**kw, "record": "all"})


def test_cli_tune_simulates_in_process(tmp_path, capsys):
    """``jaxslip tune --simulate``: no dataset read; ``--save-data`` writes one."""
    out = tmp_path / "tuned.json"
    argv = ["tune", "--simulate", "random", "--rollouts", "4", "--seconds", "0.5",
            "--sim-seed", "3", "--sim-batch", "4", "--steps", "2", "--eval-every", "1",
            "--contact", "true", "--out", str(out), "--save-data", str(tmp_path / "d")]  # fmt: skip
    assert cli.main(argv) == 0
    assert "time: simulate " in capsys.readouterr().out  # then the tune stages
    cfg = __import__("json").loads(out.read_text())
    assert cfg["provenance"]["data"]["scenario"] == "random"
    assert dataset.load_manifest(tmp_path / "d")["complete"]
    # evaluate and sweep --simulate: the same rollouts reduced on the device, the same results
    sim = ["--simulate", "random", "--rollouts", "4", "--seconds", "0.5", "--sim-seed", "3",
           "--sim-batch", "4"]  # fmt: skip
    for src, name in ((sim, "sim"), (["--data", str(tmp_path / "d")], "data")):
        assert cli.main(["evaluate", "--config", str(out), *src, "--contact", "true",
                         "--json", str(tmp_path / f"{name}.json")]) == 0  # fmt: skip
        assert cli.main(["sweep", *src, "--out", str(tmp_path / f"sweep_{name}"), "--margin",
                         "0.1,0.3", "--contact", "true"]) == 0  # fmt: skip
    read = lambda f: __import__("json").loads((tmp_path / f).read_text())  # noqa: E731
    a, b = read("sim.json"), read("data.json")
    assert a["data"].startswith("<hyq random simulated on the device") and a["n_rollouts"] == 4
    assert {k: v for k, v in a.items() if k != "data"} == {k: v for k, v in b.items()
                                                            if k != "data"}  # fmt: skip
    csv = [(tmp_path / f"sweep_{n}" / "results.csv").read_text() for n in ("sim", "data")]
    assert csv[0] == csv[1]
    with pytest.raises(SystemExit) as err:  # --simulate and --data exclude each other
        cli.main(["tune", "--simulate", "random", "--data", "x", "--out", str(out)])
    assert err.value.code == 2
