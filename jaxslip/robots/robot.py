"""The robot as a value (SPEC §13): ``Robot``, plain data read once from an MJCF and a spec.

A ``Robot`` holds everything robot-specific that jaxslip needs: the MJCF text
(with only the four foot spheres colliding with the ground), the map from the
robot's joint, foot and trunk names to jaxslip's order (legs LF, RF, LH, RH;
per leg hip abduction, hip flexion, knee), the nominal pose, limits, timestep,
mass, centre of mass and inertia, the nominal trunk height, each leg's kinematic
chain as plain arrays (``Chain``), and the per-robot defaults (controller gains,
gait ranges, contact thresholds; ``jaxslip.robots.defaults``) derived from mass,
inertia and leg length by one formula, which the spec may override.

A robot is frozen and hashable (by its digest, a hash of its MJCF and spec), so
it is a static argument under ``jax.jit``; code never branches on its name.
Everything numeric is read from MuJoCo once, by ``jaxslip.robots.build`` (with
``jaxslip.robots.mjcf``, the only modules here that use ``mujoco``); a robot read
back from a config (``from_config``, this module) has no MJCF and serves the
runtime (kinematics, contact from torques), which runs without MuJoCo: this
module imports neither. The spec file itself is read by ``jaxslip.robots.spec``.
"""

import dataclasses
import functools
import json
import math
from typing import Any, NamedTuple

import numpy as np

from jaxslip import schema
from jaxslip.errors import InputError
from jaxslip.robots.defaults import Defaults, _is_number


class Chain(NamedTuple):
    """The four legs' serial chains (numpy float64), each trunk -> 3 links -> foot.

    Link k's frame sits at joint k's anchor with its body's axes; angles are
    the joints' (rotation about ``joint_axis`` by q from the pose q = 0).

    Attributes:
      body_pos: (4, 3, 3) origin of link k's frame in link k-1's (link -1: B) [m].
      body_rot: (4, 3, 3, 3) orientation of link k's frame in link k-1's at q = 0.
      joint_axis: (4, 3, 3) joint k's axis in link k's frame (unit).
      foot_pos: (4, 3) the foot sphere's centre in link 2's frame [m].
      mass: (4, 3) link masses [kg].
      com: (4, 3, 3) link centres of mass in the link frame [m].
      inertia: (4, 3, 3, 3) link inertia about its COM in the link frame [kg m^2].
    """

    body_pos: np.ndarray
    body_rot: np.ndarray
    joint_axis: np.ndarray
    foot_pos: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray


