import numpy as np
import pytest
from _detect_data import synthetic_log

from jaxslip import logs, robots
from jaxslip.errors import InputError

HYQ = robots.load("hyq")

N = 60


@pytest.fixture(scope="module")
def foot_log():
    log = synthetic_log(np.random.default_rng(5), n=N, slip=(20, 40))
    del log["label"]
    return log


def joint_log(rng, with_contact=False):
    q = HYQ.q_nominal + rng.normal(0, 0.05, (N, 12))
    out = {
        "t": np.arange(N) * 1e-3,
        "q": q,
        "qd": rng.normal(0, 0.3, (N, 12)),
        "q_des": q + rng.normal(0, 0.01, (N, 12)),
        "qd_des": rng.normal(0, 0.3, (N, 12)),
        "tau": rng.normal(0, 40.0, (N, 12)),
    }
    if with_contact:
        out["contact"] = rng.random((N, 4)) > 0.5
    return out


def test_npz_foot_level_round_trip(tmp_path, foot_log):
    np.savez(tmp_path / "log.npz", **foot_log)
    got = logs.read_log(tmp_path / "log.npz")
    for key, value in foot_log.items():
        np.testing.assert_array_equal(got[key], value)
    assert got["contact"].dtype == bool


def test_npz_joint_level_uses_kinematics_and_estimates_contact(tmp_path, rng):
    import jax

    from jaxslip.model import contact, kinematics

    raw = joint_log(rng)
    np.savez(tmp_path / "j.npz", **raw)
    notes = []
    got = logs.read_log(tmp_path / "j.npz", contact_f_min=30.0, notes=notes)
    with jax.enable_x64(True):
        pos = jax.jit(kinematics.foot_positions, static_argnums=0)(HYQ, raw["q"])
        np.testing.assert_allclose(got["foot_pos_b"], pos, rtol=1e-12)
        vel = jax.jit(kinematics.foot_velocities, static_argnums=0)(
            HYQ, raw["q_des"], raw["qd_des"]
        )
        np.testing.assert_allclose(got["foot_vel_des_b"], vel, rtol=1e-12, atol=1e-12)
        force, alpha = contact.estimate_contact(HYQ, raw["q"], raw["qd"], raw["tau"], None, 30.0)
    assert any("estimated from the joint torques" in n for n in notes)
    np.testing.assert_array_equal(got["contact"], alpha)
    np.testing.assert_allclose(got["grf_b"], force, rtol=1e-9, atol=1e-9)
    assert got["contact"].any() and not got["contact"].all()


def _bad_cases(foot_log, rng):
    t_back = foot_log["t"].copy()
    t_back[10] = t_back[9]
    nan = foot_log["foot_vel_b"].copy()
    nan[3, 1, 2] = np.nan
    inf = foot_log["foot_pos_b"].copy()
    inf[0, 0, 0] = np.inf
    no_contact = {k: v for k, v in foot_log.items() if k != "contact"}
    return {
        "missing t": ({k: v for k, v in foot_log.items() if k != "t"}, "t"),
        "wrong shape": ({**foot_log, "foot_pos_b": foot_log["foot_pos_b"][:, :3]}, "foot_pos_b"),
        "nan": ({**foot_log, "foot_vel_b": nan}, "foot_vel_b"),
        "inf": ({**foot_log, "foot_pos_b": inf}, "foot_pos_b"),
        "t not increasing": ({**foot_log, "t": t_back}, "t"),
        "t 2-d": ({**foot_log, "t": foot_log["t"][:, None]}, "t"),
        "contact not boolean": ({**foot_log, "contact": foot_log["contact"] * 2}, "contact"),
        "strings": ({**foot_log, "contact": np.array(["a"] * N)}, "contact"),
        "robot not a name": ({**foot_log, "robot": np.zeros(3)}, "robot"),
        "no contact, bad tau": (
            {
                **no_contact,
                "q": np.zeros((N, 12)),
                "qd": np.zeros((N, 12)),
                "tau": np.zeros((N, 11)),
            },
            "tau",
        ),
    }


