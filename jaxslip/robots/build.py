"""A ``Robot`` from a checked spec (SPEC §13): ``build``, reading MuJoCo's compiled model.

``build`` prepares the spec's MJCF (``jaxslip.robots.mjcf``), compiles it, finds
the spec's names in it, reads each leg's kinematic and inertial chain
(``extract_chain``, fixed bodies folded in), the motors, the joint ranges, and
the numbers of the nominal pose, and derives the defaults from them
(``jaxslip.robots.defaults``). With ``mjcf``, the only module of
``jaxslip.robots`` that uses MuJoCo, imported inside the functions that need it.
"""

import hashlib
import json

import numpy as np

from jaxslip import rotations, schema
from jaxslip.errors import InputError
from jaxslip.robots.defaults import _defaults, derive_defaults
from jaxslip.robots.mjcf import _body_path, _prepare, mj_model
from jaxslip.robots.robot import (
    CHAIN_SHAPES,
    Chain,
    Robot,
    _readonly,
    _swing_leg_inertia,
    chain_leg_length,
)


def build(spec: dict, source: str) -> Robot:
    """The ``Robot`` of a checked spec (``read_spec``) found at ``source``.

    In steps: the prepared MJCF (``_prepare``), the names of the spec in its model
    (``_model_ids``), the legs' chains (``extract_chain``), the motors
    (``_actuators``), the joints' ranges and nominal pose (``_joint_ranges``), the
    numbers at that pose (``_pose_numbers``), then the defaults (``derive_defaults``,
    the spec's overrides applied).

    Raises:
      InputError: a name of the spec missing from the MJCF, or a leg that is
        not a 3-joint chain, naming the spec's field.
    """
    mjcf, changes, legs_feet = _prepare(spec, source)
    model = mj_model(mjcf)
    trunk, joint_ids, sites, geoms = _model_ids(model, spec, legs_feet, source)
    flat = [j for leg in joint_ids for j in leg]
    chain = extract_chain(model, joint_ids, trunk, sites, source)
    act, lim = _actuators(model, joint_ids, source)
    joint_range, q_nominal = _joint_ranges(model, flat, spec, source)
    qpos_index = tuple(int(model.jnt_qposadr[j]) for j in flat)
    dof_index = tuple(int(model.jnt_dofadr[j]) for j in flat)
    foot_radius, nominal_height, com, inertia, feet_b = _pose_numbers(
        model, trunk, sites, geoms, qpos_index, q_nominal
    )
    mass = float(model.body_mass[1:].sum())
    leg_length = chain_leg_length(chain)
    gravity = float(np.linalg.norm(model.opt.gravity))
    numbers = {
        "mass_kg": mass,
        "leg_length_m": leg_length,
        "nominal_height_m": nominal_height,
        "gravity_mps2": gravity,
        "inertia_rp": 0.5 * (inertia[0, 0] + inertia[1, 1]),
        "leg_inertia": _swing_leg_inertia(chain, q_nominal)
        + float(np.mean(model.dof_armature[list(dof_index)][1::3])),
        "com_z_b_m": float(com[2]),
        "front_feet_x_m": float(np.mean(feet_b[:2, 0])),
    }
    derived = derive_defaults(numbers)
    defaults = _defaults(derived, spec["defaults"], source)
    ro = _readonly
    return Robot(
        name=spec["name"],
        digest=_digest(mjcf, spec),
        joint_names=tuple(model.joint(j).name for j in flat),
        foot_sites=tuple(model.site(s).name for s in sites),
        foot_geoms=tuple(model.geom(g).name for g in geoms),
        trunk_body=spec["trunk"],
        ground_geom=spec["ground"],
        q_nominal=ro(q_nominal),
        joint_lower=ro(joint_range[:, 0]),
        joint_upper=ro(joint_range[:, 1]),
        torque_limit_nm=ro(np.asarray(lim, np.float64)),
        joint_damping=ro(model.dof_damping[list(dof_index)].astype(np.float64)),
        joint_frictionloss=ro(model.dof_frictionloss[list(dof_index)].astype(np.float64)),
        joint_armature=ro(model.dof_armature[list(dof_index)].astype(np.float64)),
        timestep_s=float(model.opt.timestep),
        gravity_mps2=gravity,
        foot_radius_m=foot_radius,
        mass_kg=mass,
        com_nominal_b=ro(com),
        inertia_nominal_b=ro(inertia),
        nominal_height_m=nominal_height,
        contact_f_min_n=defaults.contact_f_min_n,
        leg_length_m=leg_length,
        chain=chain,
        qpos_index=qpos_index,
        dof_index=dof_index,
        actuator_index=tuple(act),
        defaults=defaults,
        derived=derived,
        mjcf=mjcf,
        spec=spec,
        spec_changes=tuple(changes),
    )