# Chain's fields and their shapes, in field order
CHAIN_SHAPES = {
    "body_pos": (4, 3, 3),
    "body_rot": (4, 3, 3, 3),
    "joint_axis": (4, 3, 3),
    "foot_pos": (4, 3),
    "mass": (4, 3),
    "com": (4, 3, 3),
    "inertia": (4, 3, 3, 3),
}


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """A quadruped as plain data (module docstring). Equal and hashed by its ``digest``.

    Attributes:
      name: the robot's name (from its spec; informative: code never branches on it).
      digest: sha256 of the MJCF and the spec (first 16 hex digits).
      joint_names: (12,) the robot's joint names in jaxslip's order.
      foot_sites: (4,) site names at the foot spheres' centres.
      foot_geoms: (4,) the foot sphere geoms.
      trunk_body: the trunk body (frame B, with the free joint).
      ground_geom: the ground plane geom.
      q_nominal: (12,) nominal standing pose [rad].
      joint_lower, joint_upper: (12,) joint limits [rad].
      torque_limit_nm: (12,) motor torque limits [Nm].
      joint_damping: (12,) viscous joint damping of the model [Nm s/rad].
      joint_frictionloss: (12,) the model's joint friction loss (dry friction) [Nm].
      joint_armature: (12,) the joints' armature (reflected rotor inertia) [kg m^2].
      timestep_s: physics and control step [s].
      gravity_mps2: ||g|| [m/s^2].
      foot_radius_m: foot sphere radius [m].
      mass_kg: total mass [kg].
      com_nominal_b: (3,) CoM in B at the nominal pose [m].
      inertia_nominal_b: (3, 3) whole-body inertia about the CoM in B at the nominal pose.
      nominal_height_m: trunk origin height at which the nominal pose's feet touch flat ground.
      contact_f_min_n: the default F_min of the contact estimate from torques [N]
        (``defaults.contact_f_min_n``; kept by a robot read from a config).
      leg_length_m: thigh + shank length (hip flexion joint to knee to foot centre), mean.
      chain: the legs' kinematic and inertial chains (``Chain``).
      qpos_index, dof_index, actuator_index: (12,) where jaxslip's joints sit in
        MuJoCo's qpos, qvel and ctrl.
      defaults: ``Defaults`` (derived, spec overrides applied).
      derived: the formula's values before the overrides (``robot check`` shows both).
      mjcf: the MJCF text the simulator builds its model from (None for a robot
        read from a config: runtime only).
      spec_changes: what ``prepare_mjcf`` changed in the spec's MJCF (empty: nothing).
      spec: the spec as read (JSON-ready), for provenance.
    """

    name: str
    digest: str
    joint_names: tuple[str, ...]
    foot_sites: tuple[str, ...]
    foot_geoms: tuple[str, ...]
    trunk_body: str
    ground_geom: str
    q_nominal: np.ndarray
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    torque_limit_nm: np.ndarray
    joint_damping: np.ndarray
    joint_frictionloss: np.ndarray
    joint_armature: np.ndarray
    timestep_s: float
    gravity_mps2: float
    foot_radius_m: float
    mass_kg: float
    com_nominal_b: np.ndarray
    inertia_nominal_b: np.ndarray
    nominal_height_m: float
    contact_f_min_n: float
    leg_length_m: float
    chain: Chain
    qpos_index: tuple[int, ...]
    dof_index: tuple[int, ...]
    actuator_index: tuple[int, ...]
    defaults: Defaults
    derived: dict
    mjcf: str | None = None
    spec: dict = dataclasses.field(default_factory=dict)
    spec_changes: tuple[str, ...] = ()

    def __hash__(self) -> int:
        return hash((self.name, self.digest))

    def __eq__(self, other) -> bool:
        if not isinstance(other, Robot):
            return NotImplemented
        return (self.name, self.digest) == (other.name, other.digest)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, digest={self.digest!r})"

    @property
    def ref(self) -> dict:
        """What datasets and configs record of the robot: name and digest."""
        return {"name": self.name, "digest": self.digest}

    def mj_model(self):
        """A new ``mujoco.MjModel`` of the robot (its MJCF, collision reduced to the feet)."""
        if self.mjcf is None:
            raise InputError(self.name, "mjcf", "this robot came from a config: it has no model")
        from jaxslip.robots import mjcf  # the MuJoCo side, loaded on demand (not by the runtime)

        return mjcf.mj_model(self.mjcf)

    def to_config(self) -> dict:
        """The runtime's part of the robot, JSON-ready (``from_config`` reads it back)."""
        return (
            {
                "name": self.name,
                "digest": self.digest,
                "joint_names": list(self.joint_names),
                "gravity_mps2": self.gravity_mps2,
                "foot_radius_m": self.foot_radius_m,
                "contact_f_min_n": self.contact_f_min_n,
                "chain": {k: np.asarray(v).tolist() for k, v in self.chain._asdict().items()},
                "mass_kg": self.mass_kg,
            }
            | self._joints_config()
            | self._limits_config()
        )

    def _joints_config(self) -> dict:
        """``{"joints": ...}`` where the robot knows its joints' terms (an old config's: {})."""
        joints = {k: np.asarray(getattr(self, f"joint_{k}"), np.float64) for k in JOINT_TERMS}
        if not all(np.all(np.isfinite(v)) for v in joints.values()):
            return {}
        return {"joints": {k: v.tolist() for k, v in joints.items()}}

    def _limits_config(self) -> dict:
        """``{"limits": ...}`` where the robot knows its limits (a robot of an old config: {})."""
        limits = {k: np.asarray(getattr(self, a), np.float64) for k, a in LIMIT_TERMS.items()}
        if not all(np.all(np.isfinite(v)) for v in limits.values()):
            return {}
        return {"limits": {k: v.tolist() for k, v in limits.items()}}


