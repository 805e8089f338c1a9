"""The robot as a value (SPEC §13): an MJCF and a small spec, read once into plain data.

A ``Robot`` holds everything robot-specific that jaxslip needs: the MJCF text
(with only the four foot spheres colliding with the ground), the map from the
robot's joint, foot and trunk names to jaxslip's order (legs LF, RF, LH, RH;
per leg hip abduction, hip flexion, knee), the nominal pose, limits, timestep,
mass, centre of mass and inertia, the nominal trunk height, each leg's kinematic
chain as plain arrays (``Chain``), and the per-robot defaults (controller gains,
gait ranges, contact thresholds; ``Defaults``) derived from mass, inertia and leg
length by one formula (``derive_defaults``), which the spec may override.

A robot is frozen and hashable (by its digest, a hash of its MJCF and spec), so
it is a static argument under ``jax.jit``; code never branches on its name.
Everything numeric is read from MuJoCo once, in ``from_spec`` (the only place
that imports ``mujoco``); a robot read back from a config (``from_config``) has
no MJCF and serves the runtime (kinematics, contact from torques), which runs
without MuJoCo.

A spec is a TOML (or JSON) file::

    name = "go1"
    mjcf = "go1.xml"          # relative to the spec file
    trunk = "trunk"           # the body with the free joint (frame B)
    ground = "ground"         # the ground plane geom (added if absent)
    [legs.LF]                 # also RF, LH, RH: jaxslip's legs
    joints = ["FL_hip_joint", "FL_thigh_joint", "FL_calf_joint"]
    foot = "FL_foot"          # site at the foot sphere's centre
    foot_geom = "FL_foot"     # optional: the sphere geom (default: the site's name)
    # no foot site in the MJCF: leave out foot and give foot_geom = "FL_foot" (the
    # site is derived at the sphere's centre) or foot_body = "FL_foot" (see ``_feet``)
    nominal = [0.0, 0.9, -1.8]
    [defaults]                # optional overrides of ``Defaults`` fields
    kp_joint = 30.0
    [physics]                 # optional: solver options (defaults: PHYSICS)
    timestep = 0.001
"""

import dataclasses
import functools
import hashlib
import json
import math
import os
import pathlib
import tomllib
from typing import Any, NamedTuple

import numpy as np

from jaxslip import rotations, schema
from jaxslip.errors import InputError

#: The folder of the shipped robots, one sub-folder with a ``robot.toml`` each.
SHIPPED_DIR = pathlib.Path(__file__).resolve().parent
SPEC_NAME = "robot.toml"
#: Solver options every robot is simulated with unless its spec says otherwise
#: (BENCHMARKS.md "Solver settings": 4 x 8 is where the labels stop depending on the solver).
PHYSICS = {
    "timestep": 0.001,
    "cone": "elliptic",
    "integrator": "Euler",
    "solver": "Newton",
    "iterations": 4,
    "ls_iterations": 8,
    "impratio": 1.0,
}
_SPEC_FIELDS = ("name", "mjcf", "trunk", "ground", "legs", "defaults", "physics")
_LEG_FIELDS = ("joints", "foot", "foot_geom", "foot_body", "nominal")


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


@dataclasses.dataclass(frozen=True)
class Defaults:
    """Per-robot defaults of the simulator, the controller, the gaits and the contact model.

    Every field is derived from the robot by ``derive_defaults`` (mass m, leg
    length L, nominal height h, gravity g, time scale T = sqrt(L/g), speed scale
    V = sqrt(g L), whole-body roll/pitch inertia, swing-leg inertia), and a
    spec's ``[defaults]`` table may override any of them. Ranges are (low, high).
    """

    # controller gains (ControllerParams)
    kp_joint: float  # swing-leg joint PD stiffness [Nm/rad]
    kd_joint: float  # swing-leg joint PD damping [Nm s/rad]
    kp_joint_stance: float  # loaded stance leg [Nm/rad]
    kd_joint_stance: float  # loaded stance leg [Nm s/rad]
    kp_height: float  # trunk height [N/m]
    kd_height: float  # trunk vertical velocity [N s/m]
    kd_vel_xy: float  # trunk horizontal velocity [N s/m]
    kp_attitude: float  # roll/pitch [Nm/rad]
    kd_angvel: float  # angular velocity [Nm s/rad]
    mu_assumed: float  # friction coefficient the force distribution assumes
    moment_scale_per_m: float  # weight of the moment rows of the force distribution [1/m]
    foothold_gain_s: float  # Raibert foothold shift per velocity error [s]
    foothold_filter_s: float  # low-pass of that velocity error [s]
    foothold_max_m: float  # bound of the foothold shift [m]
    com_z_b_m: float  # CoM height in B the force distribution's levers use [m]
    joint_damping_ff: float  # share of the joints' damping and friction loss the controller cancels
    # gait planner
    stance_depth_m: float  # stance feet commanded this far below the ground [m]
    touchdown_speed_mps: float  # planned downward foot speed at touchdown [m/s]
    crawl_step_height_m: float  # default swing apex, crawl [m]
    trot_step_height_m: float  # default swing apex, trot [m]
    crawl_period_s: float  # default crawl slot (one leg's shift + swing; cycle 4x) [s]
    trot_period_s: float  # default trot cycle [s]
    crawl_sway_m: float  # default lateral CoM sway of the crawl [m]
    # the ``random`` scenario's robot-sized ranges (scenarios.RandomRanges)
    crawl_speed_mps: tuple[float, float]
    trot_speed_mps: tuple[float, float]
    lateral_speed_mps: tuple[float, float]
    yaw_rate_rps: tuple[float, float]
    crawl_step_height_range_m: tuple[float, float]
    trot_step_height_range_m: tuple[float, float]
    crawl_period_range_s: tuple[float, float]
    crawl_sway_range_m: tuple[float, float]
    trot_period_range_s: tuple[float, float]
    patch_size_m: tuple[float, float]
    patch_lateral_m: tuple[float, float]
    patch_start_m: float  # patches are placed from this far ahead of the trunk [m]
    # the thesis presets (SPEC §7)
    preset_crawl_one_speed_mps: float
    preset_crawl_multi_speed_mps: float
    preset_crawl_period_s: float
    preset_trot_speed_mps: float
    track_band_m: float  # half width of a leg's ice track [m]
    trot_slab_x_m: tuple[float, float]  # x range of the trot presets' slab [m]
    # contact and labels
    contact_f_min_n: float  # F_min of the contact estimate from torques [N] (SPEC §3)
    label_contact_min_n: float  # normal force above which a foot truly touches [N] (SPEC §8)
    # falls
    fall_height_m: float  # trunk below this height: fallen [m]
    fall_angle_rad: float  # |roll| or |pitch| beyond this: fallen [rad]


