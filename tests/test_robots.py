"""Robots as values (SPEC §13, issue 19): specs, MJCF preparation, defaults, configs, checks.

Kinematics against MuJoCo per shipped robot: ``test_kinematics.py``; contact
from torques per shipped robot: ``test_contact.py``; HyQ walking:
``test_walking.py``. Here: what a user bringing a robot meets.
"""

import dataclasses
import json
import pathlib
import shutil

import mujoco
import numpy as np
import pytest

from jaxslip import cli, generate, robot_check, robots
from jaxslip.errors import InputError
from jaxslip.robots import spec as robot_mod
from jaxslip.tune import dataset

HYQ = robots.load("hyq")
GO1 = robots.load("go1")
SHIPPED = robot_mod.SHIPPED_DIR


def test_shipped_robots_are_found_and_differ():
    assert set(robots.shipped()) >= {"hyq", "go1"}
    assert HYQ != GO1 and hash(HYQ) != hash(GO1)
    assert robots.load("hyq") is HYQ  # cached per spec file
    assert HYQ.mass_kg == pytest.approx(86.774, abs=1e-3)
    assert GO1.mass_kg == pytest.approx(12.743, abs=1e-3)
    # Unitree's leg order FR, FL, RR, RL is re-ordered by name, never assumed
    assert GO1.joint_names[:3] == ("FL_hip_joint", "FL_thigh_joint", "FL_calf_joint")
    assert GO1.foot_sites == ("FL_foot", "FR_foot", "RL_foot", "RR_foot")
    for name in robots.shipped():  # each shipped robot's folder holds its licence
        assert (SHIPPED / name / "LICENSE").read_text().strip()


def test_hyq_formula_is_within_one_percent_of_its_hand_tuned_values():
    """One formula serves both robots: HyQ's spec pins values the formula gives within 1 %."""
    pinned = HYQ.spec["defaults"]
    for f in dataclasses.fields(robots.Defaults):
        want, got = getattr(HYQ.defaults, f.name), HYQ.derived[f.name]
        if f.name == "joint_damping_ff":  # HyQ was tuned without it (the one exception)
            assert want == 0.0 and got == 1.0
            continue
        np.testing.assert_allclose(got, want, rtol=0.01, atol=1e-4, err_msg=f.name)
        assert f.name in pinned or got == want


def test_go1_defaults_come_from_the_formula():
    assert not GO1.spec["defaults"]  # nothing pinned: every default derived
    d = GO1.defaults
    assert 0 < d.kp_joint_stance < d.kp_joint and 0 < d.kd_joint
    # Froude scaling: Go1's legs are 0.61x HyQ's, so its speeds are sqrt(0.61)x
    ratio = np.sqrt(GO1.leg_length_m / HYQ.leg_length_m)
    assert d.trot_speed_mps[1] / HYQ.derived["trot_speed_mps"][1] == pytest.approx(ratio)
    assert d.contact_f_min_n == pytest.approx(
        HYQ.derived["contact_f_min_n"] * GO1.mass_kg / HYQ.mass_kg
    )
    assert d.fall_height_m < GO1.nominal_height_m < HYQ.defaults.fall_height_m


def _copy_spec(tmp_path, name="hyq", edit_spec=None, edit_mjcf=None, suffix=".toml"):
    """A user's copy of a shipped robot's folder, spec and MJCF optionally edited."""
    folder = tmp_path / f"my_{name}"
    shutil.copytree(SHIPPED / name, folder)
    spec = robot_mod.read_spec(folder / "robot.toml")
    spec["name"] = f"my_{name}"
    if edit_spec:
        edit_spec(spec)
    if edit_mjcf:
        mjcf = folder / spec["mjcf"]
        mjcf.write_text(edit_mjcf(mjcf.read_text()))
    path = folder / f"robot{suffix}"
    if suffix == ".json":
        path.write_text(json.dumps(spec))
    else:
        path.write_text(_toml(spec))
    return path


