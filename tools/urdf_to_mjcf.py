"""Build jaxslip/robots/hyq/hyq.xml from HyQ's URDF (../shared/reference/hyq_no_sensors.urdf).

MuJoCo's own URDF importer reads the kinematic and inertial numbers (masses,
inertias, joint origins, axes, limits, damping), so none is retyped by hand.
Meshes, Gazebo extensions and transmissions are stripped first. The script
then adds what the URDF lacks: a free joint, the ground plane, feet spheres
(the only colliding geoms), foot and IMU sites, 12 torque motors, sensors and
simulator options. Run it once after changing the URDF:

    python tools/urdf_to_mjcf.py tools/hyq_no_sensors.urdf
"""

import argparse
import pathlib
import tempfile
import xml.etree.ElementTree as ET

import mujoco

LEGS = ("lf", "rf", "lh", "rh")
JOINTS = ("haa", "hfe", "kfe")
FOOT_RADIUS_M = 0.02175
TORQUE_LIMIT_NM = 150.0
# Newton solver: 4 iterations x 8 line-search steps. Under vmap MJX runs every
# iteration and line-search step for every rollout, so fewer would be faster,
# but they change the labels: 1 iteration (mujoco_playground's quadrupeds use
# 1 x 5) lets the trot slide and fall, 2 adds 8-15 % false slips on uniform
# ground, and 4 x 4 or 3 x 4 raise the slip events of the random scenario
# 1.6-3.5x (BENCHMARKS.md, "Solver settings").
SOLVER_ITERATIONS = 4
SOLVER_LS_ITERATIONS = 8


def strip_urdf(urdf_text: str) -> str:
    """Removes meshes, collisions, Gazebo and transmission elements."""
    root = ET.fromstring(urdf_text)
    for tag in ("gazebo", "transmission", "material"):
        for el in root.findall(tag):
            root.remove(el)
    foot_offset = {}
    for link in root.findall("link"):
        for tag in ("visual", "collision", "contact"):
            for el in link.findall(tag):
                link.remove(el)
    for joint in root.findall("joint"):
        name = joint.get("name")
        if name.endswith("_foot_joint"):
            foot_offset[name[:2]] = joint.find("origin").get("xyz")
    # The floating_base fixed joint and base_link (1e-6 kg) are dropped: the
    # trunk becomes the root body and the free joint goes on it.
    for joint in root.findall("joint"):
        if joint.get("name") == "floating_base" or joint.get("name").endswith("_foot_joint"):
            root.remove(joint)
    for link in root.findall("link"):
        if link.get("name") == "base_link" or link.get("name").endswith("_foot"):
            root.remove(link)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(
        mj, "compiler", {"discardvisual": "true", "fusestatic": "false", "balanceinertia": "false"}
    )
    return ET.tostring(root, encoding="unicode"), foot_offset