#: The dimensionless constants of ``derive_defaults`` (fitted to HyQ's hand-tuned
#: values and rounded to three figures: see ``derive_defaults``).
FORMULA = {
    "height_freq": 1.81,  # trunk height natural frequency x T
    "height_damping": 0.34,  # its damping ratio
    "vel_time": 0.163,  # trunk velocity time constant / T
    "attitude_freq": 3.73,  # roll/pitch natural frequency x T
    "attitude_damping": 0.70,
    "joint_freq": 9.63,  # swing-leg joint natural frequency x T
    "joint_damping": 0.48,
    "stance_stiffness": 0.1,  # stance leg Kp / swing Kp
    "stance_damping": 0.5,  # stance leg Kd / swing Kd
    "moment_scale": 6.96,  # moment weight x L
    "foothold_filter": 1.13,  # / T
    "foothold_max": 0.115,  # / L
    "stance_depth": 0.0144,  # / L
    "touchdown_speed": 0.0574,  # / V
    "crawl_step_height": 0.144,  # / L
    "trot_step_height": 0.0862,  # / L
    "crawl_period": 6.01,  # / T
    "trot_period": 2.63,  # / T
    "crawl_sway": 0.0718,  # / L
    "crawl_speed": (0.00383, 0.0153),  # / V
    "trot_speed": (0.0383, 0.191),  # / V
    "lateral_speed": (-0.0191, 0.0191),  # / V
    "yaw_rate": (-0.0266, 0.0266),  # x T
    "crawl_step_height_range": (0.115, 0.172),  # / L
    "trot_step_height_range": (0.0718, 0.101),  # / L
    "crawl_period_range": (5.63, 7.51),  # / T
    "crawl_sway_range": (0.0575, 0.079),  # / L
    "trot_period_range": (2.25, 3.0),  # / T
    "patch_size": (0.431, 1.44),  # / L
    "patch_lateral": (-0.575, 0.575),  # / L
    "patch_start": 1.0,  # x of the front feet at the nominal pose
    "preset_crawl_one_speed": 0.00765,  # / V
    "preset_crawl_multi_speed": 0.0115,  # / V
    "preset_crawl_period": 4.51,  # / T
    "preset_trot_speed": 0.0765,  # / V
    "track_band": 0.216,  # / L
    "trot_slab_x": (0.445, 0.977),  # / L, beyond the front feet
    "contact_f_min": 0.235,  # / (m g / 4)
    "label_contact_min": 0.047,  # / (m g / 4)
    "fall_height": 0.658,  # / h
    "fall_angle": 0.5,  # rad
    "mu_assumed": 0.5,
    "joint_damping_ff": 1.0,  # cancel the model's joint damping and friction (known, measured)
}


def derive_defaults(numbers: dict) -> dict:
    """Every ``Defaults`` field from a robot's size, by one formula (SPEC §13).

    Natural-frequency gains: trunk height Kp = m ω², Kd = 2 ζ m ω; attitude the
    same with the whole-body roll/pitch inertia I_rp; swing joints with the
    swing leg's inertia about its hip flexion joint I_leg; stance legs a fixed
    fraction of that. Every frequency scales as 1/T, T = sqrt(L/g), L the leg
    length (thigh + shank), so robots of any size get the same dynamics in
    Froude units: gait speeds are Froude-scaled (v = c sqrt(g L)), step heights,
    sways and patch sizes scale with L, periods with T, contact thresholds with
    the weight per foot, the fall height with the nominal height h. The
    constants (``FORMULA``) were fitted to HyQ's hand-tuned values (whose spec
    pins them exactly, so its rollouts stay as they were) and rounded.

    Args:
      numbers: ``mass_kg``, ``leg_length_m``, ``nominal_height_m``,
        ``gravity_mps2``, ``inertia_rp``, ``leg_inertia``, ``com_z_b_m``,
        ``front_feet_x_m``.

    Returns:
      dict of every ``Defaults`` field.
    """
    c = FORMULA
    m, length, h, g = (numbers[k] for k in ("mass_kg", "leg_length_m", "nominal_height_m",
                                             "gravity_mps2"))  # fmt: skip
    t_s = math.sqrt(length / g)
    v = math.sqrt(g * length)
    w_h, w_a, w_j = c["height_freq"] / t_s, c["attitude_freq"] / t_s, c["joint_freq"] / t_s
    i_rp, i_leg = numbers["inertia_rp"], numbers["leg_inertia"]
    kp_joint = i_leg * w_j**2
    kd_joint = 2.0 * c["joint_damping"] * i_leg * w_j
    weight_per_foot = m * g / 4.0
    x0 = numbers["front_feet_x_m"]

    def scaled(key, unit):
        val = c[key]
        return tuple(x * unit for x in val) if isinstance(val, tuple) else val * unit

    return {
        "kp_joint": kp_joint,
        "kd_joint": kd_joint,
        "kp_joint_stance": c["stance_stiffness"] * kp_joint,
        "kd_joint_stance": c["stance_damping"] * kd_joint,
        "kp_height": m * w_h**2,
        "kd_height": 2.0 * c["height_damping"] * m * w_h,
        "kd_vel_xy": m / (c["vel_time"] * t_s),
        "kp_attitude": i_rp * w_a**2,
        "kd_angvel": 2.0 * c["attitude_damping"] * i_rp * w_a,
        "mu_assumed": c["mu_assumed"],
        "moment_scale_per_m": c["moment_scale"] / length,
        "foothold_gain_s": math.sqrt(h / g),  # the capture-point gain
        "foothold_filter_s": c["foothold_filter"] * t_s,
        "foothold_max_m": c["foothold_max"] * length,
        "com_z_b_m": numbers["com_z_b_m"],
        "joint_damping_ff": c["joint_damping_ff"],
        "stance_depth_m": c["stance_depth"] * length,
        "touchdown_speed_mps": c["touchdown_speed"] * v,
        "crawl_step_height_m": c["crawl_step_height"] * length,
        "trot_step_height_m": c["trot_step_height"] * length,
        "crawl_period_s": c["crawl_period"] * t_s,
        "trot_period_s": c["trot_period"] * t_s,
        "crawl_sway_m": c["crawl_sway"] * length,
        "crawl_speed_mps": scaled("crawl_speed", v),
        "trot_speed_mps": scaled("trot_speed", v),
        "lateral_speed_mps": scaled("lateral_speed", v),
        "yaw_rate_rps": scaled("yaw_rate", 1.0 / t_s),
        "crawl_step_height_range_m": scaled("crawl_step_height_range", length),
        "trot_step_height_range_m": scaled("trot_step_height_range", length),
        "crawl_period_range_s": scaled("crawl_period_range", t_s),
        "crawl_sway_range_m": scaled("crawl_sway_range", length),
        "trot_period_range_s": scaled("trot_period_range", t_s),
        "patch_size_m": scaled("patch_size", length),
        "patch_lateral_m": scaled("patch_lateral", length),
        "patch_start_m": c["patch_start"] * x0,
        "preset_crawl_one_speed_mps": c["preset_crawl_one_speed"] * v,
        "preset_crawl_multi_speed_mps": c["preset_crawl_multi_speed"] * v,
        "preset_crawl_period_s": c["preset_crawl_period"] * t_s,
        "preset_trot_speed_mps": c["preset_trot_speed"] * v,
        "track_band_m": c["track_band"] * length,
        "trot_slab_x_m": tuple(x0 + e * length for e in c["trot_slab_x"]),
        "contact_f_min_n": c["contact_f_min"] * weight_per_foot,
        "label_contact_min_n": c["label_contact_min"] * weight_per_foot,
        "fall_height_m": c["fall_height"] * h,
        "fall_angle_rad": c["fall_angle"],
    }