def _toml(spec: dict) -> str:
    """Minimal TOML writer for a spec (strings, numbers, lists, two table levels)."""

    def val(v):
        return json.dumps(v) if not isinstance(v, list) else "[" + ", ".join(map(val, v)) + "]"

    lines = [f"{k} = {val(v)}" for k, v in spec.items() if not isinstance(v, dict)]
    for table in ("defaults", "physics"):
        if spec.get(table):
            lines.append(f"[{table}]")
            lines += [f"{k} = {val(v)}" for k, v in spec[table].items()]
    for leg, entry in spec["legs"].items():
        lines.append(f"[legs.{leg}]")
        lines += [f"{k} = {val(v)}" for k, v in entry.items()]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_spec_file_round_trip(tmp_path, suffix):
    """A user's spec of HyQ's MJCF is the same robot under another name (TOML or JSON)."""
    mine = robots.load(_copy_spec(tmp_path, suffix=suffix))
    assert mine.name == "my_hyq" and mine != HYQ
    for key in ("q_nominal", "joint_lower", "torque_limit_nm", "com_nominal_b"):
        np.testing.assert_array_equal(getattr(mine, key), getattr(HYQ, key))
    for a, b in zip(mine.chain, HYQ.chain, strict=True):
        np.testing.assert_array_equal(a, b)
    assert mine.defaults == HYQ.defaults and mine.nominal_height_m == HYQ.nominal_height_m


def _set(path, value):
    def edit(spec):
        node = spec
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return edit


@pytest.mark.parametrize(
    "edit, field",
    [
        (_set(("legs", "LF", "joints"), ["nope", "lf_hfe_joint", "lf_kfe_joint"]),
         "legs.LF.joints[0]"),
        (_set(("legs", "RF", "foot"), "rf_toe"), "legs.RF.foot"),
        (_set(("legs", "LH", "nominal"), [0.0, 0.0, 3.0]), "legs.LH.nominal[2]"),
        (_set(("legs", "RH", "joints"), ["rh_haa_joint", "rh_hfe_joint"]), "legs.RH.joints"),
        (_set(("defaults", "kp_jiont"), 1.0), "defaults.kp_jiont"),
        (_set(("trunk",), "torso"), "trunk"),
        (_set(("colour",), "red"), "colour"),
    ],
)  # fmt: skip
def test_broken_spec_names_the_field(tmp_path, capsys, edit, field):
    path = _copy_spec(tmp_path, edit_spec=edit)
    with pytest.raises(InputError) as err:
        robot_mod.build(robot_mod.read_spec(path), str(path))
    assert err.value.field == field
    # jaxslip robot check: exit 2, one line naming the file and the field
    assert cli.main(["robot", "check", str(path), "--no-walk"]) == 2
    msg = capsys.readouterr().err
    assert field in msg and str(path) in msg and msg.count("\n") == 1


def test_users_mjcf_is_prepared_for_jaxslip(tmp_path):
    """A colliding trunk box, no ground, other options: only the feet collide, masses kept."""

    def edit(xml):
        xml = xml.replace('<geom name="ground" type="plane" size="0 0 0.05" class="ground" />', "")
        xml = xml.replace('<freejoint name="root" />', '<freejoint name="root" />\n      '
                          '<geom name="shell" type="box" size="0.4 0.2 0.1" contype="1" '
                          'conaffinity="1" mass="0" />')  # fmt: skip
        return xml.replace('timestep="0.001"', 'timestep="0.002"')

    mine = robots.load(_copy_spec(tmp_path, edit_mjcf=edit))
    model = mine.mj_model()
    colliding = {model.geom(i).name for i in range(model.ngeom)
                 if model.geom_contype[i] or model.geom_conaffinity[i]}  # fmt: skip
    assert colliding == {"ground", "lf_foot", "rf_foot", "lh_foot", "rh_foot"}
    assert model.opt.timestep == 0.001 and mine.timestep_s == 0.001
    assert mine.mass_kg == pytest.approx(HYQ.mass_kg, rel=1e-12)
    assert any("ground" in c for c in mine.spec_changes)
    assert any("only the four foot spheres" in c for c in mine.spec_changes)
    assert any("timestep" in c for c in mine.spec_changes)
    assert not HYQ.spec_changes  # the shipped model is used as it is


def test_foot_geom_must_be_a_sphere(tmp_path):
    def edit(xml):
        return xml.replace('<geom name="lf_foot" type="sphere" size="0.02175"',
                           '<geom name="lf_foot" type="capsule" size="0.02175 0.01"')  # fmt: skip

    path = _copy_spec(tmp_path, edit_mjcf=edit)
    with pytest.raises(InputError, match="must be a sphere") as err:
        robots.load(path)
    assert err.value.field == "legs.LF.foot_geom"