@functools.cache
def _config_robot(text: str) -> Robot:
    obj = json.loads(text)
    chain = Chain(**{k: _readonly(np.asarray(v, np.float64)) for k, v in obj["chain"].items()})
    nan12 = _readonly(np.full(12, np.nan))
    joints = {k: _readonly(np.asarray(v, np.float64)) for k, v in obj.get("joints", {}).items()}
    limits = {k: _readonly(np.asarray(v, np.float64)) for k, v in obj.get("limits", {}).items()}
    return Robot(
        name=obj["name"], digest=obj["digest"], joint_names=tuple(obj["joint_names"]),
        foot_sites=(), foot_geoms=(), trunk_body="", ground_geom="", q_nominal=nan12,
        joint_lower=limits.get("joint_lower", nan12), joint_upper=limits.get("joint_upper", nan12),
        torque_limit_nm=limits.get("torque_nm", nan12),
        joint_damping=joints.get("damping", nan12),
        joint_frictionloss=joints.get("frictionloss", nan12),
        joint_armature=joints.get("armature", nan12), timestep_s=math.nan,
        gravity_mps2=float(obj["gravity_mps2"]), foot_radius_m=float(obj["foot_radius_m"]),
        mass_kg=float(obj.get("mass_kg", np.sum(chain.mass))),
        com_nominal_b=_readonly(np.full(3, np.nan)),
        inertia_nominal_b=_readonly(np.full((3, 3), np.nan)), nominal_height_m=math.nan,
        contact_f_min_n=float(obj["contact_f_min_n"]), leg_length_m=chain_leg_length(chain),
        chain=chain,
        qpos_index=(), dof_index=(), actuator_index=(),
        defaults=None, derived={}, mjcf=None, spec={},
    )  # fmt: skip


def chain_leg_length(chain: Chain) -> float:
    """Thigh + shank length of the chain (hip flexion joint to knee to foot centre), mean [m]."""
    thigh = np.linalg.norm(np.asarray(chain.body_pos)[:, 2], axis=-1)
    return float(np.mean(thigh + np.linalg.norm(np.asarray(chain.foot_pos), axis=-1)))


_CONFIG_FIELDS = ("name", "digest", "joint_names", "gravity_mps2", "foot_radius_m",
                  "contact_f_min_n", "chain")  # fmt: skip
#: The joints' passive terms a config's robot carries for the dynamic contact estimate
#: (``model.contact``, SPEC §3): ``joints.{armature, damping, frictionloss}``, (12,) each,
#: and ``mass_kg``, the whole robot's (its defaults scale with the weight per foot).
#: Optional: configs written before 2026-12-23 have none (NaN joint terms; the chain's mass).
JOINT_TERMS = ("armature", "damping", "frictionloss")
#: The joints' limits a config's robot carries for the log readers' plausibility checks
#: (``jaxslip.logs``): ``limits.{joint_lower, joint_upper}`` [rad] and ``limits.torque_nm``
#: [Nm], (12,) each. Optional: configs written before 2026-12-24 have none (NaN: the
#: readers then use robot-independent bounds).
LIMIT_TERMS = {"joint_lower": "joint_lower", "joint_upper": "joint_upper",
               "torque_nm": "torque_limit_nm"}  # fmt: skip


