"""Bad input, table-driven (issue 30): every case exits 2 with one line, and harms nothing.

Each case runs one ``jaxslip`` command in this process on a broken input (a
log, a bag, a config, a dataset, a flag, an output onto an input) and asserts:
exit status 2; stderr is one line ``jaxslip CMD: error: ...`` naming the file
(or option) and the field; no traceback; no output written; every input
byte-identical afterwards. Robot specs have their own table
(``test_robot_spec_values.py``), corrupt dataset chunks theirs
(``test_dataset_integrity.py``), random bytes and arrays the property tests
(``test_properties.py``).
"""

import hashlib
import json
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

from jaxslip import cli, configs
from jaxslip.detect import core, estimator, runtime

ROOT = pathlib.Path(__file__).resolve().parents[1]
FROZEN = ROOT / "tests" / "frozen" / "sim_dataset"
KEYS = ("q", "qd", "tau", "imu_gyro_b", "imu_acc_b")
N = 1500


def _base_log() -> dict:
    """1.5 s of a stored HyQ rollout as a robot logs it (measured joints, IMU, its name)."""
    with np.load(FROZEN / "chunk_00000.npz") as npz:
        log = {k: np.asarray(npz[k][0, 1000 : 1000 + N], np.float64) for k in KEYS}
        log["t"] = np.asarray(npz["t"][1000 : 1000 + N], np.float64)
    log["robot"] = np.asarray("hyq")
    return log


BASE = _base_log()


def _set(key, value):
    def edit(log):
        log[key] = value(log) if callable(value) else value
        return log

    return edit


def _scale(key, factor, rows=slice(None)):
    def edit(log):
        a = np.array(log[key])
        a[rows] = a[rows] * factor
        log[key] = a
        return log

    return edit


def _at(key, index, value):
    def edit(log):
        a = np.array(log[key], dtype=np.result_type(log[key], type(value)))
        a[index] = value
        log[key] = a
        return log

    return edit


def _drop(key):
    def edit(log):
        del log[key]
        return log

    return edit


