"""Every value of a robot spec is checked when the spec is read (SPEC §13, issue 30).

A shipped spec (HyQ's, which pins every default, or Go1's, which pins none),
pointed at its shipped MJCF by absolute path, with one field broken per case:
``jaxslip robot check SPEC --no-walk`` exits 2 with one line on stderr naming
the spec file and the field, before any MuJoCo work, and leaves the file as it
was. The checks' rules are ``robot._check_spec``'s.
"""

import dataclasses
import json
import math
import pathlib
import re
import tomllib

import pytest

from jaxslip import cli, robots
from jaxslip.errors import InputError
from jaxslip.robots import spec as robot_mod

SHIPPED = robot_mod.SHIPPED_DIR
DELETE = object()  # an edit's value: remove the key


def _val(v) -> str:
    """A TOML value (strings, booleans, numbers with nan and inf, lists)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, list):
        return "[" + ", ".join(map(_val, v)) + "]"
    return json.dumps(v)


def _toml(table: dict, prefix: tuple = ()) -> list[str]:
    """TOML lines of a table: its plain keys, then its sub-tables as ``[a.b]`` sections."""
    lines = [f"[{'.'.join(prefix)}]"] if prefix else []
    lines += [f"{k} = {_val(v)}" for k, v in table.items() if not isinstance(v, dict)]
    for k, v in table.items():
        if isinstance(v, dict):
            lines += _toml(v, (*prefix, k))
    return lines


def _write_spec(tmp_path, robot: str, edits: dict, suffix: str) -> pathlib.Path:
    """The shipped robot's spec, its MJCF by absolute path, with ``edits`` (key path -> value)."""
    spec = tomllib.loads((SHIPPED / robot / "robot.toml").read_text())
    spec["mjcf"] = str(SHIPPED / robot / spec["mjcf"])
    for keys, value in edits.items():
        node = spec
        for key in keys[:-1]:
            node = node.setdefault(key, {})
        if value is DELETE:
            del node[keys[-1]]
        else:
            node[keys[-1]] = value
    path = tmp_path / f"robot{suffix}"
    text = json.dumps(spec, indent=1) if suffix == ".json" else "\n".join(_toml(spec)) + "\n"
    path.write_text(text)
    return path


def _case(field, edits, says=None, robot="hyq", suffix=".toml"):
    """One broken spec: the field the error must name, the edits, words the error must hold."""
    edits = {tuple(k.split(".")): v for k, v in edits.items()}
    return pytest.param(field, edits, says, robot, suffix, id=f"{robot}{suffix}-{field}")