def _defaults(derived: dict, overrides: dict, source: str) -> Defaults:
    """``Defaults`` from the derived values, each overridable by the spec's ``[defaults]``."""
    fields = {f.name: f for f in dataclasses.fields(Defaults)}
    for key in overrides:
        if key not in fields:
            raise InputError(source, f"defaults.{key}", "unknown default (see Defaults)")
    values = {}
    for name in fields:
        value = overrides.get(name, derived[name])
        pair = isinstance(derived[name], tuple)
        if pair:
            if not (isinstance(value, list | tuple) and len(value) == 2
                    and all(_is_number(x) for x in value)):  # fmt: skip
                raise InputError(source, f"defaults.{name}", "must be [low, high]")
            value = (float(value[0]), float(value[1]))
        else:
            if not _is_number(value):
                raise InputError(source, f"defaults.{name}", "must be a number")
            value = float(value)
        values[name] = value
    return Defaults(**values)


def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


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
        import mujoco

        return mujoco.MjModel.from_xml_string(self.mjcf)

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


# ----------------------------------------------------------------------------- specs


def shipped() -> tuple[str, ...]:
    """Names of the robots shipped with jaxslip (folders under ``jaxslip/robots``)."""
    return tuple(sorted(p.parent.name for p in SHIPPED_DIR.glob(f"*/{SPEC_NAME}")))


def spec_path(name_or_path: str | os.PathLike) -> pathlib.Path:
    """The spec file of a shipped robot's name, or the given spec path.

    Raises:
      InputError: neither a shipped robot nor an existing file.
    """
    text = os.fspath(name_or_path)
    path = pathlib.Path(text)
    if path.is_file():
        return path
    if path.is_dir() and (path / SPEC_NAME).is_file():
        return path / SPEC_NAME
    if "/" not in text and (SHIPPED_DIR / text / SPEC_NAME).is_file():
        return SHIPPED_DIR / text / SPEC_NAME
    raise InputError(text, None, f"not a robot spec file nor a shipped robot "
                     f"(shipped: {', '.join(shipped())})")  # fmt: skip


def read_spec(path: str | os.PathLike) -> dict:
    """Reads and checks a robot spec file (TOML, or JSON by its suffix).

    Every field is checked for its type, sign or range and finiteness here,
    before any MuJoCo work (``_check_spec``): names are non-empty strings, the
    MJCF a file beside the spec, the nominal pose 3 finite angles per leg, each
    ``[defaults]`` override a finite number (or a [low, high] pair) of its
    ``_DEFAULT_RULES`` range, each ``[physics]`` option of its range
    (``_check_physics``; timestep 0 < dt <= ``MAX_TIMESTEP_S``); unknown keys are
    refused.

    Raises:
      InputError: unreadable file or a missing / malformed field, naming it,
        its value and what is expected.
    """
    path = pathlib.Path(path)
    source = os.fspath(path)
    try:
        raw = path.read_bytes()
        spec = json.loads(raw) if path.suffix.lower() == ".json" else tomllib.loads(raw.decode())
    except OSError as err:
        raise InputError(source, None, f"cannot read robot spec: {err.strerror or err}") from None
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(source, None, f"not a valid spec file: {err}") from None
    if not isinstance(spec, dict):
        raise InputError(source, None, f"expected a table / JSON object, got {_show(spec)}")
    _check_spec(spec, source, path.parent)
    return spec