# (id, edit of the base log, what the one line must name besides the file)
LOG_CASES = [
    ("t-missing", _drop("t"), "t: missing"),
    ("t-one-sample", lambda g: {k: v[:1] if v.ndim else v for k, v in g.items()}, "t:"),
    ("t-2d", _set("t", lambda g: g["t"][:, None]), "t:"),
    ("t-nan", _at("t", 7, np.nan), "t: NaN or inf at sample 7"),
    ("t-inf", _at("t", 0, np.inf), "t: NaN or inf"),
    ("t-decreasing", _set("t", lambda g: g["t"][::-1].copy()), "t: not strictly increasing"),
    ("t-repeated", _at("t", 5, BASE["t"][4]), "t: not strictly increasing at index 5"),
    ("t-milliseconds", _scale("t", 1e3), "t: median time step 1 s"),
    ("t-nanoseconds-float", _scale("t", 1e9), "looks like"),
    ("t-hours", _scale("t", 1 / 3600), "time stamps must be seconds"),
    ("t-integer-odd-unit", _set("t", lambda g: np.arange(N, dtype=np.int64) * 50), "t: integer"),
    ("t-integer-1hz-ns", _set("t", lambda g: np.arange(N, dtype=np.int64) * 10**9), "integer"),
    ("t-complex", _set("t", lambda g: g["t"] + 0j), "t: must be real numbers"),
    ("t-strings", _set("t", lambda g: g["t"].astype(str)), "t: must be numeric"),
    ("t-object", _set("t", lambda g: g["t"].astype(object)), "t:"),
    ("q-nan", _at("q", (9, 2), np.nan), "q: NaN or inf at sample 9, column q_LF_KFE"),
    ("q-inf", _at("q", (0, 0), -np.inf), "q: NaN or inf"),
    ("q-x1e6", _scale("q", 1e6), "q: sample 0"),
    ("q-degrees", _scale("q", 180 / np.pi), "q: sample"),
    ("q-one-sample-far", _at("q", (700, 4), 40.0), "q: sample 700"),
    ("q-complex", _set("q", lambda g: g["q"] * (1 + 1j)), "q: must be real numbers"),
    ("q-11-joints", _set("q", lambda g: g["q"][:, :11]), "q: must have shape"),
    ("q-transposed", _set("q", lambda g: g["q"].T.copy()), "q: must have shape"),
    ("q-short", _set("q", lambda g: g["q"][:-1]), "q: must have shape"),
    ("q-strings", _set("q", lambda g: g["q"].astype(str)), "q: must be numeric"),
    ("qd-x1e4", _scale("qd", 1e4), "qd: sample"),
    ("qd-nan", _at("qd", (3, 11), np.nan), "qd: NaN or inf at sample 3, column qd_RH_KFE"),
    ("tau-x1e12", _scale("tau", 1e12), "tau: sample"),
    ("tau-x10", _scale("tau", 10.0), "tau: sample"),
    ("tau-inf", _at("tau", (4, 1), np.inf), "tau: NaN or inf"),
    ("tau-complex", _set("tau", lambda g: g["tau"] + 1j), "tau: must be real numbers"),
    ("acc-x1e30", _scale("imu_acc_b", 1e30), "imu_acc_b: sample 0"),
    ("acc-x1e300", _scale("imu_acc_b", 1e300), "imu_acc_b: sample 0"),
    ("acc-one-spike", _at("imu_acc_b", (600, 2), 1e20), "imu_acc_b: sample 600"),
    ("acc-in-g-units-x1000", _scale("imu_acc_b", 1000.0), "imu_acc_b:"),
    ("acc-nan", _at("imu_acc_b", (2, 0), np.nan), "imu_acc_b: NaN or inf at sample 2, column"),
    ("acc-shape", _set("imu_acc_b", lambda g: g["imu_acc_b"][:, :2]), "imu_acc_b: must have"),
    ("gyro-x1e30", _scale("imu_gyro_b", 1e30), "imu_gyro_b: sample 0"),
    ("gyro-one-spike-1e20", _at("imu_gyro_b", (800, 1), 1e20), "imu_gyro_b: sample 800"),
    ("gyro-one-spike-1e200", _at("imu_gyro_b", (800, 1), 1e200), "imu_gyro_b: sample 800"),
    ("gyro-degrees-x1000", _scale("imu_gyro_b", 1000.0), "imu_gyro_b:"),
    ("gyro-complex", _set("imu_gyro_b", lambda g: g["imu_gyro_b"] * 1j), "imu_gyro_b: must be"),
    ("gravity-zero", _set("gravity_b", np.zeros((N, 3))), "gravity_b: must be non-zero"),
    ("gravity-nan", _set("gravity_b", np.full((N, 3), np.nan)), "gravity_b: NaN or inf"),
    ("quat-zero", _set("base_quat_w", np.zeros((N, 4))), "base_quat_w: must be non-zero"),
    ("contact-2", _set("contact", np.full((N, 4), 2.0)), "contact: must be boolean"),
    ("contact-shape", _set("contact", np.ones((N, 3))), "contact: must have shape"),
    ("planned-shape", _set("stance_planned", np.ones((N, 5))), "stance_planned: must have"),
    ("feet-x100", _set("foot_pos_b", np.full((N, 4, 3), 50.0)), "foot_pos_b: sample 0"),
    ("foot-vel-x1e6", _set("foot_vel_b", np.full((N, 4, 3), 1e6)), "foot_vel_b: sample 0"),
    ("robot-not-a-string", _set("robot", np.asarray(42)), "robot: must be the robot's name"),
    ("robot-other", _set("robot", np.asarray("go1")), "robot: the log is of robot 'go1'"),
    ("no-inputs-of-the-detector", lambda g: {"t": g["t"]}, "needs"),
]