@pytest.mark.parametrize(
    "case",
    ["missing t", "wrong shape", "nan", "inf", "t not increasing", "t 2-d"]
    + ["contact not boolean", "strings", "robot not a name", "no contact, bad tau"],
)
def test_npz_bad_inputs(tmp_path, foot_log, rng, case):
    raw, field = _bad_cases(foot_log, rng)[case]
    path = tmp_path / "bad.npz"
    np.savez(path, **raw)
    with pytest.raises(InputError) as err:
        logs.read_log(path)
    assert err.value.source == str(path) and err.value.field == field


@pytest.mark.parametrize(
    "drop, key",
    [
        (("foot_vel_b",), "foot_vel_b"),
        (("contact",), "contact"),
        (("foot_pos_des_b",), "foot_pos_des_b"),
    ],
)
def test_a_log_delivers_what_it_has_and_the_detector_names_what_it_lacks(
    tmp_path, foot_log, drop, key
):
    """Inputs by need (issue 20): reading never asks for what no detector reads."""
    from jaxslip.detect import core, registry

    path = tmp_path / "partial.npz"
    np.savez(path, **{k: v for k, v in foot_log.items() if k not in drop})
    got = logs.read_log(path)
    assert key not in got
    with pytest.raises(InputError) as err:
        core.check_inputs(registry.get("thesis"), got, str(path))
    assert err.value.field == key and "thesis" in err.value.problem


def test_joint_angles_alone_give_foot_positions(tmp_path, rng):
    raw = joint_log(rng)
    np.savez(tmp_path / "q.npz", t=raw["t"], q=raw["q"])
    got = logs.read_log(tmp_path / "q.npz")
    assert "foot_pos_b" in got and "foot_vel_b" not in got and "contact" not in got


@pytest.mark.parametrize("content", [b"", b"not a zip at all", b"PK\x03\x04broken"])
def test_unreadable_npz(tmp_path, content):
    path = tmp_path / "x.npz"
    path.write_bytes(content)
    with pytest.raises(InputError, match="cannot read|not an NPZ file"):
        logs.read_log(path)


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        logs.read_log(tmp_path / "nope.npz")
    (tmp_path / "log.txt").write_text("x")
    with pytest.raises(InputError, match="unknown log format"):
        logs.read_log(tmp_path / "log.txt")


def write_csv(path, log, drop=(), edit=None):
    names, cols = [], []
    for key, value in log.items():
        for j, name in enumerate(logs.csv_columns(key)):
            if name in drop:
                continue
            names.append(name)
            cols.append(value.reshape(len(log["t"]), -1)[:, j] if key != "t" else value)
    n = len(log["t"])
    lines = [",".join(names)] + [",".join(repr(float(c[k])) for c in cols) for k in range(n)]
    if edit:
        lines = edit(lines)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_csv_round_trip(tmp_path, foot_log):
    got = logs.read_log(write_csv(tmp_path / "log.csv", foot_log))
    for key, value in foot_log.items():
        np.testing.assert_array_equal(got[key], value)


def test_csv_joint_level(tmp_path, rng):
    raw = joint_log(rng, with_contact=True)
    got = logs.read_log(write_csv(tmp_path / "j.csv", raw))
    np.testing.assert_array_equal(got["contact"], raw["contact"])
    assert got["foot_pos_b"].shape == (N, 4, 3)


def test_csv_bad_inputs(tmp_path, foot_log):
    with pytest.raises(InputError) as err:
        logs.read_log(write_csv(tmp_path / "a.csv", foot_log, drop=("foot_vel_b_RH_z",)))
    assert err.value.field == "foot_vel_b_RH_z"

    def garble(lines):
        lines[3] = lines[3].replace(lines[3].split(",")[2], "abc", 1)
        return lines

    with pytest.raises(InputError, match="not a number in row 4"):
        logs.read_log(write_csv(tmp_path / "b.csv", foot_log, edit=garble))

    def blank(lines):
        cells = lines[5].split(",")
        cells[1] = ""
        lines[5] = ",".join(cells)
        return lines

    with pytest.raises(InputError, match="foot_pos_b_LF_x: an empty cell in row 6"):
        logs.read_log(write_csv(tmp_path / "c.csv", foot_log, edit=blank))
    with pytest.raises(InputError, match="cells"):
        logs.read_log(write_csv(tmp_path / "d.csv", foot_log, edit=lambda ls: ls + ["1,2"]))
    (tmp_path / "e.csv").write_bytes(b"")
    with pytest.raises(InputError, match="empty"):
        logs.read_log(tmp_path / "e.csv")