#: A rule: (test of a finite number, what it must be, in words).
_POSITIVE = (lambda x: x > 0, "> 0")
_NONNEGATIVE = (lambda x: x >= 0, ">= 0")
_ANY = (lambda x: True, "")
_SHARE = (lambda x: 0 <= x <= 1, "in [0, 1]")
_ANGLE = (lambda x: 0 < x <= math.pi, "in (0, pi] [rad]")
#: The range of each ``[defaults]`` field (a pair's rule applies to both ends, low <= high).
_DEFAULT_RULES = {
    **dict.fromkeys(("kp_joint", "kd_joint", "kp_joint_stance", "kd_joint_stance", "kp_height",
                     "kd_height", "kd_vel_xy", "kp_attitude", "kd_angvel"), _POSITIVE),
    "mu_assumed": _POSITIVE,
    "moment_scale_per_m": _POSITIVE,
    "foothold_gain_s": _NONNEGATIVE,  # 0: no foothold feedback
    "foothold_filter_s": _POSITIVE,  # a time constant (divides)
    "foothold_max_m": _NONNEGATIVE,
    "com_z_b_m": _ANY,  # a height in B: HyQ's is below the trunk origin
    "joint_damping_ff": _SHARE,
    "stance_depth_m": _NONNEGATIVE,
    "touchdown_speed_mps": _POSITIVE,  # divides (gait.press_s)
    "crawl_step_height_m": _POSITIVE,
    "trot_step_height_m": _POSITIVE,
    "crawl_period_s": _POSITIVE,
    "trot_period_s": _POSITIVE,
    "crawl_sway_m": _NONNEGATIVE,
    "crawl_speed_mps": _NONNEGATIVE,
    "trot_speed_mps": _NONNEGATIVE,
    "lateral_speed_mps": _ANY,
    "yaw_rate_rps": _ANY,
    "crawl_step_height_range_m": _POSITIVE,
    "trot_step_height_range_m": _POSITIVE,
    "crawl_period_range_s": _POSITIVE,
    "crawl_sway_range_m": _NONNEGATIVE,
    "trot_period_range_s": _POSITIVE,
    "patch_size_m": _POSITIVE,
    "patch_lateral_m": _ANY,
    "patch_start_m": _ANY,
    "preset_crawl_one_speed_mps": _NONNEGATIVE,
    "preset_crawl_multi_speed_mps": _NONNEGATIVE,
    "preset_crawl_period_s": _POSITIVE,
    "preset_trot_speed_mps": _NONNEGATIVE,
    "track_band_m": _POSITIVE,
    "trot_slab_x_m": _ANY,
    "contact_f_min_n": _POSITIVE,
    "label_contact_min_n": _POSITIVE,
    "fall_height_m": _POSITIVE,
    "fall_angle_rad": _ANGLE,
}  # fmt: skip
#: Largest plausible physics timestep [s] (jaxslip's robots run at 0.001 s).
MAX_TIMESTEP_S = 0.01
#: The values of ``[physics]``'s named options (case-insensitive; ``_physics_changes``).
_PHYSICS_CHOICES = {
    "cone": ("pyramidal", "elliptic"),
    "integrator": ("euler", "rk4", "implicit", "implicitfast"),
    "solver": ("newton", "cg", "pgs"),
}
#: The ``Defaults`` fields that are (low, high) ranges.
_PAIRS = frozenset(f.name for f in dataclasses.fields(Defaults) if f.type is not float)
_STRINGS = {"name": "a name (string)", "mjcf": "a file path (string)",
            "trunk": "a body name (string)", "ground": "a geom name (string)"}  # fmt: skip
_LEG_STRINGS = {"foot": "a site name (string)", "foot_geom": "a geom name (string)",
                "foot_body": "a body name (string)"}  # fmt: skip


def _show(value) -> str:
    """A spec value as its file would spell it: ``-0.001``, ``"x.xml"``, ``true``, ``[1, 2]``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        return repr(float(value))
    if isinstance(value, int):
        return str(int(value))
    if isinstance(value, list | tuple):
        return "[" + ", ".join(map(_show, value)) + "]"
    if isinstance(value, dict):
        return "a table"
    if value is None:
        return "null"
    return repr(value)


def _bad(source: str, field: str, expected: str, value) -> InputError:
    return InputError(source, field, f"expected {expected}, got {_show(value)}")


def _string(source: str, field: str, value, expected: str) -> None:
    if not isinstance(value, str) or not value.strip():
        raise _bad(source, field, f"{expected[:-1]}, non-empty)", value)


def _table(source: str, field: str, value, expected: str = "a table") -> dict:
    if not isinstance(value, dict):
        raise _bad(source, field, expected, value)
    return value


def _check_spec(spec: dict, source: str, folder: pathlib.Path) -> None:
    """Checks a spec's every field (``read_spec``), filling in its defaults as before.

    Raises:
      InputError: the first field that is missing, unknown or malformed.
    """
    for key in spec:
        if key not in _SPEC_FIELDS:
            raise InputError(source, key, f"unknown field (known: {', '.join(_SPEC_FIELDS)})")
    for key in ("name", "mjcf", "trunk"):
        if key not in spec:
            raise InputError(source, key, f"missing: expected {_STRINGS[key]}")
    spec.setdefault("ground", "ground")
    for key, expected in _STRINGS.items():
        _string(source, key, spec[key], expected)
    mjcf = folder / spec["mjcf"]
    if not mjcf.is_file():
        raise InputError(source, "mjcf", f"no file {_show(os.fspath(mjcf))} (expected an MJCF "
                         "file, its path relative to the spec's folder)")  # fmt: skip
    if "legs" not in spec:
        raise InputError(source, "legs", "missing: expected a table per leg LF, RF, LH, RH")
    legs = _table(source, "legs", spec["legs"], "a table per leg LF, RF, LH, RH")
    for leg in legs:
        if leg not in schema.LEGS:
            raise InputError(source, f"legs.{leg}", f"unknown leg (jaxslip's legs: "
                             f"{', '.join(schema.LEGS)})")  # fmt: skip
    named = {}  # (kind, name) -> the field that named it first
    for leg in schema.LEGS:
        where = f"legs.{leg}"
        if leg not in legs:
            raise InputError(source, where, "missing: expected a table (joints, foot, nominal)")
        entry = _table(source, where, legs[leg], "a table (joints, foot, nominal)")
        for key in entry:
            if key not in _LEG_FIELDS:
                raise InputError(source, f"{where}.{key}", f"unknown field (known: "
                                 f"{', '.join(_LEG_FIELDS)})")  # fmt: skip
        _check_leg(entry, source, where, named)
    for table in ("defaults", "physics"):
        _table(source, table, spec.setdefault(table, {}))
    fields = [f.name for f in dataclasses.fields(Defaults)]
    for key, value in spec["defaults"].items():
        if key not in fields:
            raise InputError(source, f"defaults.{key}", "unknown default (known: the "
                             "fields of jaxslip.robots.Defaults, listed by `jaxslip robot "
                             "check`)")  # fmt: skip
        _check_default(source, key, value)
    for key, value in spec["physics"].items():
        if key not in PHYSICS:
            raise InputError(source, f"physics.{key}", f"unknown option (known: "
                             f"{', '.join(PHYSICS)})")  # fmt: skip
        _check_physics(source, key, value)


def _three(entry: dict, key: str, expected: str, source: str, where: str) -> list:
    """A leg's list of three (``joints``, ``nominal``): there, a list, of length 3."""
    if key not in entry:
        raise InputError(source, f"{where}.{key}", f"missing: expected {expected}")
    value = entry[key]
    if not (isinstance(value, list) and len(value) == 3):
        raise _bad(source, f"{where}.{key}", f"a list of {expected}", value)
    return value