def _model_ids(model, spec: dict, legs_feet: list[dict], source: str):
    """``build``'s ids of the spec's names: trunk body, (4, 3) joints, (4,) foot sites and geoms.

    Raises:
      InputError: a name missing from the model, a joint named twice, or a trunk
        that does not hold the model's only free joint (first in qpos).
    """
    import mujoco

    trunk = _name_id(model, "body", spec["trunk"], source, "trunk")
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1 or model.jnt_bodyid[free[0]] != trunk or model.jnt_qposadr[free[0]] != 0:
        raise InputError(source, "trunk", f"body {spec['trunk']!r} must hold the model's only "
                         "free joint, first in qpos")  # fmt: skip
    legs = [spec["legs"][leg] for leg in schema.LEGS]
    joint_ids = [[_name_id(model, "joint", n, source, f"legs.{leg}.joints[{k}]")
                  for k, n in enumerate(e["joints"])]
                 for leg, e in zip(schema.LEGS, legs, strict=True)]  # fmt: skip
    flat = [j for leg in joint_ids for j in leg]
    if len(set(flat)) != 12:
        raise InputError(source, "legs", "a joint is named twice")
    sites = [_name_id(model, "site", f["site"], source, f"legs.{leg}.foot")
             for leg, f in zip(schema.LEGS, legs_feet, strict=True)]  # fmt: skip
    geoms = [_name_id(model, "geom", f["geom"], source, f"legs.{leg}.foot_geom")
             for leg, f in zip(schema.LEGS, legs_feet, strict=True)]  # fmt: skip
    _name_id(model, "geom", spec["ground"], source, "ground")
    return trunk, joint_ids, sites, geoms


def _actuators(model, joint_ids: list[list[int]], source: str) -> tuple[list[int], list[float]]:
    """``build``'s actuator of each joint (one torque motor, gear 1) and its torque limit [Nm].

    Raises:
      InputError: a joint without exactly one such motor, a model of other than 12
        actuators, or a motor without a ctrlrange.
    """
    import mujoco

    act = []
    for leg, jids in zip(schema.LEGS, joint_ids, strict=True):
        for k, j in enumerate(jids):
            hits = [a for a in range(model.nu)
                    if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                    and model.actuator_trnid[a, 0] == j]  # fmt: skip
            field = f"legs.{leg}.joints[{k}]"
            if len(hits) != 1:
                raise InputError(source, field, f"joint {model.joint(j).name!r} needs exactly one "
                                 f"actuator, has {len(hits)}")  # fmt: skip
            a = hits[0]
            if (model.actuator_gear[a, 0] != 1.0 or model.actuator_biastype[a] != 0
                    or model.actuator_gainprm[a, 0] != 1.0):  # fmt: skip
                raise InputError(source, field, f"actuator {model.actuator(a).name!r} must be a "
                                 "torque motor with gear 1")  # fmt: skip
            act.append(a)
    if model.nu != 12:
        raise InputError(source, "legs", f"the MJCF has {model.nu} actuators, jaxslip drives 12")
    lim = []
    for a in act:
        if model.actuator_ctrllimited[a]:
            lo, hi = model.actuator_ctrlrange[a]
            lim.append(min(-lo, hi))
        else:
            raise InputError(source, "legs", f"actuator {model.actuator(a).name!r} needs a "
                             "ctrlrange (the torque limit)")  # fmt: skip
    return act, lim