def test_robot_of_a_config_needs_no_mujoco_and_round_trips():
    obj = json.loads(json.dumps(GO1.to_config()))
    back = robots.from_config(obj, "c.json")
    assert back == GO1 and back.mjcf is None and back.joint_names == GO1.joint_names
    for a, b in zip(back.chain, GO1.chain, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(InputError) as err:
        robots.from_config({**obj, "chain": {**obj["chain"], "mass": [[1.0]]}}, "c.json")
    assert err.value.field == "robot.chain.mass"
    with pytest.raises(InputError, match="no model"):
        back.mj_model()


def test_manifest_records_the_robot_and_the_loader_reads_it():
    head = generate.header(generate.SimJob(GO1, "random", 2, 1.0, 0, 2, 100, 0.05, 1.0, ("q",)))
    assert head["robot"]["name"] == "go1" and head["robot"]["digest"] == GO1.digest
    assert head["labels"]["f_contact_min_n"] == GO1.defaults.label_contact_min_n
    assert (
        head["config"]["random_ranges"]["trot_speed_mps"] == list(GO1.defaults.trot_speed_mps)
        or tuple(head["config"]["random_ranges"]["trot_speed_mps"]) == GO1.defaults.trot_speed_mps
    )
    assert dataset.robot_of_manifest(json.loads(json.dumps(head))) == GO1
    assert dataset.robot_of_manifest({}) == HYQ  # datasets from before robots: HyQ's


def test_robot_check_without_walking_passes_for_shipped_robots():
    lines = []
    assert robot_check.check("go1", walk=False, out=lines.append)
    text = "\n".join(lines)
    assert "kp_height" in text and "[pass] kinematics" in text and "12.743 kg" in text


@pytest.fixture(scope="module")
def go1_walk():
    """Go1 stands 2 s and crawls and trots 2.5 s on uniform ground (one MJX compile)."""
    return robot_check.walk(GO1, seconds=2.5)


def test_go1_stands_and_walks(go1_walk):
    r = go1_walk
    assert r["valid"].all()
    n_stand = int(round(robot_check.STAND_S / GO1.timestep_s))
    h = r["base_pos_w"][0, n_stand - 1, 2]
    assert abs(h / GO1.nominal_height_m - 1) < 0.05
    weight = GO1.mass_kg * GO1.gravity_mps2
    assert r["contact_force_n"][0, n_stand // 2 : n_stand].sum(-1).mean() == pytest.approx(
        weight, rel=0.02
    )
    assert r["contact_est"][0, :n_stand].all(-1).mean() > 0.99
    after = slice(1500, None)
    for k in (1, 2):  # crawl, trot: moving forward, no false slip label on mu 1 ground
        x = r["base_pos_w"][k, after, 0]
        assert (x[-1] - x[0]) / (len(x) * GO1.timestep_s) > 0.5 * r["speed_cmd"][k]
        assert r["slip_label"][k, after].sum() <= 1e-3 * r["contact_true"][k, after].sum()
    # the trunk stays level in trot
    w, x, y, _ = (r["base_quat_w"][2, after, i] for i in range(4))
    roll = np.degrees(np.arctan2(2 * (w * x), 1 - 2 * (x * x + y * y)))
    assert np.percentile(np.abs(roll), 99) < 2.0


def test_nothing_outside_a_robot_folder_names_a_robot():
    """Code never branches on a robot's name (SPEC §13): no shipped name in the library."""
    root = pathlib.Path(robots.__file__).resolve().parents[1]
    for path in root.rglob("*.py"):
        if path.is_relative_to(root / "robots"):  # the robots' own room (DEFAULT, examples)
            continue
        text = path.read_text()
        for name in robots.shipped():
            assert f'"{name}"' not in text and f"'{name}'" not in text, (path, name)


def test_mujoco_model_of_every_shipped_robot_loads_in_mjx():
    import warnings

    from mujoco import mjx

    for name in robots.shipped():
        model = robots.load(name).mj_model()
        assert isinstance(model, mujoco.MjModel)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            mjx.put_model(model)


def test_robot_check_reports_contact_agreement_and_fails_on_a_bad_contact(go1_walk):
    """``robot check``'s crawl and trot contact lines: pass with the robot's default estimate,
    fail plainly with a deliberately bad one (touch-down at twice the robot's weight)."""
    from jaxslip.model import contact

    for model, passes in ((None, True),
                          (contact.default_contact_params(GO1)._replace(
                              f_on_n=2 * GO1.mass_kg * GO1.gravity_mps2), False)):  # fmt: skip
        lines = []
        rep = robot_check._Report(lines.append, [])
        robot_check._walk_checks(GO1, 2.5, rep, walked=go1_walk, contact_model=model)
        text = "\n".join(lines)
        assert "crawl contact" in text and "trot contact" in text, text
        failed = [name for name in rep.failed if name.endswith("contact")]
        assert (failed == []) == passes, (model, text)
        if not passes:
            assert failed == ["crawl contact", "trot contact"], text