def _snapshot(paths) -> dict:
    """sha256 of every file under ``paths`` (files or folders)."""
    out = {}
    for p in map(pathlib.Path, paths):
        for f in [p] if p.is_file() else sorted(x for x in p.rglob("*") if x.is_file()):
            out[str(f)] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def _refused(capsys, argv, inputs, outputs, *names):
    """Runs ``argv``; asserts exit 2, one error line naming ``names``, nothing harmed."""
    before = _snapshot(inputs)
    try:
        rc = cli.main([str(a) for a in argv])
    except SystemExit as stop:  # argparse: usage, then one error line
        rc = stop.code
    out, err = capsys.readouterr()
    line = err.strip().splitlines()[-1] if err.strip() else ""
    assert rc == 2, (rc, out[-2000:], err[-2000:])
    assert "Traceback" not in out + err, err
    assert line.startswith(f"jaxslip {argv[0]}: error: ") or line.startswith("jaxslip: error:") \
        or (argv[0] == "robot" and line.startswith("jaxslip robot: error: ")), line  # fmt: skip
    if not err.startswith("usage:"):
        assert err.count("\n") == 1, err
    for name in names:
        assert str(name) in line, (name, line)
    assert "np.float64" not in line, line
    assert _snapshot(inputs) == before, "an input changed"
    for o in outputs:
        assert not pathlib.Path(o).exists(), f"{o} was written"
    return line


@pytest.fixture()
def work(tmp_path):
    shutil.copytree(FROZEN, tmp_path / "data")
    shutil.copy(configs.resolve("hyq"), tmp_path / "cfg.json")
    return tmp_path


@pytest.mark.parametrize("case", LOG_CASES, ids=[c[0] for c in LOG_CASES])
def test_bad_log_npz(work, capsys, case):
    _, edit, expect = case
    log = edit({k: np.array(v) for k, v in BASE.items()})
    path = work / "log.npz"
    np.savez(path, **log)
    _refused(capsys, ["detect", "--config", work / "cfg.json", path, "--out", work / "o.npz"],
             [path, work / "cfg.json"], [work / "o.npz"], path, expect)  # fmt: skip


def test_base_log_passes(work, capsys):
    """The control: the unbroken log runs (so the cases above fail for their break alone)."""
    np.savez(work / "log.npz", **BASE)
    assert cli.main(["detect", "--config", str(work / "cfg.json"), str(work / "log.npz"),
                     "--out", str(work / "o.npz")]) == 0  # fmt: skip
    ints = dict(BASE, t=np.round(BASE["t"] * 1e9).astype(np.int64))  # ns stamps: converted
    np.savez(work / "ns.npz", **ints)
    assert cli.main(["detect", "--config", str(work / "cfg.json"), str(work / "ns.npz"),
                     "--out", str(work / "ns_o.npz")]) == 0  # fmt: skip
    assert "integer time stamps read as ns" in capsys.readouterr().out
    np.testing.assert_array_equal(np.load(work / "o.npz")["slip"],
                                  np.load(work / "ns_o.npz")["slip"])  # fmt: skip


FILE_CASES = [
    ("empty.npz", b"", "it is empty"),
    ("text.npz", b"t,q\n0,1\n", "not an NPZ file"),
    ("random.npz", bytes(range(256)) * 4, "not an NPZ file"),
    ("truncated.npz", "truncate", "cannot read NPZ log"),
    ("single.npz", "npy", "a single .npy array"),
    ("pickled.npz", "pickle", "log.npz" and "q"),
    ("log.txt", b"hello", "unknown log format"),
    ("missing.npz", None, "missing.npz"),
    ("empty.csv", b"", "empty CSV file"),
    ("header-only.csv", b"t,q_LF_HAA\n", "csv"),
    ("text-cell.csv", "text-cell", "not a number in row 3"),
    ("nan-cell.csv", "nan-cell", "NaN or inf in row 4"),
    ("empty-cell.csv", "empty-cell", "an empty cell in row 5"),
    ("short-row.csv", "short-row", "row 6: has"),
    ("duplicate.csv", "duplicate", "duplicate column"),
    ("partial.csv", "partial", "missing column (needed for q)"),
    ("latin1.csv", "latin1", "cannot read CSV log"),
    ("bad.bag", b"#ROSBAG V2.0\nnot really", "bad.bag"),
    ("bag-folder", "folder", "bag-folder"),
]