def write_bag(
    path, raw, ros1=False, topics=("/joint_states", "/joint_states_des"), shuffle=None, imu=None,
    names=None, desired=True,
):  # fmt: skip
    """Writes raw's joint arrays as sensor_msgs/JointState topics with rosbags.

    ``imu``: optional (topic, gyro (T, 3), acc (T, 3), quat_wxyz (T, 4)) written as
    sensor_msgs/Imu at the same stamps; ``names``: the joint names (default HyQ's);
    ``desired``: also write the desired joint states (the second topic).
    """
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    js, header, stamp = (
        store.types[n]
        for n in (
            "sensor_msgs/msg/JointState",
            "std_msgs/msg/Header",
            "builtin_interfaces/msg/Time",
        )
    )
    names = list(HYQ.joint_names) if names is None else list(names)
    topics = topics if desired else topics[:1]
    order = np.arange(12) if shuffle is None else shuffle
    if ros1:
        from rosbags.rosbag1 import Writer

        writer, serialize = Writer(path), store.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        writer, serialize = Writer(path, version=8), store.serialize_cdr
    with writer:
        conns = [writer.add_connection(tp, js.__msgtype__, typestore=store) for tp in topics]
        if imu is not None:
            imu_t = store.types["sensor_msgs/msg/Imu"]
            vec, q_t = store.types["geometry_msgs/msg/Vector3"], store.types[
                "geometry_msgs/msg/Quaternion"]  # fmt: skip
            imu_conn = writer.add_connection(imu[0], imu_t.__msgtype__, typestore=store)
        for k, t in enumerate(raw["t"]):
            sec = int(t // 1)
            hdr = header(stamp=stamp(sec=sec + 100, nanosec=int(round((t - sec) * 1e9))),
                         frame_id="", **({"seq": k} if ros1 else {}))  # fmt: skip
            fields = [("q", "qd", "tau"), ("q_des", "qd_des", None)][: len(conns)]
            for conn, (p, v, e) in zip(conns, fields, strict=True):
                msg = js(
                    header=hdr,
                    name=[names[i] for i in order],
                    position=raw[p][k][order],
                    velocity=raw[v][k][order],
                    effort=raw[e][k][order] if e else np.zeros(0),
                )
                writer.write(conn, int((t + 100) * 1e9), serialize(msg, js.__msgtype__))
            if imu is not None:
                _, g, a, q = (x[k] if hasattr(x, "shape") else x for x in imu)
                msg = imu_t(
                    header=hdr, orientation=q_t(x=q[1], y=q[2], z=q[3], w=q[0]),
                    orientation_covariance=np.zeros(9), angular_velocity=vec(*g),
                    angular_velocity_covariance=np.zeros(9), linear_acceleration=vec(*a),
                    linear_acceleration_covariance=np.zeros(9),
                )  # fmt: skip
                writer.write(imu_conn, int((t + 100) * 1e9), serialize(msg, imu_t.__msgtype__))
    return path


@pytest.mark.parametrize("ros1", [False, True])
def test_rosbag_round_trip(tmp_path, rng, ros1):
    raw = joint_log(rng)
    shuffle = rng.permutation(12)
    path = write_bag(tmp_path / ("log.bag" if ros1 else "log_ros2"), raw, ros1, shuffle=shuffle)
    got = logs.read_log(path)
    np.testing.assert_allclose(got["t"] - 100.0, raw["t"], atol=1e-6)
    for key in ("q", "qd", "tau", "q_des", "qd_des"):
        np.testing.assert_array_equal(got[key], raw[key])
    assert got["contact"].shape == (N, 4)


def test_rosbag_topics_are_configurable_and_checked(tmp_path, rng):
    raw = joint_log(rng)
    path = write_bag(tmp_path / "b", raw, topics=("/hyq/js", "/hyq/js_des"))
    with pytest.raises(InputError) as err:
        logs.read_log(path)
    assert err.value.field == "/joint_states"
    got = logs.read_log(path, topics=logs.RosTopics("/hyq/js", "/hyq/js_des"))
    np.testing.assert_array_equal(got["q"], raw["q"])


def test_rosbag_imu_topic(tmp_path, rng):
    raw = joint_log(rng)
    gyro, acc = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    roll = 0.3  # a tilted trunk: gravity in B is (0, -sin, -cos) of the roll
    quat = np.tile([np.cos(roll / 2), np.sin(roll / 2), 0.0, 0.0], (N, 1))
    path = write_bag(tmp_path / "imu_bag", raw, imu=("/hyq/imu", gyro, acc, quat))
    got = logs.read_log(path, topics=logs.RosTopics(imu="/hyq/imu"))
    np.testing.assert_allclose(got["imu_gyro_b"], gyro, atol=1e-12)
    np.testing.assert_allclose(got["imu_acc_b"], acc, atol=1e-12)
    np.testing.assert_allclose(got["base_quat_w"], quat, atol=1e-12)
    np.testing.assert_allclose(got["gravity_b"][0], [0.0, -np.sin(roll), -np.cos(roll)], atol=1e-12)
    # without the topic: no IMU keys, and a detector that needs them names the missing key
    plain = logs.read_log(path)
    assert "imu_gyro_b" not in plain and plain["contact"].shape == (N, 4)


def test_rosbag_without_desired_states_serves_the_estimator(tmp_path, rng):
    """/joint_states + /imu only (what many robots publish): no q_des, yet every sample kept."""
    from jaxslip.detect import core, registry

    raw = joint_log(rng)
    gyro, acc = rng.normal(size=(N, 3)), rng.normal(size=(N, 3)) + [0.0, 0.0, 9.81]
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (N, 1))
    path = write_bag(tmp_path / "plain", raw, imu=("/imu", gyro, acc, quat), desired=False)
    notes = []
    got = logs.read_log(path, notes=notes)
    assert len(got["t"]) == N and "q_des" not in got and "foot_pos_des_b" not in got
    assert any("/joint_states_des" in n for n in notes)
    core.check_inputs(registry.get("estimator"), got, str(path))  # has all it needs
    with pytest.raises(InputError, match="foot_pos_des_b"):
        core.check_inputs(registry.get("thesis"), got, str(path))