def build(urdf_path: pathlib.Path) -> str:
    text, foot_offset = strip_urdf(urdf_path.read_text())
    model = mujoco.MjModel.from_xml_string(text)
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "raw.xml"
        mujoco.mj_saveLastXML(str(out), model)
        raw = ET.parse(out).getroot()

    world = raw.find("worldbody")
    trunk = world.find("body")
    assert trunk.get("name") == "trunk", trunk.get("name")
    # Trunk origin at the standing height (nominal stance, feet on the ground).
    trunk.set("pos", "0 0 0.606")
    trunk.insert(0, ET.Element("freejoint", {"name": "root"}))
    ET.SubElement(trunk, "site", {"name": "imu", "pos": "0 0 0", "size": "0.01"})
    ET.SubElement(
        trunk,
        "geom",
        {
            "name": "trunk_visual",
            "type": "box",
            "size": "0.4 0.2 0.08",
            "contype": "0",
            "conaffinity": "0",
            "group": "1",
            "mass": "0",
            "rgba": "0.3 0.3 0.8 0.6",
        },
    )
    for body in trunk.iter("body"):
        name = body.get("name")
        if name.endswith("_lowerleg"):
            leg = name[:2]
            ET.SubElement(
                body, "site", {"name": f"{leg}_foot", "pos": foot_offset[leg], "size": "0.01"}
            )
            ET.SubElement(
                body,
                "geom",
                {
                    "name": f"{leg}_foot",
                    "type": "sphere",
                    "size": str(FOOT_RADIUS_M),
                    "pos": foot_offset[leg],
                    "mass": "0",
                    "class": "foot",
                },
            )
    for joint in trunk.iter("joint"):
        # The URDF's "velocity" limit has no MJCF equivalent; ranges and damping stay.
        joint.attrib.pop("actuatorfrcrange", None)
    world.insert(
        0,
        ET.Element(
            "geom", {"name": "ground", "type": "plane", "size": "0 0 0.05", "class": "ground"}
        ),
    )
    world.insert(0, ET.Element("light", {"pos": "0 0 3", "dir": "0 0 -1", "directional": "true"}))

    mj = ET.Element("mujoco", {"model": "hyq"})
    ET.SubElement(mj, "compiler", {"angle": "radian", "autolimits": "true"})
    ET.SubElement(
        mj,
        "option",
        {
            "timestep": "0.001",
            "cone": "elliptic",
            "integrator": "Euler",
            "iterations": str(SOLVER_ITERATIONS),
            "ls_iterations": str(SOLVER_LS_ITERATIONS),
        },
    )
    default = ET.SubElement(mj, "default")
    # Only the feet collide, and only with the ground: feet are contype 1 /
    # conaffinity 0, the ground contype 0 / conaffinity 1, other geoms 0 / 0.
    ET.SubElement(default, "geom", {"contype": "0", "conaffinity": "0"})
    foot = ET.SubElement(default, "default", {"class": "foot"})
    ET.SubElement(
        foot,
        "geom",
        {
            "contype": "1",
            "conaffinity": "0",
            "condim": "3",
            "friction": "1.0 0.005 0.0001",
            "priority": "1",
            "rgba": "0.1 0.1 0.1 1",
        },
    )
    ground = ET.SubElement(default, "default", {"class": "ground"})
    ET.SubElement(
        ground,
        "geom",
        {
            "contype": "0",
            "conaffinity": "1",
            "condim": "3",
            "friction": "1.0 0.005 0.0001",
            "rgba": "0.6 0.6 0.6 1",
        },
    )
    for el in raw:
        if el.tag in ("compiler", "option", "size", "default"):
            continue
        mj.append(el)

    act = ET.SubElement(mj, "actuator")
    sens = ET.SubElement(mj, "sensor")
    for leg in LEGS:
        for j in JOINTS:
            ET.SubElement(
                act,
                "motor",
                {
                    "name": f"{leg}_{j}_motor",
                    "joint": f"{leg}_{j}_joint",
                    "ctrlrange": f"{-TORQUE_LIMIT_NM} {TORQUE_LIMIT_NM}",
                    "gear": "1",
                },
            )
    ET.SubElement(sens, "gyro", {"name": "imu_gyro", "site": "imu"})
    ET.SubElement(sens, "accelerometer", {"name": "imu_acc", "site": "imu"})
    ET.SubElement(sens, "framequat", {"name": "imu_quat", "objtype": "site", "objname": "imu"})
    for kind in ("jointpos", "jointvel"):
        for leg in LEGS:
            for j in JOINTS:
                ET.SubElement(
                    sens, kind, {"name": f"{leg}_{j}_{kind[5:]}", "joint": f"{leg}_{j}_joint"}
                )
    for leg in LEGS:
        for j in JOINTS:
            ET.SubElement(
                sens, "actuatorfrc", {"name": f"{leg}_{j}_torque", "actuator": f"{leg}_{j}_motor"}
            )
    ET.indent(mj, space="  ")
    header = (
        "<!-- HyQ for jaxslip. Generated by tools/urdf_to_mjcf.py from\n"
        "     hyq_no_sensors.urdf (HyQ description, Apache-2.0, IIT).\n"
        "     Kinematic and inertial numbers are the URDF's. Do not edit by hand. -->\n"
    )
    return header + ET.tostring(mj, encoding="unicode") + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("urdf", type=pathlib.Path)
    parser.add_argument(
        "--out",
        type=pathlib.Path,
        default=pathlib.Path(__file__).parents[1] / "jaxslip/robots/hyq/hyq.xml",
    )
    args = parser.parse_args()
    xml = build(args.urdf)
    args.out.write_text(xml)
    model = mujoco.MjModel.from_xml_path(str(args.out))
    mass = sum(model.body_mass)
    print(
        f"wrote {args.out}: nbody={model.nbody} njnt={model.njnt} nu={model.nu} mass={mass:.3f} kg"
    )


if __name__ == "__main__":
    main()