def _check_leg(entry: dict, source: str, where: str, named: dict) -> None:
    """Checks a ``[legs.<leg>]`` table; ``named`` collects the names the legs gave so far."""
    joints = _three(entry, "joints", "3 joint names (hip abduction, hip flexion, knee)",
                    source, where)  # fmt: skip
    for k, j in enumerate(joints):
        _string(source, f"{where}.joints[{k}]", j, "a joint name (string)")
    for key, expected in _LEG_STRINGS.items():
        if key in entry:
            _string(source, f"{where}.{key}", entry[key], expected)
    if "foot" in entry and "foot_body" in entry:
        raise InputError(source, f"{where}.foot_body", "give either foot (a site) or "
                         "foot_body (a site derived on that body), not both")  # fmt: skip
    if "foot" in entry:
        entry.setdefault("foot_geom", entry["foot"])
    # no foot, foot_geom nor foot_body: prepare_mjcf says what to add (it sees the MJCF)
    names = [(f"{where}.joints[{k}]", "joint", j) for k, j in enumerate(joints)]
    names += [(f"{where}.{key}", key, entry[key]) for key in _LEG_STRINGS if key in entry]
    for field, kind, name in names:
        first = named.setdefault((kind, name), field)
        if first != field:
            raise InputError(source, field, f"{_show(name)} is named by {first} already: "
                             "expected a name of its own")  # fmt: skip
    nominal = _three(entry, "nominal", "3 joint angles [rad], finite numbers with |angle| "
                     "<= 2 pi", source, where)  # fmt: skip
    for k, q in enumerate(nominal):
        if not (_is_number(q) and abs(q) <= 2 * math.pi):
            raise _bad(source, f"{where}.nominal[{k}]", "a joint angle [rad], a finite number "
                       "with |angle| <= 2 pi", q)  # fmt: skip


def _check_default(source: str, key: str, value) -> None:
    """Checks one ``[defaults]`` override against its ``_DEFAULT_RULES`` rule."""
    ok, what = _DEFAULT_RULES[key]
    field = f"defaults.{key}"
    if key in _PAIRS:
        expected = " ".join(f"[low, high], finite numbers {what} with low <= high".split())
        if not (isinstance(value, list) and len(value) == 2):
            raise _bad(source, field, expected, value)
        for k, x in enumerate(value):
            if not (_is_number(x) and ok(x)):
                raise _bad(source, f"{field}[{k}]", f"a finite number {what}".rstrip(), x)
        if value[0] > value[1]:
            raise _bad(source, field, expected, value)
    elif not (_is_number(value) and ok(value)):
        raise _bad(source, field, f"a finite number {what}".rstrip(), value)


def _check_physics(source: str, key: str, value) -> None:
    """Checks one ``[physics]`` option (``PHYSICS``'s keys)."""
    field = f"physics.{key}"
    if key == "timestep":
        if not (_is_number(value) and 0 < value <= MAX_TIMESTEP_S):
            raise _bad(source, field, f"a timestep [s], a finite number with 0 < timestep <= "
                       f"{MAX_TIMESTEP_S:g}", value)  # fmt: skip
    elif key in _PHYSICS_CHOICES:
        choices = _PHYSICS_CHOICES[key]
        if not (isinstance(value, str) and value.lower() in choices):
            raise _bad(source, field, f"one of {', '.join(map(json.dumps, choices))}", value)
    elif key in ("iterations", "ls_iterations"):
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
            raise _bad(source, field, "a whole number >= 1", value)
    elif key == "impratio":
        if not (_is_number(value) and value > 0):
            raise _bad(source, field, "a finite number > 0", value)
    else:
        raise AssertionError(key)  # every PHYSICS option has its rule here


def load(name_or_path: str | os.PathLike) -> Robot:
    """The robot of a shipped name (``hyq``, ``go1``) or of a spec file / folder (cached).

    Raises:
      InputError: a bad spec or an MJCF that does not match it, naming the field.
    """
    return from_spec(spec_path(name_or_path))


@functools.cache
def _from_spec(path: str, mtime_ns: int) -> Robot:
    del mtime_ns  # part of the cache key only
    return build(read_spec(path), path)


def from_spec(path: str | os.PathLike) -> Robot:
    """The robot of a spec file (cached per file and modification time)."""
    path = os.path.abspath(os.fspath(path))
    try:
        mtime = os.stat(path).st_mtime_ns
    except OSError as err:
        raise InputError(path, None, f"cannot read robot spec: {err.strerror or err}") from None
    return _from_spec(path, mtime)


# ------------------------------------------------------------------ MJCF -> robot