def _write_file(work, name, content):
    path = work / name
    base = {k: v for k, v in BASE.items() if k != "robot"}
    if content is None:
        return path
    if content == "folder":
        path.mkdir()
        (path / "metadata.yaml").write_text("not: [a rosbag2")
        return path
    if content in ("truncate", "npy", "pickle"):
        if content == "truncate":
            np.savez(path, **base)
            path.write_bytes(path.read_bytes()[:5000])
        elif content == "npy":
            with open(path, "wb") as f:
                np.save(f, base["q"])
        else:
            np.savez(path, t=base["t"], q=np.array([object()] * N, dtype=object))
        return path
    if isinstance(content, bytes):
        path.write_bytes(content)
        return path
    from test_logs import write_csv

    def edit(lines):
        header = lines[0].split(",")
        if content == "text-cell":
            lines[2] = ",".join(["abc", *lines[2].split(",")[1:]])
        elif content == "nan-cell":
            cells = lines[3].split(",")
            cells[3] = "nan"
            lines[3] = ",".join(cells)
        elif content == "empty-cell":
            cells = lines[4].split(",")
            cells[2] = ""
            lines[4] = ",".join(cells)
        elif content == "short-row":
            lines[5] = ",".join(lines[5].split(",")[:-1])
        elif content == "duplicate":
            lines[0] = ",".join([*header[:-1], header[1]])
        elif content == "partial":
            keep = [j for j, c in enumerate(header) if c != "q_LF_HAA"]
            lines = [",".join(line.split(",")[j] for j in keep) for line in lines]
        return lines

    write_csv(path, base, edit=edit)
    if content == "latin1":
        path.write_bytes(path.read_bytes() + "\nbad é".encode("latin-1"))
    return path


@pytest.mark.parametrize("case", FILE_CASES, ids=[c[0] for c in FILE_CASES])
def test_bad_log_file(work, capsys, case):
    name, content, expect = case
    path = _write_file(work, name, content)
    inputs = [work / "cfg.json"] + ([path] if path.exists() else [])
    _refused(capsys, ["detect", "--config", work / "cfg.json", path, "--out", work / "o.npz"],
             inputs, [work / "o.npz"], name, expect)  # fmt: skip


def _config(edit):
    obj = json.loads(configs.resolve("hyq").read_text())
    return edit(obj)


def _cfg_set(path, value):
    def edit(obj):
        *head, last = path
        node = obj
        for k in head:
            node = node[k]
        if value is KeyError:
            del node[last]
        else:
            node[last] = value
        return obj

    return edit


