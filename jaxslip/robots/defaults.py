"""A robot's defaults (SPEC §13): ``Defaults``, derived from its size by one formula.

Controller gains, gait ranges, contact thresholds: every ``Defaults`` field comes
from the robot's mass, inertia and leg length by ``derive_defaults`` (its
constants: ``FORMULA``); a spec's ``[defaults]`` table may override any of them
(``_defaults``), each override within its field's range (``_DEFAULT_RULES``,
checked when the spec is read: ``jaxslip.robots.spec``). Plain Python: no NumPy,
no MuJoCo.
"""

import dataclasses
import math

from jaxslip.errors import InputError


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
#: The ``Defaults`` fields that are (low, high) ranges.
_PAIRS = frozenset(f.name for f in dataclasses.fields(Defaults) if f.type is not float)


__all__ = ["FORMULA", "Defaults", "derive_defaults"]