def test_gravity_from_the_accelerometer_without_an_attitude(tmp_path, rng):
    raw = joint_log(rng)
    roll = 0.2
    g_b = np.array([0.0, -np.sin(roll), -np.cos(roll)])
    acc = -9.81 * g_b + rng.normal(0.0, 0.05, (N, 3))  # standing still, tilted
    notes = []
    got = logs.normalize_log({**raw, "imu_acc_b": acc}, "log", notes=notes)
    assert any("accelerometer" in n for n in notes)
    np.testing.assert_allclose(got["gravity_b"][-1], g_b, atol=0.02)
    np.testing.assert_allclose(np.linalg.norm(got["gravity_b"], axis=-1), 1.0, atol=1e-12)


def test_rosbag_joint_names_through_the_robot_map(tmp_path, rng):
    """A Unitree bag (FR_hip_joint, ...) reads with Go1's map and is refused with HyQ's."""
    go1 = robots.load("go1")
    raw = joint_log(rng)
    raw["q"] = raw["q"] - HYQ.q_nominal + go1.q_nominal  # a Go1 pose (read with Go1's ranges)
    raw["tau"] = raw["tau"] / 4.0  # and its torques
    names = list(go1.joint_names)
    path = write_bag(tmp_path / "go1", raw, names=names, desired=False)
    got = logs.read_log(path, robot=go1)
    np.testing.assert_array_equal(got["q"], raw["q"])
    with pytest.raises(InputError, match="lf_haa_joint"):
        logs.read_log(path, robot=HYQ)