CONFIG_CASES = [
    ("not-json", b"{", "not valid JSON"),
    ("binary", bytes(range(256)), "not valid JSON"),
    ("empty", b"", "not valid JSON"),
    ("a-list", b"[1, 2]", "config must be a JSON object"),
    ("nan-json", b'{"schema_version": NaN}', "must be finite"),
    ("no-schema", _cfg_set(["schema_version"], KeyError), "schema_version: missing"),
    ("schema-99", _cfg_set(["schema_version"], 99), "schema_version"),
    ("no-detector", _cfg_set(["detector"], KeyError), "detector"),
    ("unknown-detector", _cfg_set(["detector"], "magic"), "magic"),
    ("unknown-field", _cfg_set(["colour"], "blue"), "colour: unknown field"),
    ("unknown-param", _cfg_set(["params", "gain"], 1.0), "params.gain"),
    ("param-string", _cfg_set(["params", "threshold_mps"], "fast"), "params.threshold_mps"),
    ("param-negative", _cfg_set(["params", "threshold_mps"], -1.0), "params.threshold_mps"),
    ("param-huge-int", _cfg_set(["params", "threshold_mps"], 10**400), "params.threshold_mps"),
    ("robot-not-object", _cfg_set(["robot"], "hyq"), "robot: must be a JSON object"),
    ("robot-no-chain", _cfg_set(["robot", "chain"], KeyError), "robot.chain: missing"),
    ("robot-chain-shape", _cfg_set(["robot", "chain", "mass"], [1.0, 2.0]), "robot.chain.mass"),
    ("robot-mass-zero", _cfg_set(["robot", "mass_kg"], 0.0), "robot.mass_kg"),
    ("robot-joint-names", _cfg_set(["robot", "joint_names"], ["a"]), "robot.joint_names"),
    ("contact-not-object", _cfg_set(["contact"], 3), "contact"),
    ("contact-unknown", _cfg_set(["contact", "gain"], 1.0), "contact.gain"),
    ("contact-min-negative", _cfg_set(["contact_f_min"], -5.0), "contact_f_min"),
]


@pytest.mark.parametrize("case", CONFIG_CASES, ids=[c[0] for c in CONFIG_CASES])
def test_bad_config(work, capsys, case):
    _, content, expect = case
    path = work / "bad.json"
    if callable(content):
        path.write_text(json.dumps(_config(content)))
    else:
        path.write_bytes(content)
    np.savez(work / "log.npz", **BASE)
    _refused(capsys, ["detect", "--config", path, work / "log.npz", "--out", work / "o.npz"],
             [path, work / "log.npz"], [work / "o.npz"], "bad.json", expect)  # fmt: skip


def test_config_without_robot_on_another_robots_log(work, capsys):
    """README's make_config snippet (no robot) on a log that names Go1: refused (item 8)."""
    params = core.make_params(estimator.DETECTOR, threshold_mps=0.05)
    runtime.save_config(runtime.make_config(estimator.DETECTOR, params, 50.0), work / "n.json")
    log = dict(BASE, robot=np.asarray("go1"))
    np.savez(work / "go1.npz", **log)
    line = _refused(capsys, ["detect", "--config", work / "n.json", work / "go1.npz", "--out",
                             work / "o.npz"], [work / "go1.npz", work / "n.json"],
                    [work / "o.npz"], "go1.npz", "robot:", "--robot go1")  # fmt: skip
    assert "records no robot" in line
    np.savez(work / "anon.npz", **{k: v for k, v in BASE.items() if k != "robot"})
    assert cli.main(["detect", "--config", str(work / "n.json"), str(work / "anon.npz"),
                     "--out", str(work / "o2.npz")]) == 0  # fmt: skip
    assert "the log names no robot; read as hyq's" in capsys.readouterr().out


