"""Prints the Go1 model's numbers and stands it for 2 s in C MuJoCo.

Reads jaxslip/robots/go1/robot.toml and the MJCF it names (no jaxslip
imports): masses, CoM and feet at the nominal pose, nominal trunk height,
leg lengths, joint ranges, joint damping/armature/friction loss and torque
limits; then holds the nominal pose with a joint PD plus static
feed-forward (gravity of the legs and a quarter of the weight on each foot)
and reports trunk height, roll, pitch and the feet's normal forces.

    python tools/check_go1.py [--kp 40 --kd 1 --seconds 2]
"""

import argparse
import pathlib
import tomllib

import mujoco
import numpy as np

ROOT = pathlib.Path(__file__).parents[1]
SPEC = ROOT / "jaxslip/robots/go1/robot.toml"
HYQ = ROOT / "jaxslip/model/hyq.xml"
LEGS = ("LF", "RF", "LH", "RH")


def load(spec_path: pathlib.Path):
    spec = tomllib.loads(spec_path.read_text())
    model = mujoco.MjModel.from_xml_path(str(spec_path.parent / spec["mjcf"]))
    joints = [j for leg in LEGS for j in spec["legs"][leg]["joints"]]
    feet = [spec["legs"][leg]["foot"] for leg in LEGS]
    q_nom = np.array([v for leg in LEGS for v in spec["legs"][leg]["nominal"]])
    return spec, model, joints, feet, q_nom


def set_pose(model, data, joints, q, trunk_z=0.0):
    data.qpos[:] = model.qpos0
    data.qpos[:3] = (0.0, 0.0, trunk_z)
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    for name, v in zip(joints, q, strict=True):
        data.qpos[model.joint(name).qposadr[0]] = v
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)


