"""The dynamic contact estimate (SPEC §3, issue 29): against true contact, soft vs hard, C++.

On the frozen HyQ rollouts (3 x 4 s, ``tests/frozen/sim_dataset``) the estimate from
the leg dynamics (q̈ from q̇, armature, damping, friction), foot height and
hysteresis must agree with the simulator's contact in swing and stance, far better
in swing than the quasi-static estimate of configs before 2026-12-23; its soft form
must tend to the hard one and have correct gradients; the exported C++ must give
the Python contact and flags.
"""

import subprocess

import _export_cpp_data as cpp_data
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxslip import logs, robot_check, robots
from jaxslip.detect import export_cpp, runtime
from jaxslip.model import contact
from jaxslip.tune import dataset

HYQ = robots.load("hyq")
PARAMS = contact.default_contact_params(HYQ)


@pytest.fixture(scope="module")
def frozen():
    with np.load(cpp_data.SIM_DATASET / "chunk_00000.npz") as d:
        return {k: d[k] for k in d.files}


@pytest.fixture(scope="module")
def estimated(frozen):
    """(N, T, 4) dynamic and quasi-static contact of the frozen rollouts, float64."""
    log = {k: frozen[k] for k in ("q", "qd", "tau", "gravity_b")} | {"t": frozen["t"]}
    with jax.enable_x64(True):
        log64 = {k: np.asarray(v, np.float64) for k, v in log.items()}
        dyn = np.asarray(jax.jit(lambda x: contact.estimate_log(HYQ, PARAMS, x)[0])(log64))
        old = np.asarray(jax.jit(lambda x: contact.estimate_log(HYQ, 50.0, x)[0])(log64))
    return dyn, old


def test_dynamic_contact_agrees_with_true_contact_in_swing_and_stance(frozen, estimated):
    dyn, old = estimated
    truth = frozen["contact_true"].astype(bool)
    stance, swing = robot_check.contact_agreement(dyn, truth)
    old_stance, old_swing = robot_check.contact_agreement(old, truth)
    assert stance >= 0.99 and swing >= 0.97, (stance, swing)
    assert swing >= old_swing and stance >= old_stance - 0.005, (old_stance, old_swing)
    gaits = dataset.rollout_factors(frozen)["gait"]  # trot, crawl, trot
    assert set(gaits) == {"crawl", "trot"}
    for gait in ("crawl", "trot"):  # issue 29's targets, per gait
        sel = gaits == gait
        s, w = robot_check.contact_agreement(dyn[sel], truth[sel])
        assert s >= 0.99 and w >= 0.97, (gait, s, w)
        old_s, old_w = robot_check.contact_agreement(old[sel], truth[sel])
        if gait == "trot":  # the swing leg's inertia read as ground force
            assert old_w < 0.9 < w, (old_w, w)


def test_quasi_static_path_is_unchanged(frozen):
    """A config without ``contact`` keeps the estimate it was tuned with: ||F|| > F_min."""
    q, qd, tau, g = (np.asarray(frozen[k][0, :300], np.float64)
                     for k in ("q", "qd", "tau", "gravity_b"))  # fmt: skip
    with jax.enable_x64(True):
        force, c = contact.estimate_contact(HYQ, q, qd, tau, g, 50.0)
        got, ratio = contact.estimate_log(HYQ, 50.0, {"t": frozen["t"][:300], "q": q, "qd": qd,
                                                     "tau": tau, "gravity_b": g})  # fmt: skip
    np.testing.assert_array_equal(got, c)
    np.testing.assert_allclose(ratio, np.linalg.norm(force, axis=-1) / 50.0, rtol=1e-15)


def _window(frozen, n=40, start=1200):
    return {k: jnp.asarray(frozen[k][0, start : start + n], jnp.float64)
            for k in ("q", "qd", "tau", "gravity_b")} | {
        "t": jnp.asarray(frozen["t"][start : start + n], jnp.float64)}  # fmt: skip


def test_soft_contact_tends_to_hard_and_has_correct_gradients(frozen):
    with jax.enable_x64(True):
        log = _window(frozen, n=400)
        hard = contact.dynamic_contact(HYQ, PARAMS, log)[0]
        for t in (1e-3, 1e-5):
            soft = contact.dynamic_contact(HYQ, PARAMS, log, temperature=t)[0]
            agree = np.mean((np.asarray(soft) > 0.5) == np.asarray(hard))
            assert agree >= (0.99 if t == 1e-3 else 0.999), (t, agree)
        short = _window(frozen)
        p64 = contact.ContactParams(*(jnp.asarray(v, jnp.float64) for v in PARAMS))

        def mean_contact(f_on, f_off, cutoff):
            p = p64._replace(f_on_n=f_on, f_off_n=f_off, cutoff_hz=cutoff)
            return jnp.mean(contact.dynamic_contact(HYQ, p, short, temperature=0.5)[0])

        check_grads(mean_contact, (p64.f_on_n, p64.f_off_n, p64.cutoff_hz), order=1,
                    modes=("rev",), atol=1e-6, rtol=1e-3)  # fmt: skip


