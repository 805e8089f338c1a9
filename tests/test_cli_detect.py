import json
import subprocess
import sys

import numpy as np
import pytest
from _detect_data import synthetic_log
from test_logs import joint_log, write_bag, write_csv
from test_runtime import GOOD

from jaxslip import cli, logs
from jaxslip.detect import runtime


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    log = synthetic_log(np.random.default_rng(2))
    del log["label"]
    np.savez(d / "log.npz", **log)
    (d / "c.json").write_text(json.dumps(GOOD))
    return d, log


def test_detect_npz_with_plot(files, capsys):
    d, log = files
    rc = cli.main(["detect", "--config", str(d / "c.json"), str(d / "log.npz"),
                   "--out", str(d / "out.npz"), "--plot", str(d / "out.png")])  # fmt: skip
    assert rc == 0
    out = np.load(d / "out.npz")
    assert sorted(out.files) == ["contact", "dp", "dv_bar", "eps_v", "slip"]
    expected = runtime.detect_log(log, runtime.validate_config(GOOD))
    for key in out.files:
        np.testing.assert_array_equal(out[key], expected[key])
    assert out["slip"].shape == (400, 4) and out["slip"][:, 0].any()
    assert (d / "out.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "wrote" in capsys.readouterr().out


def test_detect_percentile_mode(files):
    d, log = files
    rc = cli.main(["detect", "--config", str(d / "c.json"), str(d / "log.npz"),
                   "--out", str(d / "p.npz"), "--eps-v-mode", "percentile"])  # fmt: skip
    assert rc == 0
    out = np.load(d / "p.npz")
    stance = log["contact"][:, 2]
    np.testing.assert_allclose(out["eps_v"][2], np.percentile(out["dv_bar"][stance, 2], 99.0))


def test_detect_csv(files, tmp_path):
    d, log = files
    small = {k: v[:60] for k, v in log.items()}
    write_csv(tmp_path / "log.csv", small)
    rc = cli.main(["detect", "--config", str(d / "c.json"), str(tmp_path / "log.csv"),
                   "--out", str(tmp_path / "o.npz")])  # fmt: skip
    assert rc == 0 and np.load(tmp_path / "o.npz")["slip"].shape == (60, 4)


def test_detect_rosbag_with_custom_topics(files, tmp_path):
    d, _ = files
    raw = joint_log(np.random.default_rng(4))
    bag = write_bag(tmp_path / "bag", raw, topics=("/js", "/js_des"))
    rc = cli.main(["detect", "--config", str(d / "c.json"), str(bag), "--out",
                   str(tmp_path / "o.npz"), "--joint-states-topic", "/js",
                   "--joint-states-des-topic", "/js_des"])  # fmt: skip
    assert rc == 0
    out = np.load(tmp_path / "o.npz")
    np.testing.assert_array_equal(
        out["contact"], logs.read_log(bag, topics=logs.RosTopics("/js", "/js_des"))["contact"]
    )


def _bad(d, tmp_path):
    cfg_bad = tmp_path / "bad.json"
    cfg_bad.write_text(json.dumps({**GOOD, "schema_version": 7}))
    nan_log = dict(np.load(d / "log.npz"))
    nan_log["foot_pos_b"][5, 0, 0] = np.nan
    np.savez(tmp_path / "nan.npz", **nan_log)
    (tmp_path / "junk.npz").write_bytes(b"junk")
    good = [str(d / "c.json"), str(d / "log.npz")]
    return {
        "config version": ([str(cfg_bad), good[1]], "schema_version"),
        "missing config": ([str(tmp_path / "none.json"), good[1]], "none.json"),
        "nan in log": ([good[0], str(tmp_path / "nan.npz")], "foot_pos_b"),
        "unreadable log": ([good[0], str(tmp_path / "junk.npz")], "junk.npz"),
        "missing log": ([good[0], str(tmp_path / "none.npz")], "no such file"),
    }


@pytest.mark.parametrize(
    "case", ["config version", "missing config", "nan in log", "unreadable log", "missing log"]
)
def test_bad_input_exit_2_one_line_no_output(files, tmp_path, capsys, case):
    d, _ = files
    (cfg, log), needle = _bad(d, tmp_path)[case]
    out = tmp_path / "out.npz"
    rc = cli.main(
        ["detect", "--config", cfg, log, "--out", str(out), "--plot", str(tmp_path / "p.png")]
    )
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix in (".npz", ".png")) == sorted(
        p.name for p in tmp_path.iterdir() if p.name in ("nan.npz", "junk.npz")
    )


def test_bad_input_from_a_real_process(files, tmp_path):
    d, _ = files
    out = tmp_path / "o.npz"
    proc = subprocess.run(
        [sys.executable, "-m", "jaxslip.cli", "detect", "--config", str(d / "c.json"),
         str(tmp_path / "missing.csv"), "--out", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "missing.csv" in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize("target", ["missing folder", "folder"])
def test_unwritable_output_exit_2(files, tmp_path, capsys, target):
    d, _ = files
    out = tmp_path / "none" / "o.npz" if target == "missing folder" else tmp_path
    rc = cli.main(["detect", "--config", str(d / "c.json"), str(d / "log.npz"), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--out" in err and "Traceback" not in err
    assert ("does not exist" if target == "missing folder" else "is a folder") in err


@pytest.mark.parametrize("which", ["log", "config", "plot=log"])
def test_output_naming_an_input_is_refused(files, tmp_path, capsys, which):
    d, _ = files
    log, cfg = tmp_path / "log.npz", tmp_path / "c.json"
    log.write_bytes((d / "log.npz").read_bytes())
    cfg.write_bytes((d / "c.json").read_bytes())
    before = {p: p.read_bytes() for p in (log, cfg)}
    out = {"log": log, "config": cfg, "plot=log": tmp_path / "o.npz"}[which]
    args = ["detect", "--config", str(cfg), str(log), "--out", str(out)]
    if which == "plot=log":
        args += ["--plot", str(tmp_path / "." / "log.npz")]  # the same file by another path
    rc = cli.main(args)
    err = capsys.readouterr().err
    assert rc == 2 and "input" in err and "of this command" in err and err.count("\n") == 1
    assert {p: p.read_bytes() for p in (log, cfg)} == before  # inputs untouched
    assert not (tmp_path / "o.npz").exists()


def test_detect_other_detectors_and_imu_log(files, tmp_path):
    from _detect_data import with_imu

    from jaxslip.detect import core, registry

    d, log = files
    rich = with_imu(log, np.random.default_rng(3))
    np.savez(tmp_path / "imu.npz", **rich)
    for name in ("focchi_one_leg", "focchi_multi_leg"):
        det = registry.get(name)
        cfg = runtime.make_config(det, core.make_params(det, eps=0.3), 50.0)
        runtime.save_config(cfg, tmp_path / f"{name}.json")
        out = tmp_path / f"{name}.npz"
        rc = cli.main(["detect", "--config", str(tmp_path / f"{name}.json"),
                       str(tmp_path / "imu.npz"), "--out", str(out),
                       "--plot", str(tmp_path / f"{name}.png")])  # fmt: skip
        assert rc == 0
        res = np.load(out)
        expected = runtime.detect_log(rich, cfg)
        assert sorted(res.files) == sorted(expected)
        np.testing.assert_array_equal(res["slip"], expected["slip"])
    # the multi-leg rule needs the IMU: a log without it exits 2 naming the key
    rc = cli.main(["detect", "--config", str(tmp_path / "focchi_multi_leg.json"),
                   str(d / "log.npz"), "--out", str(tmp_path / "x.npz")])  # fmt: skip
    assert rc == 2