def roll_pitch(quat):
    w, x, y, z = quat
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", type=pathlib.Path, default=SPEC)
    parser.add_argument("--kp", type=float, default=40.0, help="joint stiffness [Nm/rad]")
    parser.add_argument("--kd", type=float, default=1.0, help="joint damping [Nm s/rad]")
    parser.add_argument("--seconds", type=float, default=2.0)
    args = parser.parse_args()
    np.set_printoptions(precision=4, suppress=True, floatmode="fixed")

    spec, model, joints, feet, q_nom = load(args.spec)
    data = mujoco.MjData(model)
    trunk = model.body(spec["trunk"])
    radius = spec["foot_radius"]
    g = -model.opt.gravity[2]
    mass = float(np.sum(model.body_mass))
    print(f"model {spec['name']}: nq={model.nq} nv={model.nv} nu={model.nu} ngeom={model.ngeom}")
    print(f"total mass {mass:.4f} kg, trunk {trunk.mass[0]:.4f} kg, weight {mass * g:.2f} N")
    if HYQ.exists():
        hyq_mass = float(np.sum(mujoco.MjModel.from_xml_path(str(HYQ)).body_mass))
        print(f"HyQ total mass {hyq_mass:.3f} kg (Go1/HyQ = {mass / hyq_mass:.3f})")
    for name in feet:
        assert model.geom(name).size[0] == radius, name
        assert model.site(name).bodyid[0] == model.geom(name).bodyid[0], name
        np.testing.assert_array_equal(model.site(name).pos, model.geom(name).pos)

    # Nominal pose, trunk at the origin (world frame = trunk frame).
    set_pose(model, data, joints, q_nom)
    com = data.subtree_com[trunk.id]
    print(f"CoM at the nominal pose, trunk frame [m]: {com}")
    feet_b = np.array([data.site(n).xpos for n in feet])
    height = float(-feet_b[:, 2].mean() + radius)
    print(f"nominal trunk height (foot spheres on flat ground): {height:.4f} m")
    print("leg    foot in trunk frame [m]         foot - thigh joint (x, y) [m]   thigh  calf [m]")
    for k, leg in enumerate(LEGS):
        hip, thigh, calf = (model.joint(j) for j in joints[3 * k : 3 * k + 3])
        thigh_anchor = data.xanchor[thigh.id]
        l_thigh = np.linalg.norm(model.body(calf.bodyid[0]).pos)
        l_calf = np.linalg.norm(model.site(feet[k]).pos)
        print(
            f"{leg}={feet[k][:2]}  {feet_b[k]}  {(feet_b[k] - thigh_anchor)[:2]}"
            f"          {l_thigh:.4f} {l_calf:.4f}"
        )
    hip_pos = np.array([model.body(model.joint(joints[3 * k]).bodyid[0]).pos for k in range(4)])
    thigh_off = np.array(
        [model.body(model.joint(joints[3 * k + 1]).bodyid[0]).pos for k in range(4)]
    )
    print(f"hip joints in trunk frame [m]:\n{hip_pos}")
    print(f"thigh joints from hip joints [m]:\n{thigh_off}")
    print("joint             range [rad]         axis     damping armature frictionloss", end="")
    print("  torque [Nm]")
    for name, q in zip(joints, q_nom, strict=True):
        j = model.joint(name)
        act = [a for a in range(model.nu) if model.actuator_trnid[a, 0] == j.id]
        assert len(act) == 1, name
        lo, hi = j.range
        assert lo < q < hi, (name, q, j.range)
        dof = j.dofadr[0]
        print(
            f"{name:16s} [{lo:+.3f}, {hi:+.3f}]  {j.axis}  {model.dof_damping[dof]:.2f}    "
            f"{model.dof_armature[dof]:.3f}    {model.dof_frictionloss[dof]:.2f}        "
            f"{model.actuator_ctrlrange[act[0]]}"
        )

    # Stand: start with the feet just touching, hold q_nom with PD + feed-forward.
    set_pose(model, data, joints, q_nom, trunk_z=height)
    qadr = np.array([model.joint(j).qposadr[0] for j in joints])
    dadr = np.array([model.joint(j).dofadr[0] for j in joints])
    act = np.array(
        [next(a for a in range(model.nu) if model.actuator_trnid[a, 0] == model.joint(j).id)
         for j in joints]
    )  # fmt: skip
    jac = np.zeros((3, model.nv))
    tau_ff = data.qfrc_bias[dadr].copy()
    for name in feet:
        mujoco.mj_jacSite(model, data, jac, None, model.site(name).id)
        tau_ff -= jac[:, dadr].T @ np.array([0.0, 0.0, mass * g / 4])
    print(f"feed-forward torques at the nominal pose [Nm]: {tau_ff}")
    lim = model.actuator_ctrlrange[act]
    peak = np.zeros(len(joints))
    for _ in range(int(round(args.seconds / model.opt.timestep))):
        q, qd = data.qpos[qadr], data.qvel[dadr]
        tau = tau_ff + args.kp * (q_nom - q) - args.kd * qd
        data.ctrl[act] = np.clip(tau, lim[:, 0], lim[:, 1])
        peak = np.maximum(peak, np.abs(data.ctrl[act]))
        mujoco.mj_step(model, data)

    roll, pitch = roll_pitch(data.qpos[3:7])
    print(f"after {data.time:.3f} s (Kp {args.kp}, Kd {args.kd}):")
    print(
        f"  trunk height {data.qpos[2]:.4f} m (nominal {height:.4f}), "
        f"roll {np.degrees(roll):+.3f} deg, pitch {np.degrees(pitch):+.3f} deg, "
        f"xy drift {np.linalg.norm(data.qpos[:2]) * 1e3:.2f} mm"
    )
    print(f"  joint error q - q_nom [rad]: {data.qpos[qadr] - q_nom}")
    print(f"  peak |tau| [Nm]: {peak}")
    force = np.zeros(6)
    normal = {}
    foot_geoms = {model.geom(n).id: n for n in feet}
    for i in range(data.ncon):
        c = data.contact[i]
        geom = c.geom1 if c.geom1 in foot_geoms else c.geom2
        mujoco.mj_contactForce(model, data, i, force)
        normal[foot_geoms[geom]] = normal.get(foot_geoms[geom], 0.0) + force[0]
    total = sum(normal.values())
    for name in feet:
        print(f"  {name}: normal force {normal.get(name, 0.0):7.3f} N")
    print(f"  sum {total:.3f} N vs m g {mass * g:.3f} N (ratio {total / (mass * g):.4f})")


if __name__ == "__main__":
    main()
