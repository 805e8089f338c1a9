"""The shipped configs (jaxslip.configs): valid, documented, addressable by name everywhere."""

import json
import pathlib
import tomllib

import numpy as np
import pytest
from _detect_data import synthetic_log, with_imu

from jaxslip import cli, configs, robots
from jaxslip.detect import runtime
from jaxslip.errors import InputError

REPO = pathlib.Path(__file__).resolve().parent.parent
#: The shipped configs (one per shipped robot) and how an error lists them.
SHIPPED = configs.shipped()
LISTED = f"shipped: {', '.join(SHIPPED)}"


def test_shipped_configs_are_the_robots_estimators_with_provenance():
    assert SHIPPED and SHIPPED == robots.shipped()  # one shipped config per shipped robot
    for name in SHIPPED:
        cfg = runtime.load_config(name)
        assert cfg.detector == "estimator" and cfg.robot.name == name
        prov = cfg.provenance
        assert prov["operating_point"]["criterion"] == "events"
        chosen = prov["operating_point"]["chosen_values"]
        assert float(cfg.params.min_duration_s) == chosen["min_duration_s"]
        assert float(cfg.params.flag_contact_fraction) == chosen["flag_contact_fraction"]
        held = prov["held_out"]  # issue 29: tuned on the GPU, held out on another seed
        assert held["data"]["seed"] != prov["data"]["seed"]
        assert cfg.contact is not None and prov["contact"]["tuning"]["result"]["params"] == {
            k: float(v) for k, v in cfg.contact._asdict().items()}  # fmt: skip
        for gait in ("crawl", "trot"):
            m = held["per_gait"][gait]
            assert 0.0 < m["f1"] <= 1.0 and m["n_rollouts"] > 0
            assert m["false_alarms_per_min"] >= 0.0 and 0.0 < m["event_recall"] <= 1.0
            assert m["false_alarms_per_min"] == pytest.approx(
                m["false_alarms_stance_per_min"] + m["false_alarms_swing_per_min"]
            )
            assert 0.95 < m["contact_agreement"]["stance"] <= 1.0
            assert 0.95 < m["contact_agreement"]["swing"] <= 1.0
    package_data = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert package_data["package-data"]["jaxslip.configs"] == ["*.json"]


def test_unknown_name_lists_the_shipped_configs(tmp_path, capsys, monkeypatch):
    with pytest.raises(InputError, match=rf"nope: cannot read config: .*\({LISTED}\)"):
        runtime.load_config("nope")
    rc = cli.main(["detect", "--config", "nope", "log.npz", "--out", str(tmp_path / "o.npz")])
    err = capsys.readouterr().err
    assert rc == 2 and LISTED in err and "Traceback" not in err
    rc = cli.main(["export", "--cpp", f"{SHIPPED[0]}.json", "--out", str(tmp_path / "cpp")])
    assert rc == 2 and LISTED in capsys.readouterr().err
    # an existing file of a shipped config's name wins (another robot's config in it)
    first, other = SHIPPED[0], SHIPPED[-1]
    monkeypatch.chdir(tmp_path)
    obj = runtime.load_config(other).to_json()
    pathlib.Path(first).write_text(json.dumps(obj))
    assert runtime.load_config(first).robot.name == other


@pytest.mark.parametrize("name", SHIPPED)
def test_cli_detect_and_export_take_a_shipped_name(tmp_path, capsys, name):
    rng = np.random.default_rng(3)
    log = with_imu(synthetic_log(rng, n=600, slip=(200, 400)), rng)
    keys = ("t", "contact", "foot_pos_b", "foot_vel_b", "imu_gyro_b", "imu_acc_b", "gravity_b")
    np.savez(tmp_path / "log.npz", **{k: log[k] for k in keys})
    rc = cli.main(["detect", "--config", name, str(tmp_path / "log.npz"),
                   "--out", str(tmp_path / "out.npz")])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    with np.load(tmp_path / "out.npz") as out:
        assert out["slip"].shape == (600, 4) and out["slip"].any()
    rc = cli.main(["export", "--cpp", name, "--out", str(tmp_path / "cpp")])
    assert rc == 0, capsys.readouterr().err
    header = (tmp_path / "cpp" / "jaxslip_detector.hpp").read_text()
    phi = float(runtime.load_config(name).params.flag_contact_fraction)
    assert f"/* flag_gate */ {'true' if phi < 1 else 'false'}" in header