def _physics_changes(model, physics: dict) -> dict:
    """Solver options of ``physics`` the compiled model does not have yet."""
    import mujoco

    enums = {
        "cone": {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
                 "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC},
        "integrator": {"euler": mujoco.mjtIntegrator.mjINT_EULER,
                       "rk4": mujoco.mjtIntegrator.mjINT_RK4,
                       "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                       "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST},
        "solver": {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG,
                   "pgs": mujoco.mjtSolver.mjSOL_PGS},
    }  # fmt: skip
    out = {}
    for key, value in physics.items():
        if key in enums:
            want = enums[key].get(str(value).lower())
            if want is None:
                raise InputError("physics", key, f"unknown value {value!r}")
        else:
            want = value
        have = getattr(model.opt, key)
        if (int(have) != int(want)) if key in enums or key.endswith("iterations") else (
                not math.isclose(float(have), float(want))):  # fmt: skip
            out[key] = want
    return out


def _foot_hint(model, entry: dict) -> str:
    """The end of a foot error: the sphere geoms on the leg's knee body or below it."""
    import mujoco

    knee = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, entry["joints"][2])
    if knee < 0:
        return ""
    knee_body = int(model.jnt_bodyid[knee])
    spheres = [g for g in range(model.ngeom)
               if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
               and (model.geom_bodyid[g] == knee_body
                    or _body_path(model, knee_body, int(model.geom_bodyid[g])))]  # fmt: skip
    where = f"knee body {model.body(knee_body).name!r}"
    named = [model.geom(g).name for g in spheres if model.geom(g).name]
    if named:
        return (f"; sphere geoms below {where}: {', '.join(map(repr, named))} "
                f"(e.g. foot_geom = {json.dumps(named[0])})")  # fmt: skip
    if spheres:
        return f"; the sphere geoms below {where} have no name: name the foot's in the MJCF"
    return f"; no sphere geom below {where}: add the foot's sphere geom to the MJCF"


def _feet(model, spec: dict, source: str) -> list[dict]:
    """Each leg's foot site and sphere geom in a compiled MJCF, deriving the site if need be.

    A leg names its foot (``legs.<leg>``) by one of:

    - ``foot``: a site of the MJCF at the foot sphere's centre; ``foot_geom``
      (default: the site's name) is the sphere;
    - ``foot_geom`` alone: the site is derived at that sphere geom's centre, on
      the geom's body;
    - ``foot_body``: the site is derived on that body, at the centre of its sphere
      geom if it has exactly one (which is the foot geom unless ``foot_geom`` says
      otherwise), else at the body's origin (``foot_geom`` then names the sphere,
      whose centre must be there).

    A derived site is named after the geom or body it comes from (``<name>_site``
    where the MJCF has a site of that name already); ``prepare_mjcf`` adds it. An
    unnamed sphere of a ``foot_body`` is named ``<body>_foot`` in the prepared MJCF.

    Returns:
      per leg (jaxslip's order) a dict: ``site`` and ``geom`` (names), ``gid`` (the
      geom's id in ``model``) and, for a derived site, ``body`` (name), ``pos`` (in
      the body's frame), ``rule`` (where it was put, for ``spec_changes``) and
      ``name_geom`` (the body's only sphere has no name: ``geom`` is given to it).

    Raises:
      InputError: no foot given, a named site, geom or body missing, a foot geom
        not a sphere, naming the field and what to add.
    """
    import mujoco

    obj, sphere = mujoco.mjtObj, mujoco.mjtGeom.mjGEOM_SPHERE
    taken = {model.site(s).name for s in range(model.nsite)}
    used, renamed = {}, {}  # renamed: a name given to an unnamed foot sphere -> (body, geom id)
    out = []
    for leg in schema.LEGS:
        entry, where = spec["legs"][leg], f"legs.{leg}"
        site, geom, body = (entry.get(k) for k in ("foot", "foot_geom", "foot_body"))
        hint = _foot_hint(model, entry)
        if site is not None and mujoco.mj_name2id(model, obj.mjOBJ_SITE, site) < 0:
            raise InputError(source, f"{where}.foot", f"no site {site!r} in the MJCF; name a "
                             'site, or give foot_geom = "..." (a sphere geom) or foot_body = '
                             f'"..." instead of foot{hint}')  # fmt: skip
        if site is None and geom is None and body is None:
            raise InputError(source, f"{where}.foot", f'missing: add to [{where}] foot = "..." '
                             '(a site at the foot sphere\'s centre), foot_geom = "..." (a '
                             f'sphere geom) or foot_body = "..."{hint}')  # fmt: skip
        bid, spheres = -1, []
        if body is not None:
            bid = mujoco.mj_name2id(model, obj.mjOBJ_BODY, body)
            if bid < 0:
                raise InputError(source, f"{where}.foot_body", f"no body {body!r} in the "
                                 f'MJCF; give foot_body = "..." (a body) or foot_geom = "..." '
                                 f"(a sphere geom){hint}")  # fmt: skip
            spheres = [g for g in range(model.ngeom)
                       if model.geom_bodyid[g] == bid and model.geom_type[g] == sphere]  # fmt: skip
            if geom is None:
                if len(spheres) != 1:
                    have = f"{len(spheres)} sphere geoms" if spheres else "no sphere geom"
                    raise InputError(source, f"{where}.foot_geom", f"missing: body {body!r} "
                                     f'has {have}; add foot_geom = "..." (the foot\'s sphere '
                                     f"geom) to [{where}]{hint}")  # fmt: skip
                geom = model.geom(spheres[0]).name
                if not geom:  # an unnamed sphere (vendor MJCFs): named in the prepared MJCF
                    geom = _free_name(model, obj.mjOBJ_GEOM, f"{body}_foot")
                    renamed[geom] = (body, int(spheres[0]))
        gid = (
            renamed[geom][1] if geom in renamed else mujoco.mj_name2id(model, obj.mjOBJ_GEOM, geom)
        )
        if gid < 0:
            dflt = (" (foot_geom defaults to the foot site's name: give foot_geom = "
                    '"..." in [' + where + "])") if geom == site else ""  # fmt: skip
            raise InputError(source, f"{where}.foot_geom", f"no geom {geom!r} in the "
                             f"MJCF{dflt}{hint}")  # fmt: skip
        if model.geom_type[gid] != sphere:
            raise InputError(source, f"{where}.foot_geom", f"geom {geom!r} must be a sphere{hint}")
        if geom in used:
            raise InputError(source, f"{where}.foot_geom", f"geom {geom!r} is leg "
                             f"{used[geom]}'s foot already")  # fmt: skip
        used[geom] = leg
        if site is not None:
            out.append({"site": site, "geom": geom, "gid": gid})
            continue
        if body is None:
            bid, pos, name = int(model.geom_bodyid[gid]), model.geom_pos[gid], geom
            at = f"at the centre of sphere geom {geom!r}"
        elif len(spheres) == 1:
            pos, name = model.geom_pos[spheres[0]], body
            at = f"at the centre of its sphere geom {model.geom(spheres[0]).name or '(unnamed)'!r}"
        else:
            pos, name, at = np.zeros(3), body, "at its origin"
        rule = f"legs.{leg}.{'foot_geom' if body is None else 'foot_body'}: {at}"
        if body is not None and (len(spheres) != 1 or spheres[0] != gid):
            data = mujoco.MjData(model)
            mujoco.mj_kinematics(model, data)
            off = data.xpos[bid] + data.xmat[bid].reshape(3, 3) @ pos - data.geom_xpos[gid]
            if np.linalg.norm(off) > 1e-6:
                raise InputError(source, f"{where}.foot_body", f"the foot site derived on body "
                                 f"{body!r} ({at}) is {np.linalg.norm(off):.4g} "
                                 f"m from the centre of foot_geom {geom!r}: give foot_geom = "
                                 f"{json.dumps(geom)} without foot_body")  # fmt: skip
        if not model.body(bid).name:
            raise InputError(source, f"{where}.foot_geom", f"geom {geom!r}'s body has no name: "
                             "name it in the MJCF")  # fmt: skip
        while name in taken:
            name += "_site"
        taken.add(name)
        out.append({"site": name, "geom": geom, "body": model.body(bid).name,
                    "pos": np.asarray(pos, np.float64).copy(), "rule": rule, "gid": gid,
                    "name_geom": geom in renamed})  # fmt: skip
    return out