def _joint_ranges(model, flat: list[int], spec: dict, source: str):
    """``build``'s (12, 2) joint ranges [rad] (unlimited: ±pi) and (12,) nominal pose [rad].

    Raises:
      InputError: a nominal angle outside its joint's range.
    """
    legs = [spec["legs"][leg] for leg in schema.LEGS]
    joint_range = np.array([model.jnt_range[j] if model.jnt_limited[j] else (-np.pi, np.pi)
                            for j in flat], np.float64)  # fmt: skip
    q_nominal = np.array([x for e in legs for x in e["nominal"]], np.float64)
    for i, j in enumerate(flat):
        if not joint_range[i, 0] <= q_nominal[i] <= joint_range[i, 1]:
            leg = schema.LEGS[i // 3]
            raise InputError(source, f"legs.{leg}.nominal[{i % 3}]",
                             f"{q_nominal[i]} is outside joint {model.joint(j).name!r}'s range "
                             f"{tuple(joint_range[i])}")  # fmt: skip
    return joint_range, q_nominal


def _pose_numbers(model, trunk: int, sites: list[int], geoms: list[int], qpos_index: tuple,
                  q_nominal: np.ndarray):  # fmt: skip
    """``build``'s numbers of the nominal pose, the trunk at the origin, level.

    Returns:
      foot radius [m], nominal trunk height [m] (the feet on flat ground), CoM in B
      (3,) [m], whole-body inertia about the CoM in B (3, 3) [kg m^2], (4, 3) feet in B [m].
    """
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[:7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)  # trunk at the origin, level
    data.qpos[list(qpos_index)] = q_nominal
    mujoco.mj_kinematics(model, data)
    foot_radius = float(np.mean(model.geom_size[geoms, 0]))
    z_feet = np.array([data.site_xpos[s][2] for s in sites])
    nominal_height = float(-z_feet.mean() + foot_radius)
    mujoco.mj_comPos(model, data)
    com = data.subtree_com[trunk] - data.xpos[trunk]
    inertia = np.zeros((3, 3))
    for b in range(1, model.nbody):
        r = data.ximat[b].reshape(3, 3)
        d = data.xipos[b] - data.subtree_com[trunk]
        m = float(model.body_mass[b])
        inertia += r @ np.diag(model.body_inertia[b]) @ r.T + m * (
            d @ d * np.eye(3) - np.outer(d, d)
        )
    feet_b = np.array([data.site_xpos[s] for s in sites]) - data.xpos[trunk]
    return foot_radius, nominal_height, com, inertia, feet_b


def _name_id(model, kind, name: str, source: str, field: str) -> int:
    import mujoco

    obj = {"joint": mujoco.mjtObj.mjOBJ_JOINT, "body": mujoco.mjtObj.mjOBJ_BODY,
           "site": mujoco.mjtObj.mjOBJ_SITE, "geom": mujoco.mjtObj.mjOBJ_GEOM}[kind]  # fmt: skip
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise InputError(source, field, f"no {kind} named {name!r} in the MJCF")
    return i


def _compose(model, bodies: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Position and rotation of the last of ``bodies`` in the frame of the first's parent."""
    pos, rot = None, None
    for b in bodies:
        p = model.body_pos[b].astype(np.float64).copy()
        r = rotations.quat_to_mat(model.body_quat[b].astype(np.float64))
        if pos is None:
            pos, rot = p, r
        else:
            pos, rot = pos + rot @ p, rot @ r
    return pos, rot


def extract_chain(model, joint_ids: list[list[int]], trunk: int, foot_sites: list[int],
                  source: str) -> Chain:  # fmt: skip
    """The legs' chains from a compiled model (``Chain``'s frames), with fixed bodies folded in.

    Each leg: trunk -> joint 0's body -> joint 1's body -> joint 2's body, each
    a hinge (revolute) with reference angle 0; bodies without joints in between
    are composed into the offsets, and jointless bodies below a link (e.g. a
    foot body) add their mass and inertia to it. Where every joint sits at its
    body's origin and each link is one body (HyQ), the arithmetic is exactly
    the body offsets' (no forward-kinematics round-off).

    Raises:
      InputError: a leg that is not such a chain (naming the joint).
    """
    import mujoco

    out = {k: [] for k in Chain._fields}
    for leg, jids, site in zip(schema.LEGS, joint_ids, foot_sites, strict=True):
        parent, parent_anchor = trunk, np.zeros(3)
        link_bodies = []
        for k, j in enumerate(jids):
            name = model.joint(j).name
            field = f"legs.{leg}.joints[{k}]"
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise InputError(source, field, f"joint {name!r} must be a hinge")
            if model.qpos0[model.jnt_qposadr[j]] != 0.0:
                raise InputError(source, field, f"joint {name!r} must have ref 0")
            body = int(model.jnt_bodyid[j])
            path = _body_path(model, parent, body)
            if not path:
                raise InputError(source, field, f"joint {name!r} is not below the previous "
                                 "link of its leg")  # fmt: skip
            for b in path:
                nj = model.body_jntnum[b]
                if nj != (1 if b == body else 0):
                    raise InputError(
                        source,
                        field,
                        f"body {model.body(b).name!r} must hold "
                        f"{'only joint ' + repr(name) if b == body else 'no joint'}",
                    )
            pos, rot = _compose(model, path)
            anchor = model.jnt_pos[j].astype(np.float64)
            out_pos = (
                pos + rot @ anchor - parent_anchor if anchor.any() or parent_anchor.any() else pos
            )
            out["body_pos"].append(out_pos)
            out["body_rot"].append(rot)
            out["joint_axis"].append(model.jnt_axis[j].astype(np.float64).copy())
            link_bodies.append((body, anchor))
            parent, parent_anchor = body, anchor
        # feet
        sbody = int(model.site_bodyid[site])
        last, anchor = link_bodies[-1]
        spath = _body_path(model, last, sbody) if sbody != last else []
        if sbody != last and not spath:
            raise InputError(source, f"legs.{leg}.foot", "the foot site must be on the knee's "
                             "link or a body fixed to it")  # fmt: skip
        if any(model.body_jntnum[b] for b in spath):
            raise InputError(source, f"legs.{leg}.foot", "a joint between knee and foot")
        spos = model.site_pos[site].astype(np.float64)
        if spath:
            p, r = _compose(model, spath)
            spos = p + r @ spos
        out["foot_pos"].append(spos - anchor if anchor.any() else spos.copy())
        # link inertias (with fixed descendants folded in)
        chain_bodies = {b for b, _ in link_bodies}
        for body, anchor in link_bodies:
            mass, com, inertia = _link_inertia(model, body, chain_bodies)
            out["mass"].append(mass)
            out["com"].append(com - anchor if anchor.any() else com)
            out["inertia"].append(inertia)
    return Chain(**{k: _readonly(np.asarray(v, np.float64).reshape(CHAIN_SHAPES[k]))
                    for k, v in out.items()})  # fmt: skip


def _link_inertia(model, body: int, chain_bodies: set) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, COM and inertia about the COM (link frame) of a link and its fixed descendants."""
    parts = [(body, np.zeros(3), np.eye(3))]
    stack = [(b, body) for b in range(model.nbody) if model.body_parentid[b] == body and b != body]
    while stack:
        b, _ = stack.pop()
        if b in chain_bodies or model.body_jntnum[b] > 0:
            continue
        p, r = _compose(model, _body_path(model, body, b))
        parts.append((b, p, r))
        stack += [(c, b) for c in range(model.nbody) if model.body_parentid[c] == b and c != b]
    if len(parts) == 1:  # one body: its own numbers exactly
        r_i = rotations.quat_to_mat(model.body_iquat[body].astype(np.float64))
        inertia = r_i @ np.diag(model.body_inertia[body].astype(np.float64)) @ r_i.T
        return (
            float(model.body_mass[body]),
            model.body_ipos[body].astype(np.float64).copy(),
            inertia,
        )
    mass = sum(float(model.body_mass[b]) for b, _, _ in parts)
    coms = [p + r @ model.body_ipos[b] for b, p, r in parts]
    com = sum(float(model.body_mass[b]) * c for (b, _, _), c in zip(parts, coms, strict=True))
    com = com / mass if mass > 0 else np.zeros(3)
    inertia = np.zeros((3, 3))
    for (b, _, r), c in zip(parts, coms, strict=True):
        r_i = r @ rotations.quat_to_mat(model.body_iquat[b].astype(np.float64))
        d = c - com
        m = float(model.body_mass[b])
        inertia += r_i @ np.diag(model.body_inertia[b]) @ r_i.T + m * (
            d @ d * np.eye(3) - np.outer(d, d)
        )
    return mass, com, inertia


def _digest(mjcf: str, spec: dict) -> str:
    h = hashlib.sha256()
    h.update(mjcf.encode())
    h.update(json.dumps(spec, sort_keys=True).encode())
    return h.hexdigest()[:16]


__all__ = ["build", "extract_chain"]