# (id, argv with {w}: the work folder, what the line names)
SIM = ["simulate", "--scenario", "crawl-one", "--out", "{w}/s"]  # the flags below break it
FLAG_CASES = [
    (
        "shift-rate-above-sim",
        [*SIM, "--shift", "log_rate_hz=1e9"],
        "log_rate_hz: 1e+09 Hz is above",
    ),
    (
        "shift-twice",
        [
            *SIM,
            "--shift",
            "mass_scale=1.1",
            "--shift",
            "mass_scale=1.2",
        ],
        "mass_scale: given twice",
    ),
    (
        "shift-and-randomize",
        [
            *SIM,
            "--randomize",
            "mass_scale=0.9:1.1",
            "--shift",
            "mass_scale=1.2",
        ],
        "mass_scale: also drawn",
    ),
    (
        "randomize-twice",
        [
            *SIM,
            "--randomize",
            "mass_scale=0.9:1.1,mass_scale=1:1.2",
        ],
        "given twice",
    ),
    (
        "shift-unknown",
        [*SIM, "--shift", "colour=1"],
        "colour",
    ),
    (
        "shift-negative-scale",
        [*SIM, "--shift", "mass_scale=-1"],
        "mass_scale: must be > 0",
    ),
    (
        "shift-no-value",
        [*SIM, "--shift", "mass_scale"],
        "expected NAME=VALUE",
    ),
    (
        "shift-not-a-number",
        [*SIM, "--shift", "mass_scale=big"],
        "--shift",
    ),
    (
        "randomize-unknown-group",
        [*SIM, "--randomize", "weather"],
        "unknown group or factor",
    ),
    (
        "randomize-low-above-high",
        [
            *SIM,
            "--randomize",
            "mass_scale=1.2:1.1",
        ],
        "low 1.2 is above",
    ),
    (
        "randomize-timing",
        [
            *SIM,
            "--randomize",
            "log_rate_hz=500:1000",
        ],
        "per-dataset",
    ),
    (
        "coordinator-alone",
        [*SIM, "--coordinator", "localhost:1"],
        "--",
    ),
    (
        "process-id-too-big",
        [
            *SIM,
            "--coordinator",
            "localhost:1",
            "--num-processes",
            "2",
            "--process-id",
            "2",
        ],
        "process",
    ),
    (
        "devices-too-many",
        [*SIM, "--devices", "64"],
        "asked for 64 devices",
    ),
    (
        "robot-unknown",
        [*SIM, "--robot", "spot"],
        "spot",
    ),
    (
        "simulate-out-is-file",
        ["simulate", "--scenario", "crawl-one", "--out", "{w}/cfg.json"],
        "not a directory",
    ),
    (
        "rollouts-zero",
        [*SIM, "--rollouts", "0"],
        "--rollouts",
    ),
    (
        "seconds-nan",
        [*SIM, "--seconds", "nan"],
        "--seconds",
    ),
    ("scenario-unknown", ["simulate", "--scenario", "moon", "--out", "{w}/s"], "--scenario"),
    (
        "tune-unknown-detector",
        ["tune", "--data", "{w}/data", "--out", "{w}/t.json", "--detector", "magic"],
        "magic",
    ),
    (
        "tune-no-operating-fields",
        [
            "tune",
            "--data",
            "{w}/data",
            "--out",
            "{w}/t.json",
            "--detector",
            "focchi_one_leg",
            "--operating-point",
            "events",
        ],
        "focchi_one_leg",
    ),
    (
        "tune-val-fraction",
        ["tune", "--data", "{w}/data", "--out", "{w}/t.json", "--val-fraction", "1.5"],
        "val",
    ),
    (
        "tune-out-folder-missing",
        ["tune", "--data", "{w}/data", "--out", "{w}/no/t.json"],
        "does not exist",
    ),
    (
        "tune-simulate-rate",
        ["tune", "--simulate", "crawl-one", "--out", "{w}/t.json", "--shift", "log_rate_hz=5000"],
        "log_rate_hz",
    ),
    (
        "sweep-thesis-flag",
        [
            "sweep",
            "--data",
            "{w}/data",
            "--out",
            "{w}/sw",
            "--detector",
            "estimator",
            "--margin",
            "0.1",
        ],
        "--margin",
    ),
    (
        "sweep-bad-param",
        ["sweep", "--data", "{w}/data", "--out", "{w}/sw", "--param", "threshold_mps"],
        "--param",
    ),
    (
        "detect-robot-with-robot-config",
        [
            "detect",
            "--config",
            "{w}/cfg.json",
            "{w}/log.npz",
            "--out",
            "{w}/o.npz",
            "--robot",
            "go1",
        ],
        "--robot",
    ),
    (
        "detect-out-folder",
        ["detect", "--config", "{w}/cfg.json", "{w}/log.npz", "--out", "{w}/data"],
        "is a folder",
    ),
    (
        "detect-config-missing",
        ["detect", "--config", "{w}/none.json", "{w}/log.npz", "--out", "{w}/o.npz"],
        "none.json",
    ),
    (
        "evaluate-data-missing",
        ["evaluate", "--config", "hyq", "--data", "{w}/nothing", "--json", "{w}/e.json"],
        "nothing",
    ),
    (
        "evaluate-data-is-file",
        ["evaluate", "--config", "hyq", "--data", "{w}/cfg.json", "--json", "{w}/e.json"],
        "cfg.json",
    ),
    (
        "evaluate-not-a-dataset",
        ["evaluate", "--config", "hyq", "--data", "{w}/cpp", "--json", "{w}/e.json"],
        "not a jaxslip dataset",
    ),
    ("merge-one", ["merge", "{w}/data", "--out", "{w}/m"], "merge"),
    (
        "export-not-exportable",
        ["export", "--cpp", "{w}/focchi.json", "--out", "{w}/cpp"],
        "focchi.json",
    ),
    ("robot-check-missing", ["robot", "check", "{w}/none.toml"], "none.toml"),
]