def _free_name(model, kind, name: str) -> str:
    """``name``, or ``name`` + ``_N`` for the first N that no object of ``kind`` has."""
    import mujoco

    out, n = name, 1
    while mujoco.mj_name2id(model, kind, out) >= 0:
        out, n = f"{name}_{n}", n + 1
    return out


def prepare_mjcf(spec: dict, source: str) -> tuple[str, list[str]]:
    """The MJCF text jaxslip simulates, and what was changed to make it so.

    jaxslip's contact model: only the four foot spheres collide, only with the
    ground plane (SPEC §2, §13); the solver options of ``PHYSICS`` (or the
    spec's ``[physics]``). A shipped model already is so and is returned as its
    file's text. Otherwise the MJCF is edited with MuJoCo's ``MjSpec``: every
    body gets an explicit inertial (its compiled mass and inertia, so that
    dropping geoms changes no mass), every geom but the feet stops colliding,
    visual meshes are dropped, a ground plane is added if the spec's is missing,
    the foot sites a leg's ``foot_geom`` or ``foot_body`` derives are added
    (``_feet``), and the solver options are set.

    Raises:
      InputError: the MJCF cannot be read, or a leg's foot (site, geom, body) is
        missing or its geom not a sphere, saying what to add.
    """
    mjcf, changes, _ = _prepare(spec, source)
    return mjcf, changes


