"""The shipped HyQ MJCF: numbers from the URDF, names, collisions, MJX load."""

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from jaxslip import robots

URDF = Path(__file__).parents[1] / "tools" / "hyq_no_sensors.urdf"


HYQ = robots.load("hyq")


@pytest.fixture(scope="module")
def model():
    return HYQ.mj_model()


def test_names_and_counts(model):
    assert model.nu == 12 and model.njnt == 13
    for name in HYQ.joint_names:
        assert model.joint(name).type == mujoco.mjtJoint.mjJNT_HINGE
    for leg in ("lf", "rf", "lh", "rh"):
        site = model.site(f"{leg}_foot")
        geom = model.geom(f"{leg}_foot")
        assert geom.type == mujoco.mjtGeom.mjGEOM_SPHERE
        assert geom.size[0] == pytest.approx(0.02175)
        np.testing.assert_allclose(site.pos, geom.pos)
    np.testing.assert_allclose(model.actuator_ctrlrange, [[-150.0, 150.0]] * 12)
    assert model.opt.timestep == pytest.approx(0.001)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    # actuator i drives joint i of joint_names
    for i, name in enumerate(HYQ.joint_names):
        assert model.actuator_trnid[i, 0] == model.joint(name).id
    assert HYQ.actuator_index == tuple(range(12)) and HYQ.qpos_index == tuple(range(7, 19))


def test_only_feet_collide_with_ground(model):
    colliding = [
        model.geom(i).name
        for i in range(model.ngeom)
        if model.geom_contype[i] or model.geom_conaffinity[i]
    ]
    assert sorted(colliding) == sorted(["ground", "lf_foot", "rf_foot", "lh_foot", "rh_foot"])
    ground = model.geom("ground").id
    for i in range(model.ngeom):
        if i == ground:
            continue
        # a geom pair collides iff (contype_a & conaffinity_b) | (contype_b & conaffinity_a)
        for j in range(model.ngeom):
            if j in (i, ground):
                continue
            assert not (model.geom_contype[i] & model.geom_conaffinity[j])


def test_inertial_numbers_match_urdf(model):
    root = ET.parse(URDF).getroot()
    links = {link.get("name"): link for link in root.findall("link")}
    for name in ["trunk"] + [
        f"{leg}_{part}"
        for leg in ("lf", "rf", "lh", "rh")
        for part in ("hipassembly", "upperleg", "lowerleg")
    ]:
        inertial = links[name].find("inertial")
        mass = float(inertial.find("mass").get("value"))
        assert model.body(name).mass[0] == pytest.approx(mass, rel=1e-9)
        com = [float(v) for v in inertial.find("origin").get("xyz").split()]
        np.testing.assert_allclose(model.body(name).ipos, com, atol=1e-6)
        i = inertial.find("inertia").attrib
        tensor = np.array(
            [
                [i["ixx"], i["ixy"], i["ixz"]],
                [i["ixy"], i["iyy"], i["iyz"]],
                [i["ixz"], i["iyz"], i["izz"]],
            ],
            dtype=float,
        )
        body = model.body(name)
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, body.iquat)
        r = r.reshape(3, 3)
        np.testing.assert_allclose(r @ np.diag(body.inertia) @ r.T, tensor, atol=2e-5)
    for joint in root.findall("joint"):
        if joint.get("type") != "revolute":
            continue
        lim = joint.find("limit")
        np.testing.assert_allclose(
            model.joint(joint.get("name")).range,
            [float(lim.get("lower")), float(lim.get("upper"))],
            atol=1e-6,
        )
        assert model.joint(joint.get("name")).damping[0] == pytest.approx(
            float(joint.find("dynamics").get("damping"))
        )
    assert model.body_mass.sum() == pytest.approx(86.774, abs=1e-3)


def test_mjx_put_model_has_no_warnings(model):
    from mujoco import mjx

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mjx.put_model(model)


@pytest.mark.parametrize("name", robots.shipped())
def test_nominal_stance_touches_ground(name):
    robot = robots.load(name)
    h = robot.nominal_height_m
    assert 0.2 < h < 0.65
    model = robot.mj_model()
    data = mujoco.MjData(model)
    data.qpos[2] = h
    data.qpos[list(robot.qpos_index)] = robot.q_nominal
    mujoco.mj_forward(model, data)
    for site in robot.foot_sites:
        assert data.site(site).xpos[2] == pytest.approx(robot.foot_radius_m, abs=1e-9)
