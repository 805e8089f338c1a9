"""On the robot (issue 20): logs with only what a robot publishes, a runtime without MuJoCo.

* the estimator on a log of measured joints + IMU gives the flags it gives with
  the desired states present too;
* ``jaxslip detect`` on joint-level NPZ and CSV logs, ``load_config`` and
  ``StreamingDetector`` run with ``mujoco`` and ``mujoco.mjx`` blocked;
* a ``/joint_states`` + ``/imu`` ROS2 bag runs through ``jaxslip detect``;
* a config is applied only to logs and datasets of its robot (SPEC §13).
"""

import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from test_logs import write_bag, write_csv

from jaxslip import cli, robots
from jaxslip.detect import core, estimator, runtime

FROZEN = pathlib.Path(__file__).resolve().parent / "frozen" / "sim_dataset"
HYQ = robots.load("hyq")
MEASURED = ("t", "q", "qd", "tau", "imu_gyro_b", "imu_acc_b", "gravity_b")
N = 1000


@pytest.fixture(scope="module")
def rollout():
    """One stored HyQ rollout (4 s, with slips), as a robot would log it."""
    with np.load(FROZEN / "chunk_00000.npz") as npz:
        d = {k: npz[k] for k in npz.files}
    i = int(np.argmax(d["slip_label"].sum((1, 2))))
    # the second around the rollout's first slip: one length for every test (one compile)
    k0 = max(0, int(np.argmax(d["slip_label"][i].any(-1))) - 300)
    rows = slice(k0, k0 + N)
    log = {k: np.asarray(d[k][i, rows], np.float64) for k in MEASURED if k != "t"}
    log["t"] = d["t"][rows].astype(np.float64)
    log["foot_pos_des_b"] = d["foot_pos_des_b"][i, rows].astype(np.float64)
    log["foot_vel_des_b"] = d["foot_vel_des_b"][i, rows].astype(np.float64)
    return log


@pytest.fixture(scope="module")
def config_path(tmp_path_factory):
    params = core.make_params(estimator.DETECTOR, threshold_mps=0.05, min_duration_s=0.002)
    cfg = runtime.make_config(estimator.DETECTOR, params, 50.0, {"test": True}, HYQ)
    path = tmp_path_factory.mktemp("cfg") / "estimator.json"
    runtime.save_config(cfg, path)
    return path


def _flags(path, config_path, tmp_path, *extra):
    out = tmp_path / f"{pathlib.Path(path).stem}_flags.npz"
    assert cli.main(["detect", "--config", str(config_path), str(path), "--out", str(out),
                     *extra]) == 0  # fmt: skip
    return np.load(out)["slip"]


def test_measured_joints_and_imu_alone_give_the_same_flags(rollout, config_path, tmp_path):
    measured = {k: rollout[k] for k in MEASURED}
    np.savez(tmp_path / "measured.npz", **measured)
    np.savez(tmp_path / "full.npz", **rollout)
    a = _flags(tmp_path / "measured.npz", config_path, tmp_path)
    b = _flags(tmp_path / "full.npz", config_path, tmp_path)
    np.testing.assert_array_equal(a, b)
    assert a.any()  # the rollout's slips are flagged


BLOCK = """
import sys, importlib.abc
class _Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] == "mujoco":
            raise ImportError("mujoco is blocked in this test: " + name)
sys.meta_path.insert(0, _Block())
"""


def test_runtime_runs_with_mujoco_blocked(rollout, config_path, tmp_path):
    """joint-level NPZ and CSV through ``jaxslip detect``; load_config; StreamingDetector."""
    measured = {k: rollout[k] for k in MEASURED}
    np.savez(tmp_path / "j.npz", **measured)
    write_csv(tmp_path / "j.csv", measured)
    script = (
        BLOCK
        + f"""
import numpy as np
from jaxslip import cli, logs
from jaxslip.detect import runtime
for log in ({str(tmp_path / "j.npz")!r}, {str(tmp_path / "j.csv")!r}):
    rc = cli.main(["detect", "--config", {str(config_path)!r}, log, "--out", log + ".out.npz"])
    assert rc == 0, rc
cfg = runtime.load_config({str(config_path)!r})
log = logs.read_log({str(tmp_path / "j.npz")!r}, robot=cfg.robot)
det = runtime.StreamingDetector(cfg)
keys = ("t", "contact", *cfg.det.inputs)
stream = np.array([det.step({{k: log[k][i] for k in keys}}) for i in range(len(log["t"]))])
batch = np.load({str(tmp_path / "j.npz")!r} + ".out.npz")["slip"]
assert (stream == batch).all()
assert not [m for m in sys.modules if m.split(".")[0] == "mujoco"]
print("ok")
"""
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().endswith("ok")
    npz = np.load(str(tmp_path / "j.npz") + ".out.npz")["slip"]
    csv = np.load(str(tmp_path / "j.csv") + ".out.npz")["slip"]
    np.testing.assert_array_equal(npz, csv)


def test_ros2_bag_with_joint_states_and_imu_only(rollout, config_path, tmp_path, capsys):
    n = N
    raw = {k: rollout[k][:n] for k in ("t", "q", "qd", "tau")}
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))  # level: an attitude estimate of (1, 0, 0, 0)
    imu = ("/imu", rollout["imu_gyro_b"][:n], rollout["imu_acc_b"][:n], quat)
    bag = write_bag(tmp_path / "robot_bag", raw, imu=imu, desired=False)
    flags = _flags(bag, config_path, tmp_path)
    assert flags.shape == (n, 4)
    out = capsys.readouterr().out
    assert "/joint_states_des: not in the bag" in out and "estimated from the joint torques" in out


def test_a_config_refuses_logs_of_another_robot(rollout, config_path, tmp_path, capsys):
    np.savez(tmp_path / "go1.npz", **{k: rollout[k] for k in MEASURED}, robot="go1")
    out = tmp_path / "o.npz"
    args = ["detect", "--config", str(config_path), str(tmp_path / "go1.npz"), "--out", str(out)]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert "robot" in err and "'go1'" in err and "'hyq'" in err and err.count("\n") == 1
    assert not out.exists()
    assert cli.main(args + ["--allow-robot-mismatch"]) == 0


def test_a_config_refuses_datasets_of_another_robot(config_path, tmp_path):
    from _tune_data import write_dataset

    from jaxslip.errors import InputError
    from jaxslip.tune import pipeline

    write_dataset(tmp_path / "go1_data", rollouts=4, samples=400, robot=robots.load("go1"))
    with pytest.raises(InputError, match="robot 'go1'") as err:
        pipeline.evaluate_dataset(
            str(config_path), str(tmp_path / "go1_data"), contact_source="true"
        )
    assert err.value.field == "robot"
    out = pipeline.evaluate_dataset(str(config_path), str(tmp_path / "go1_data"),
                                    contact_source="true", allow_robot_mismatch=True)  # fmt: skip
    assert out["robot"]["name"] == "go1"


def test_config_records_its_robot(config_path):
    obj = json.loads(pathlib.Path(config_path).read_text())
    assert obj["robot"]["name"] == "hyq" and obj["robot"]["digest"] == HYQ.digest
    assert len(obj["robot"]["joint_names"]) == 12
    assert runtime.load_config(config_path).robot == HYQ