def from_config(obj: Any, source: str, field: str = "robot") -> Robot:
    """The runtime robot of a config's ``robot`` object (validated; no MuJoCo needed).

    Raises:
      InputError: a missing or malformed field, naming ``source`` and it.
    """
    if not isinstance(obj, dict):
        raise InputError(source, field, "must be a JSON object")
    for key in _CONFIG_FIELDS:
        if key not in obj:
            raise InputError(source, f"{field}.{key}", "missing")
    for key in obj:
        if key not in (*_CONFIG_FIELDS, "joints", "mass_kg", "limits"):
            raise InputError(source, f"{field}.{key}", "unknown field")
    if "mass_kg" in obj and not (_is_number(obj["mass_kg"]) and obj["mass_kg"] > 0):
        raise InputError(source, f"{field}.mass_kg", "must be a number > 0")
    joint_shapes = dict.fromkeys(JOINT_TERMS, (schema.NUM_JOINTS,))
    _check_arrays(obj.get("joints", {}), source, f"{field}.joints", joint_shapes,
                  required=False, nonnegative=True)  # fmt: skip
    _check_arrays(obj.get("limits", {}), source, f"{field}.limits",
                  dict.fromkeys(LIMIT_TERMS, (schema.NUM_JOINTS,)), required=False)  # fmt: skip
    for key in ("name", "digest"):
        if not isinstance(obj[key], str) or not obj[key]:
            raise InputError(source, f"{field}.{key}", "must be a non-empty string")
    names = obj["joint_names"]
    if not (isinstance(names, list) and len(names) == schema.NUM_JOINTS
            and all(isinstance(n, str) for n in names)):  # fmt: skip
        raise InputError(source, f"{field}.joint_names", "must be a list of 12 joint names")
    for key in ("gravity_mps2", "foot_radius_m", "contact_f_min_n"):
        if not _is_number(obj[key]) or obj[key] < 0:
            raise InputError(source, f"{field}.{key}", "must be a number >= 0")
    _check_arrays(obj["chain"], source, f"{field}.chain", CHAIN_SHAPES)
    return _config_robot(json.dumps(obj, sort_keys=True))


def _check_arrays(obj, source: str, field: str, shapes: dict, required: bool = True,
                  nonnegative: bool = False) -> None:  # fmt: skip
    """Checks a config's JSON object of named arrays (``shapes``: name -> shape).

    Each is there (if ``required``), numbers, of its shape, finite (and >= 0 if
    ``nonnegative``); no unknown name.

    Raises:
      InputError: naming ``source`` and ``field.key``.
    """
    if not isinstance(obj, dict):
        raise InputError(source, field, "must be a JSON object")
    for key, shp in shapes.items():
        if key not in obj:
            if required:
                raise InputError(source, f"{field}.{key}", "missing")
            continue
        try:
            arr = np.asarray(obj[key], np.float64)
        except (TypeError, ValueError):
            raise InputError(source, f"{field}.{key}", "must be numbers") from None
        ok = arr.shape == shp and np.all(np.isfinite(arr)) and (not nonnegative or np.all(arr >= 0))
        if not ok:
            what = "finite and >= 0" if nonnegative else "finite"
            raise InputError(source, f"{field}.{key}", f"must be {what}, shape {shp}")
    for key in obj:
        if key not in shapes:
            raise InputError(source, f"{field}.{key}", "unknown field")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _swing_leg_inertia(chain: Chain, q_nominal: np.ndarray) -> float:
    """Mean over legs of the joint-space inertia about the hip flexion joint at the nominal pose.

    The trunk held fixed: sum over the links the flexion joint moves of
    m |a × (c − p)|² + aᵀ I a (a the flexion axis, p its anchor, c the link's COM);
    ``build`` adds the joint's armature.
    """
    out = []
    for leg in range(4):
        rot, pos = np.eye(3), np.zeros(3)
        frames = []
        for k in range(3):
            pos = pos + rot @ chain.body_pos[leg, k]
            axis_k = chain.joint_axis[leg, k]
            angle = q_nominal[3 * leg + k]
            skew = np.array([[0, -axis_k[2], axis_k[1]], [axis_k[2], 0, -axis_k[0]],
                             [-axis_k[1], axis_k[0], 0]])  # fmt: skip
            r_j = np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew
            rot = rot @ chain.body_rot[leg, k] @ r_j
            frames.append((rot.copy(), pos.copy()))
        r1, p1 = frames[1]
        a = r1 @ chain.joint_axis[leg, 1]
        total = 0.0
        for k in (1, 2):
            r, p = frames[k]
            c = p + r @ chain.com[leg, k]
            lever = np.cross(a, c - p1)
            total += chain.mass[leg, k] * lever @ lever + a @ (r @ chain.inertia[leg, k] @ r.T) @ a
        out.append(total)
    return float(np.mean(out))


__all__ = ["CHAIN_SHAPES", "JOINT_TERMS", "LIMIT_TERMS", "Chain", "Robot", "from_config"]