def _prepare(spec: dict, source: str) -> tuple[str, list[str], list[dict]]:
    """``prepare_mjcf``'s MJCF and changes, and each leg's foot (``_feet``)."""
    import mujoco

    path = pathlib.Path(source).parent / spec["mjcf"]
    mspec, model, changes = _load_mjcf(path)
    legs_feet = _feet(model, spec, source)
    foot_geoms = [f["geom"] for f in legs_feet]
    derived = [f for f in legs_feet if "body" in f]
    ground = spec["ground"]
    gid_ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, ground)
    feet = {f["gid"] for f in legs_feet}

    def collides(a, b):
        return bool(model.geom_contype[a] & model.geom_conaffinity[b]) or bool(
            model.geom_contype[b] & model.geom_conaffinity[a])  # fmt: skip

    others = [g for g in range(model.ngeom) if g not in feet and g != gid_ground]
    allowed = {frozenset((f, gid_ground)) for f in feet}
    ok_contacts = gid_ground >= 0 and all(collides(f, gid_ground) for f in feet) and not any(
        collides(a, b) and frozenset((a, b)) not in allowed
        for a in range(model.ngeom) for b in range(a + 1, model.ngeom)
    )  # fmt: skip
    if gid_ground >= 0 and model.geom_type[gid_ground] != mujoco.mjtGeom.mjGEOM_PLANE:
        raise InputError(source, "ground", f"geom {ground!r} must be a plane")
    physics = {**PHYSICS, **spec["physics"]}
    opt_changes = _physics_changes(model, physics)
    meshes = [g for g in others if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    if ok_contacts and not opt_changes and not meshes and not derived and not changes:
        return path.read_text(), changes, legs_feet
    # edit the model: explicit inertials first, so that no geom change moves a mass
    for body in mspec.bodies[1:]:
        b = model.body(body.name)
        body.explicitinertial = True
        body.mass = float(b.mass[0])
        body.ipos = b.ipos.copy()
        body.iquat = b.iquat.copy()
        body.inertia = b.inertia.copy()
        body.fullinertia = np.full(6, np.nan)  # the compiled diagonal form replaces it
    for f in derived:
        if f.get("name_geom"):
            (sph,) = [
                g for g in mspec.body(f["body"]).geoms if g.type == mujoco.mjtGeom.mjGEOM_SPHERE
            ]
            sph.name = f["geom"]
            changes.append(f"named the foot sphere of body {f['body']!r} {f['geom']!r}")
        mspec.body(f["body"]).add_site(name=f["site"], pos=f["pos"], size=[0.01, 0.0, 0.0])
        pos = ", ".join(f"{x:.6g}" for x in f["pos"])
        changes.append(f"added the foot site {f['site']!r} on body {f['body']!r} at ({pos}) m "
                       f"({f['rule']})")  # fmt: skip
    keep = set(foot_geoms) | ({ground} if gid_ground >= 0 else set())
    dropped = 0
    for geom in list(mspec.geoms):
        if geom.name in keep:
            continue
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            mspec.delete(geom)
            dropped += 1
        else:
            geom.contype, geom.conaffinity = 0, 0
    for mesh in list(mspec.meshes):
        mspec.delete(mesh)
    if dropped:
        changes.append(f"dropped {dropped} mesh geoms (masses kept as explicit inertials)")
    for geom in mspec.geoms:
        if geom.name in foot_geoms:
            geom.contype, geom.conaffinity, geom.condim, geom.priority = 1, 0, 3, 1
    if gid_ground < 0:
        mspec.worldbody.add_geom(name=ground, type=mujoco.mjtGeom.mjGEOM_PLANE,
                                 size=[0, 0, 0.05], contype=0, conaffinity=1, condim=3)  # fmt: skip
        changes.append(f"added the ground plane {ground!r}")
    else:
        g = next(x for x in mspec.geoms if x.name == ground)
        g.contype, g.conaffinity, g.condim = 0, 1, 3
    if not ok_contacts:
        changes.append("only the four foot spheres collide, only with the ground")
    for key, value in opt_changes.items():
        setattr(mspec.option, key, value)
        changes.append(f"option {key} = {physics[key]}")
    try:
        mspec.compile()
        return mspec.to_xml(), changes, legs_feet
    except Exception as err:  # noqa: BLE001
        raise InputError(os.fspath(path), None, f"cannot prepare MJCF: {err}") from None


def _load_mjcf(path: pathlib.Path):
    """(MjSpec, compiled model, changes) of an MJCF file.

    A vendor MJCF whose mesh or texture files are not beside it still loads where
    every body with mesh geoms has an explicit ``<inertial>`` (the meshes would be
    dropped anyway: only the foot spheres collide): meshes, mesh geoms and
    textures are dropped before compiling, and the change says so.

    Raises:
      InputError: the MJCF cannot be read, naming the file and what is missing.
    """
    import mujoco

    try:
        mspec = mujoco.MjSpec.from_file(os.fspath(path))
    except Exception as err:  # noqa: BLE001 - MuJoCo raises ValueError and others
        raise InputError(os.fspath(path), None, f"cannot load MJCF: {err}") from None
    try:
        return mspec, mspec.compile(), []
    except Exception as err:  # noqa: BLE001
        first = err
    if not (mspec.meshes or mspec.textures):
        raise InputError(os.fspath(path), None, f"cannot load MJCF: {first}")
    mspec = mujoco.MjSpec.from_file(os.fspath(path))  # afresh: a failed compile leaves state
    mesh = mujoco.mjtGeom.mjGEOM_MESH
    for body in mspec.bodies[1:]:
        if any(g.type == mesh for g in body.geoms) and not body.explicitinertial:
            raise InputError(os.fspath(path), None, f"cannot load MJCF: {first}; body "
                             f"{body.name!r} takes its mass from mesh geoms: keep the mesh "
                             "files beside the MJCF, or give the body an <inertial>")  # fmt: skip
    n_geoms = 0
    for geom in list(mspec.geoms):
        if geom.type == mesh:
            mspec.delete(geom)
            n_geoms += 1
    textured = {m.name for m in mspec.materials if any(m.textures)}
    for geom in mspec.geoms:
        if geom.material in textured:
            geom.material = ""
    for item in [
        *mspec.meshes,
        *mspec.textures,
        *(m for m in mspec.materials if m.name in textured),
    ]:
        mspec.delete(item)
    try:
        model = mspec.compile()
    except Exception as err:  # noqa: BLE001
        raise InputError(os.fspath(path), None, f"cannot load MJCF: {first} (and without "
                         f"its meshes and textures: {err})") from None  # fmt: skip
    return mspec, model, [f"mesh and texture files not found ({first}): {n_geoms} mesh geoms, "
                          "the meshes and textures dropped before loading (every such body has "
                          "an explicit inertial)"]  # fmt: skip


def _name_id(model, kind, name: str, source: str, field: str) -> int:
    import mujoco

    obj = {"joint": mujoco.mjtObj.mjOBJ_JOINT, "body": mujoco.mjtObj.mjOBJ_BODY,
           "site": mujoco.mjtObj.mjOBJ_SITE, "geom": mujoco.mjtObj.mjOBJ_GEOM}[kind]  # fmt: skip
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise InputError(source, field, f"no {kind} named {name!r} in the MJCF")
    return i


def _body_path(model, ancestor: int, body: int) -> list[int]:
    """Bodies from ``ancestor`` (exclusive) down to ``body`` (inclusive); [] if not below."""
    path = []
    b = body
    while b != ancestor:
        if b == 0:
            return []
        path.append(b)
        b = int(model.body_parentid[b])
    return path[::-1]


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


def build(spec: dict, source: str) -> Robot:
    """The ``Robot`` of a checked spec (``read_spec``) found at ``source``.

    Raises:
      InputError: a name of the spec missing from the MJCF, or a leg that is
        not a 3-joint chain, naming the spec's field.
    """
    import mujoco

    mjcf, changes, legs_feet = _prepare(spec, source)
    model = mujoco.MjModel.from_xml_string(mjcf)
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
    chain = extract_chain(model, joint_ids, trunk, sites, source)
    # actuators: one torque motor (gear 1) per joint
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
    joint_range = np.array([model.jnt_range[j] if model.jnt_limited[j] else (-np.pi, np.pi)
                            for j in flat], np.float64)  # fmt: skip
    q_nominal = np.array([x for e in legs for x in e["nominal"]], np.float64)
    for i, j in enumerate(flat):
        if not joint_range[i, 0] <= q_nominal[i] <= joint_range[i, 1]:
            leg = schema.LEGS[i // 3]
            raise InputError(source, f"legs.{leg}.nominal[{i % 3}]",
                             f"{q_nominal[i]} is outside joint {model.joint(j).name!r}'s range "
                             f"{tuple(joint_range[i])}")  # fmt: skip
    qpos_index = tuple(int(model.jnt_qposadr[j]) for j in flat)
    dof_index = tuple(int(model.jnt_dofadr[j]) for j in flat)
    # nominal pose numbers: height, CoM, inertia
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
    mass = float(model.body_mass[1:].sum())
    thigh = np.linalg.norm(chain.body_pos[:, 2], axis=-1)
    shank = np.linalg.norm(chain.foot_pos, axis=-1)
    leg_length = float(np.mean(thigh + shank))
    feet_b = np.array([data.site_xpos[s] for s in sites]) - data.xpos[trunk]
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


__all__ = [
    "FORMULA",
    "PHYSICS",
    "Chain",
    "Defaults",
    "Robot",
    "build",
    "derive_defaults",
    "extract_chain",
    "from_config",
    "from_spec",
    "load",
    "prepare_mjcf",
    "read_spec",
    "shipped",
    "spec_path",
]