@pytest.mark.parametrize("case", FLAG_CASES, ids=[c[0] for c in FLAG_CASES])
def test_bad_flags(work, capsys, case):
    _, argv, expect = case
    np.savez(work / "log.npz", **BASE)
    (work / "focchi.json").write_text(json.dumps({"schema_version": 2, "detector":
                                      "focchi_one_leg", "params": {}}))  # fmt: skip
    (work / "cpp").mkdir()
    argv = [a.replace("{w}", str(work)) for a in argv]
    outs = [work / "s", work / "t.json", work / "sw", work / "o.npz", work / "e.json",
            work / "m", work / "cpp" / "jaxslip_detector.hpp"]  # fmt: skip
    _refused(capsys, argv, [work / "data", work / "cfg.json", work / "log.npz"], outs, expect)


# (id, argv with {w}; each names an output that is, or lies inside, an input)
OUTPUT_CASES = [
    ("tune-out-manifest", ["tune", "--data", "{w}/data", "--out", "{w}/data/manifest.json"]),
    ("tune-out-chunk", ["tune", "--data", "{w}/data", "--out", "{w}/data/chunk_00000.npz"]),
    (
        "tune-report-in-data",
        ["tune", "--data", "{w}/data", "--out", "{w}/t.json", "--report", "{w}/data/report"],
    ),
    ("tune-out-via-symlink", ["tune", "--data", "{w}/link", "--out", "{w}/data/t.json"]),
    (
        "evaluate-json-chunk",
        ["evaluate", "--config", "hyq", "--data", "{w}/data", "--json", "{w}/data/chunk_00000.npz"],
    ),
    (
        "evaluate-json-config",
        ["evaluate", "--config", "{w}/cfg.json", "--data", "{w}/data", "--json", "{w}/cfg.json"],
    ),
    (
        "evaluate-json-hard-link",
        ["evaluate", "--config", "{w}/cfg.json", "--data", "{w}/data", "--json", "{w}/hard.json"],
    ),
    (
        "evaluate-json-symlink",
        ["evaluate", "--config", "{w}/cfg.json", "--data", "{w}/data", "--json", "{w}/soft.json"],
    ),
    (
        "sweep-out-in-data",
        [
            "sweep",
            "--data",
            "{w}/data",
            "--out",
            "{w}/data/sweep",
            "--param",
            "threshold_mps=0.1,0.2",
            "--config",
            "{w}/cfg.json",
        ],
    ),
    ("merge-out-in-input", ["merge", "{w}/data", "{w}/data2", "--out", "{w}/data/merged"]),
    (
        "detect-out-log",
        ["detect", "--config", "{w}/cfg.json", "{w}/log.npz", "--out", "{w}/log.npz"],
    ),
    (
        "detect-out-config",
        ["detect", "--config", "{w}/cfg.json", "{w}/log.npz", "--out", "{w}/cfg.json"],
    ),
    (
        "detect-plot-log",
        [
            "detect",
            "--config",
            "{w}/cfg.json",
            "{w}/log.npz",
            "--out",
            "{w}/o.npz",
            "--plot",
            "{w}/./log.npz",
        ],
    ),
    (
        "detect-plot-is-out",
        [
            "detect",
            "--config",
            "{w}/cfg.json",
            "{w}/log.npz",
            "--out",
            "{w}/o.npz",
            "--plot",
            "{w}/o.npz",
        ],
    ),
    (
        "detect-out-shipped-config",
        ["detect", "--config", "hyq", "{w}/log.npz", "--out", str(configs.resolve("hyq"))],
    ),
    ("export-over-config", ["export", "--cpp", "{w}/cpp/jaxslip_detector.hpp", "--out", "{w}/cpp"]),
    ("demo-out-robot-spec", ["demo", "--out", "{w}/spec.toml", "--robot", "{w}/spec.toml"]),
]