def test_config_with_dynamic_contact_round_trips_and_is_validated(tmp_path):
    cfg = runtime.load_config("hyq")
    assert cfg.contact is not None and cfg.robot.joint_damping[0] == HYQ.joint_damping[0]
    obj = cfg.to_json()
    assert runtime.validate_config(obj, "x").contact == cfg.contact
    bad = {**obj, "contact": {**obj["contact"], "f_off_n": obj["contact"]["f_on_n"] * 2}}
    with pytest.raises(runtime.InputError, match="contact.f_off_n"):
        runtime.validate_config(bad, "x")
    no_joints = {**obj, "robot": {k: v for k, v in obj["robot"].items() if k != "joints"}}
    with pytest.raises(runtime.InputError, match="robot.joints"):
        runtime.validate_config(no_joints, "x")


@pytest.fixture(scope="module")
def cpp_exe(tmp_path_factory):
    """The shipped HyQ config (estimator + dynamic contact) as the exported C++ CSV driver."""
    root = tmp_path_factory.mktemp("cpp_dynamic")
    cfg = runtime.load_config("hyq")
    export_cpp.export(cfg, root, cfg.robot.chain)
    proc = cpp_data.compile_driver(root, root / "detect_csv")
    assert proc.communicate()[0] == "" and proc.returncode == 0
    return cfg, root / "detect_csv"


@pytest.mark.skipif(cpp_data.compiler() is None, reason="no C++ compiler on PATH")
@pytest.mark.parametrize("planned", [False, True])
def test_cpp_dynamic_contact_and_flags_equal_python(tmp_path, cpp_exe, frozen, planned):
    """C++ = Python, robot-only and with the planned stance (stance_planned_LEG columns)."""
    cfg, exe = cpp_exe
    log = cpp_data.sim_logs(samples=2000)["sim7_joints"]
    keys = cpp_data.CSV_KEYS
    if planned:
        i = list(frozen["rollout_index"]).index(7)
        log = {**log, "stance_planned": frozen["stance_planned"][i, :2000].astype(float)}
        keys = (*keys, "stance_planned")
    path = cpp_data.write_csv(tmp_path / "log.csv", log, keys)
    py = logs.read_log(path, robot=cfg.robot, contact_f_min=cfg.contact_model)
    assert ("stance_planned" in py) == planned
    if planned:  # the plan moves the estimate here (14 of 8000 leg-samples), so C++ must read it
        alone = logs.normalize_log(cpp_data.sim_logs(samples=2000)["sim7_joints"], "x",
                                   cfg.robot, cfg.contact_model)  # fmt: skip
        assert (alone["contact"] != py["contact"]).any()
    res = subprocess.run([str(exe), str(path), str(tmp_path / "out.csv"), "--signals"],
                         capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    with open(tmp_path / "out.csv") as f:
        names = f.readline().strip().split(",")
    tab = np.loadtxt(tmp_path / "out.csv", delimiter=",", skiprows=1, ndmin=2)
    cols = lambda p: tab[:, [names.index(f"{p}_{leg}") for leg in ("LF", "RF", "LH", "RH")]]  # noqa: E731
    np.testing.assert_array_equal(cols("contact").astype(bool), py["contact"])
    ratio = cols("grf_norm") / cfg.contact_f_min
    np.testing.assert_allclose(ratio, py["contact_force_ratio"], rtol=1e-9, atol=1e-9)
    assert py["contact"].any() and (~py["contact"]).any()
    flags = runtime.detect_log(py, cfg)["slip"]
    np.testing.assert_array_equal(cols("slip").astype(bool), flags)


def test_streaming_contact_and_detector_equal_the_batch_path():
    """Python's one-sample-at-a-time contact (and the detector on it) = the batch estimate."""
    cfg = runtime.load_config("hyq")
    log = logs.normalize_log(cpp_data.sim_logs(samples=600)["sim7_joints"], "sim7", cfg.robot,
                             cfg.contact_model)  # fmt: skip
    det = runtime.StreamingDetector(cfg)
    keys = ("t", "q", "qd", "tau", "gravity_b", "foot_pos_b", "foot_vel_b", "imu_gyro_b",
            "imu_acc_b")  # fmt: skip
    flags = np.zeros((600, 4), bool)
    for k in range(600):  # no "contact" in the samples: the stream estimates it
        flags[k] = det.step({key: log[key][k] for key in keys})
    batch = runtime.detect_log(log, cfg)["slip"]
    np.testing.assert_array_equal(flags, batch)
    est = contact_stream(cfg, log)
    np.testing.assert_array_equal(est, log["contact"])


def contact_stream(cfg, log):
    s = contact.StreamingContact(cfg.robot, cfg.contact)
    out = np.zeros(log["contact"].shape, bool)
    for k in range(out.shape[0]):
        out[k] = s.step({key: log[key][k] for key in ("t", "q", "qd", "tau", "gravity_b")})[0]
    return out