NOMINAL = [-0.1, 0.75, -1.5]
CASES = [
    # the three of issue 30's fresh-clone measurement
    _case("mjcf", {"mjcf": 42}, "expected a file path (string"),
    _case("defaults.kp_joint", {"defaults.kp_joint": -300}, "got -300"),
    _case("physics.timestep", {"physics.timestep": -0.001}, "got -0.001"),
    # top level: names are non-empty strings, the MJCF a file, no unknown key
    _case("mjcf", {"mjcf": True}, "got true"),
    _case("mjcf", {"mjcf": "no_such.xml"}, "no file"),
    _case("mjcf", {"mjcf": None}, "got null", suffix=".json"),
    _case("mjcf", {"mjcf": DELETE}, "missing"),
    _case("name", {"name": ""}, 'got ""'),
    _case("name", {"name": 7}, "got 7"),
    _case("trunk", {"trunk": ["trunk"]}, 'got ["trunk"]'),
    _case("ground", {"ground": 0}, "got 0"),
    _case("colour", {"colour": "red"}, "unknown field"),
    _case("defaults", {"defaults": 3}, "expected a table, got 3", suffix=".json"),
    _case("physics", {"physics": "fast"}, 'got "fast"', suffix=".json"),
    # legs
    _case("legs", {"legs": [1, 2, 3, 4]}, "got [1, 2, 3, 4]", suffix=".json"),
    _case("legs.RH", {"legs.RH": 5}, "got 5"),
    _case("legs.RH", {"legs.RH": DELETE}, "missing"),
    _case("legs.XF", {"legs.XF.joints": ["a", "b", "c"]}, "unknown leg"),
    _case("legs.LF.toe", {"legs.LF.toe": "x"}, "unknown field"),
    _case("legs.LF.joints", {"legs.LF.joints": "lf_haa_joint"}, "3 joint names"),
    _case("legs.LF.joints", {"legs.LF.joints": ["a", "b", "c", "d"]}, "3 joint names"),
    _case("legs.LF.joints[1]", {"legs.LF.joints": ["lf_haa_joint", 3, "lf_kfe_joint"]}, "got 3"),
    _case(
        "legs.RF.joints[0]",
        {"legs.RF.joints": ["lf_haa_joint", "rf_hfe_joint", "rf_kfe_joint"]},
        "legs.LF.joints[0]",
    ),
    _case("legs.LF.foot", {"legs.LF.foot": 1.5}, "got 1.5"),
    _case("legs.LF.foot_geom", {"legs.LF.foot_geom": ""}, "a geom name"),
    _case("legs.LF.foot_body", {"legs.LF.foot_body": False}, "got false"),
    _case("legs.RF.foot", {"legs.RF.foot": "lf_foot"}, "legs.LF.foot"),
    _case("legs.LF.foot_body", {"legs.LF.foot_body": "lf_lowerleg"}, "not both"),
    _case("legs.LH.nominal", {"legs.LH.nominal": [0.0, 0.0]}, "3 joint angles"),
    _case("legs.LH.nominal", {"legs.LH.nominal": DELETE}, "missing"),
    _case("legs.LH.nominal[1]", {"legs.LH.nominal": [-0.1, "0.75", 1.5]}, 'got "0.75"'),
    _case("legs.LH.nominal[2]", {"legs.LH.nominal": [-0.1, -0.75, math.inf]}, "got inf"),
    _case("legs.LH.nominal[0]", {"legs.LH.nominal": [math.nan, -0.75, 1.5]}, "got nan"),
    _case("legs.RH.nominal[1]", {"legs.RH.nominal": [0.0, 90.0, 1.5]}, "got 90.0"),
    _case("legs.RH.nominal[1]", {"legs.RH.nominal": [0.0, True, 1.5]}, "got true"),
    # [physics]
    _case("physics.timestep", {"physics.timestep": 0.1}, "<= 0.01"),
    _case("physics.timestep", {"physics.timestep": 0.0}, "got 0.0"),
    _case("physics.timestep", {"physics.timestep": math.nan}, "got nan"),
    _case("physics.timestep", {"physics.timestep": "0.001"}, 'got "0.001"'),
    _case("physics.iterations", {"physics.iterations": 0}, "whole number >= 1"),
    _case("physics.iterations", {"physics.iterations": 4.5}, "got 4.5"),
    _case("physics.ls_iterations", {"physics.ls_iterations": True}, "got true"),
    _case("physics.impratio", {"physics.impratio": -1.0}, "got -1.0"),
    _case("physics.cone", {"physics.cone": "round"}, '"pyramidal", "elliptic"'),
    _case("physics.integrator", {"physics.integrator": 3}, "got 3"),
    _case("physics.solver", {"physics.solver": "jacobi"}, '"newton", "cg", "pgs"'),
    _case("physics.gravity", {"physics.gravity": 9.81}, "unknown option"),
    # [defaults]: gains > 0, thresholds > 0, shares in [0, 1], ranges [low, high]
    _case("defaults.kd_joint", {"defaults.kd_joint": 0}, "> 0, got 0"),
    _case("defaults.kp_height", {"defaults.kp_height": math.nan}, "got nan"),
    _case("defaults.kp_attitude", {"defaults.kp_attitude": "1500"}, 'got "1500"'),
    _case("defaults.kd_angvel", {"defaults.kd_angvel": True}, "got true"),
    _case("defaults.kd_vel_xy", {"defaults.kd_vel_xy": -math.inf}, "got -inf"),
    _case("defaults.mu_assumed", {"defaults.mu_assumed": -0.5}, "got -0.5"),
    _case("defaults.joint_damping_ff", {"defaults.joint_damping_ff": 1.5}, "in [0, 1]"),
    _case("defaults.fall_angle_rad", {"defaults.fall_angle_rad": 4.0}, "(0, pi]"),
    _case("defaults.fall_height_m", {"defaults.fall_height_m": [0.4, 0.5]}, "got [0.4, 0.5]"),
    _case("defaults.touchdown_speed_mps", {"defaults.touchdown_speed_mps": 0.0}, "> 0"),
    _case("defaults.contact_f_min_n", {"defaults.contact_f_min_n": -50.0}, "got -50.0"),
    _case("defaults.crawl_speed_mps", {"defaults.crawl_speed_mps": [0.04, 0.01]}, "low <= high"),
    _case("defaults.trot_speed_mps", {"defaults.trot_speed_mps": [0.1]}, "[low, high]"),
    _case("defaults.patch_size_m[1]", {"defaults.patch_size_m": [0.3, "1.0"]}, 'got "1.0"'),
    _case(
        "defaults.crawl_period_range_s[0]",
        {"defaults.crawl_period_range_s": [-1.5, 2.0]},
        "got -1.5",
    ),
    _case("defaults.trot_slab_x_m", {"defaults.trot_slab_x_m": 0.68}, "got 0.68"),
    _case("defaults.kp_jiont", {"defaults.kp_jiont": 1.0}, "unknown default"),
    # Go1 pins no default: an override of its own is checked the same
    _case("defaults.kp_joint", {"defaults.kp_joint": -30.0}, "got -30.0", robot="go1"),
    _case("physics.timestep", {"physics.timestep": 1}, "got 1", robot="go1", suffix=".json"),
    _case(
        "legs.LF.nominal[2]",
        {"legs.LF.nominal": [0.0, 0.9, None]},
        "got null",
        robot="go1",
        suffix=".json",
    ),
]