@pytest.mark.parametrize("case", OUTPUT_CASES, ids=[c[0] for c in OUTPUT_CASES])
def test_output_onto_input(work, capsys, case):
    _, argv = case
    np.savez(work / "log.npz", **BASE)
    shutil.copytree(work / "data", work / "data2")
    os.symlink(work / "data", work / "link")
    os.link(work / "cfg.json", work / "hard.json")
    os.symlink(work / "cfg.json", work / "soft.json")
    (work / "cpp").mkdir()
    shutil.copy(work / "cfg.json", work / "cpp" / "jaxslip_detector.hpp")
    (work / "spec.toml").write_text("name = 'x'\n")
    argv = [a.replace("{w}", str(work)) for a in argv]
    inputs = [work / "data", work / "data2", work / "cfg.json", work / "log.npz", work / "cpp",
              work / "spec.toml", configs.resolve("hyq")]  # fmt: skip
    new = [work / "t.json", work / "o.npz", work / "data" / "report", work / "data" / "sweep",
           work / "data" / "merged", work / "data" / "t.json"]  # fmt: skip
    line = _refused(capsys, argv, inputs, new)
    assert "input" in line or "is also the output" in line or "not a directory" in line, line


NO_MUJOCO = """
import sys, importlib.abc
class _Gone(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] == "mujoco":
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, _Gone())
from jaxslip import cli
sys.exit(cli.main(sys.argv[1:]))
"""


@pytest.mark.parametrize("argv", [
    ["simulate", "--scenario", "crawl-one", "--out", "{w}/s"],
    ["robot", "check", "hyq", "--no-walk"],
    ["detect", "--config", "{w}/old.json", "{w}/log.npz", "--out", "{w}/o.npz"],
], ids=["simulate", "robot-check", "detect-old-config"])  # fmt: skip
def test_without_mujoco(work, argv):
    """A runtime venv without MuJoCo: exit 2 naming the package, not a traceback (item 9)."""
    log = {k: v for k, v in BASE.items() if k != "robot"}
    np.savez(work / "log.npz", **log)
    old = {
        "schema_version": 2,
        "detector": "estimator",
        "params": json.loads(configs.resolve("hyq").read_text())["params"],
        "contact_f_min": 50.0,
        "provenance": {},
    }  # noqa: E501
    (work / "old.json").write_text(json.dumps(old))
    argv = [a.replace("{w}", str(work)) for a in argv]
    proc = subprocess.run([sys.executable, "-c", NO_MUJOCO, *argv], capture_output=True,
                          text=True, timeout=300, cwd=work)  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith(f"jaxslip {argv[0]}: error: ") and "'mujoco'" in line, line
    assert not (work / "s").exists() and not (work / "o.npz").exists()