@pytest.mark.parametrize("field, edits, says, robot, suffix", CASES)
def test_a_broken_value_is_one_line_naming_file_and_field(tmp_path, capsys, field, edits, says,
                                                          robot, suffix):  # fmt: skip
    path = _write_spec(tmp_path, robot, edits, suffix)
    before = path.read_bytes()
    assert cli.main(["robot", "check", str(path), "--no-walk"]) == 2
    out, err = capsys.readouterr()
    assert err.startswith("jaxslip robot: error: ") and err.count("\n") == 1, err
    assert f"{path}: {field}: " in err, err
    if says:
        assert says in err, err
    assert "Traceback" not in out + err and "np.float64" not in err and "numpy" not in err
    assert path.read_bytes() == before  # the spec file is left as it was
    # the library's error says the same (before any MuJoCo work)
    with pytest.raises(InputError) as caught:
        robots.read_spec(path)
    assert (caught.value.source, caught.value.field) == (str(path), field)


def test_enough_cases():
    assert len(CASES) >= 40


def test_every_default_and_physics_option_has_a_rule():
    assert set(robot_mod._DEFAULT_RULES) == {f.name for f in dataclasses.fields(robots.Defaults)}
    assert set(robot_mod.PHYSICS) <= {"timestep", "iterations", "ls_iterations", "impratio",
                                      *robot_mod._PHYSICS_CHOICES}  # fmt: skip


@pytest.mark.parametrize("robot", ["hyq", "go1"])
def test_shipped_specs_and_edge_values_are_accepted(tmp_path, robot):
    """Shipped specs read unchanged; values at the edges of each rule are accepted."""
    spec = robots.read_spec(SHIPPED / robot / "robot.toml")
    assert spec["name"] == robot
    edge = {
        "physics.timestep": 0.01,
        "physics.iterations": 1,
        "physics.cone": "Pyramidal",
        "physics.integrator": "implicitfast",
        "physics.impratio": 10,
        "defaults.joint_damping_ff": 1,
        "defaults.foothold_gain_s": 0,
        "defaults.fall_angle_rad": math.pi,
        "defaults.com_z_b_m": -0.2,
        "defaults.lateral_speed_mps": [-0.1, -0.1],
        "defaults.crawl_sway_range_m": [0, 0.05],
        "legs.LF.nominal": [0, 1, -2],
    }
    path = _write_spec(tmp_path, robot, {tuple(k.split(".")): v for k, v in edge.items()}, ".toml")
    robots.read_spec(path)


def test_readme_spec_reads(tmp_path):
    """The spec of README "Your robot" (its legs RF, LH, RH "likewise") passes every check."""
    readme = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme[readme.index("### Your robot") :]
    block = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    spec = tomllib.loads(block)
    assert spec["name"] == "my_robot" and spec["defaults"] == {"kp_joint": 30.0}
    lf = spec["legs"]["LF"]
    for leg, u in (("RF", "FR"), ("LH", "RL"), ("RH", "RR")):
        spec["legs"][leg] = {k: (v.replace("FL", u) if isinstance(v, str) else
                                 [x.replace("FL", u) for x in v] if k == "joints" else v)
                             for k, v in lf.items()}  # fmt: skip
    (tmp_path / spec["mjcf"]).write_text("<mujoco/>")  # read_spec checks only that it exists
    path = tmp_path / "robot.toml"
    path.write_text("\n".join(_toml(spec)) + "\n")
    assert robots.read_spec(path)["legs"]["RH"]["joints"][0] == "RR_hip_joint"
