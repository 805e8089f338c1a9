"""Crawl and trot planners: desired feet in the base frame B, and phases.

The planner is a pure function of time and a ``GaitParams`` pytree, so one
compiled rollout serves both gaits and any speed (``gait`` is data, not a
Python branch). Its output is what HyQ's controller provides to the slip
detector: desired foot positions and velocities in B, and the planned
stance/swing phase of each leg.

The planner works in the horizontal frame H: origin at the trunk, yaw-aligned
with B, z up. The controller rotates its output into B with the trunk's roll
and pitch, so swing heights and footholds stay relative to level ground. For
brevity the fields below keep the suffix ``_b``; they equal B for a level
trunk.

Both gaits share one cyclic foot pattern. A cycle of length ``cycle_s`` gives
each leg one swing window ``[offset_i, offset_i + swing_frac)`` (fractions of
the cycle). Feet are planned in ground coordinates (B plus the planned trunk
travel, the ramped command integrated in closed form): a stance foot keeps
its ground position, so it moves backwards in B at the trunk's commanded
velocity and, tracking its desired position, carries the trunk; its foothold
is L/2 ahead of the nominal one, L = v (1 - swing_frac) cycle_s. A swing foot
stays put in W while it lifts (the first ``SWING_XY_START`` of the swing) and
while it descends (after ``SWING_XY_END``), and moves to the next foothold in
between along a smoothstep; so an early or late touchdown meets the ground at
zero horizontal speed in W (no scuffing, no false slip labels). The height
rises fast (sine) to ``step_height_m`` and descends to meet the ground at the
planned touchdown with a small downward speed (the robot's
``touchdown_speed_mps``); the stance foot then presses on to the robot's
``stance_depth_m`` below the ground over ``press_s``.

* Trot: diagonal pairs LF+RH and RF+LH swing half a cycle apart;
  ``cycle_s = period_s`` and ``swing_frac = 1 - duty``.
* Crawl (quasi-static): legs swing one at a time in the order
  LH -> LF -> RH -> RF, in two pairs per cycle of ``cycle_s = 4 period_s``:
  LH then LF around a quarter of the cycle, RH then RF around three
  quarters, ``CRAWL_PAIR_GAP_S`` apart within a pair (so that one leg's load
  has returned before the next one's fades). Both swings of a pair leave a
  support triangle that contains the same lateral wedge between the
  diagonals, so the trunk needs no move between them: the centre of mass
  sways sideways only, ``crawl_sway_m`` to the right of the feet's centroid
  for the LH/LF pair and to the left for RH/RF, along a cosine of the cycle
  (peak lateral speed 2 pi crawl_sway_m / cycle_s, e.g. 0.05 m/s for 0.05 m
  over 6.4 s) instead of lunging between triangle centroids.

Before the gait starts (the first ``STAND_S``) the trunk moves back so that
the robot's centre of mass (``robot.com_nominal_b``; HyQ's is 3.9 cm ahead of
and 1.5 cm left of the trunk origin) lies over the centroid of the nominal feet: the
trot's diagonal support lines then pass under it, and the crawl's sway is
symmetric.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxslip.model import kinematics
from jaxslip.robots.robot import Robot

CRAWL = 0
TROT = 1
GAITS = {"crawl": CRAWL, "trot": TROT}

# Crawl order LH -> LF -> RH -> RF as leg indices (LF 0, RF 1, LH 2, RH 3).
CRAWL_ORDER = (2, 0, 3, 1)
# Time between the touchdown of a crawl pair's first swing leg and the
# lift-off of its second [s]: at least the load fade-in of the first plus the
# fade-out of the second (FADE_IN_S + FADE_OUT_S).
CRAWL_PAIR_GAP_S = 0.2
# Standing time before the gait starts, and the speed ramp after it [s].
STAND_S = 0.5
RAMP_S = 1.0
# Swing-leg load fade-out before lift-off and fade-in after touchdown [s].
FADE_OUT_S = 0.15
FADE_IN_S = 0.03
# Swing shape (fractions of the swing): the foot moves horizontally (in W)
# only between SWING_XY_START and SWING_XY_END; its apex is at SWING_APEX.
SWING_XY_START = 0.1
SWING_XY_END = 0.75
SWING_APEX = 0.45


def press_s(robot: Robot) -> float:
    """Time a stance foot takes to press on to ``stance_depth_m`` after touchdown [s]."""
    d = robot.defaults
    return 2.0 * d.stance_depth_m / d.touchdown_speed_mps


class GaitParams(NamedTuple):
    """Per-rollout gait parameters (all arrays, so they may be vmapped).

    Attributes:
      gait: () int, CRAWL or TROT.
      vel_cmd_b: (2,) commanded trunk velocity in B, x forward, y left [m/s].
      yaw_rate: () commanded yaw rate [rad/s].
      step_height_m: () swing apex height [m].
      period_s: () trot: gait cycle; crawl: one leg's slot (shift + swing) [s].
      duty: () trot duty factor (stance fraction of the cycle).
      crawl_swing_frac: () crawl: swing duration as a fraction of ``period_s``.
      crawl_sway_m: () crawl: lateral centre-of-mass offset from the feet's
        centroid during a pair of swings [m].
      base_height_m: () desired trunk origin height above the ground [m].
    """

    gait: jax.Array
    vel_cmd_b: jax.Array
    yaw_rate: jax.Array
    step_height_m: jax.Array
    period_s: jax.Array
    duty: jax.Array
    crawl_swing_frac: jax.Array
    crawl_sway_m: jax.Array
    base_height_m: jax.Array


class GaitRef(NamedTuple):
    """Planner output at one instant.

    Attributes:
      foot_pos_des_b: (4, 3) desired foot positions in B [m].
      foot_vel_des_b: (4, 3) desired foot velocities in B [m/s].
      stance: (4,) bool, planned stance phase.
      load: (4,) in [0, 1], planned share of trunk support (fades around swing).
      com_shift_b: (2,) planned trunk shift relative to the feet in B: the
        centring of the CoM and the crawl's sway [m].
      com_shift_vel_b: (2,) its time derivative [m/s].
      base_vel_des_b: (2,) desired trunk velocity in B (ramped command plus
        CoM shift velocity) [m/s].
      yaw_rate_des: () desired yaw rate (ramped) [rad/s].
      ground_weight: (4,) in [0, 1], how much the controller references the
        foot's height to the ground (true trunk height) instead of the trunk:
        1 in swing from the apex on, fading in the rise and after touchdown.
      swing_lock: (4,) 1.0 for swing feet that must stay put in W
        horizontally (lift-off and descent parts of the swing), else 0.
      swing_progress: (4,) progress through the swing in [0, 1] (0 in stance).
      unload: (4,) stance feet's load fade-out before lift-off, 0 (full
        load) to 1 (lift-off); 0 in swing and before the gait starts.
    """

    foot_pos_des_b: jax.Array
    foot_vel_des_b: jax.Array
    stance: jax.Array
    load: jax.Array
    com_shift_b: jax.Array
    com_shift_vel_b: jax.Array
    base_vel_des_b: jax.Array
    yaw_rate_des: jax.Array
    ground_weight: jax.Array
    swing_lock: jax.Array
    swing_progress: jax.Array
    unload: jax.Array


def default_params(
    robot: Robot, gait: str = "trot", speed_mps: float = 0.3, **overrides
) -> GaitParams:
    """Sensible parameters for ``gait`` ("crawl" or "trot") at forward speed, for a robot.

    Step height, period and sway are the robot's defaults (``robot.defaults``:
    Froude-scaled from its leg length); the trunk height is its nominal height.
    """
    if gait not in GAITS:
        raise ValueError(f"unknown gait {gait!r}; expected one of {sorted(GAITS)}")
    d = robot.defaults
    values = dict(
        gait=GAITS[gait],
        vel_cmd_b=np.array([speed_mps, 0.0]),
        yaw_rate=0.0,
        step_height_m=d.crawl_step_height_m if gait == "crawl" else d.trot_step_height_m,
        period_s=d.crawl_period_s if gait == "crawl" else d.trot_period_s,
        duty=0.6,
        crawl_swing_frac=0.375,
        crawl_sway_m=d.crawl_sway_m,
        base_height_m=robot.nominal_height_m,
    )
    values.update(overrides)
    return GaitParams(
        **{
            k: jnp.asarray(v, dtype=jnp.int32 if k == "gait" else jnp.float32)
            for k, v in values.items()
        }
    )


def nominal_footholds_b(robot: Robot, base_height_m: jax.Array) -> jax.Array:
    # the foot-site height when the sphere touches level ground (no stance depth)
    """Nominal stance footholds in B (4, 3) for a trunk at ``base_height_m`` [m]."""
    xy = nominal_feet_b(robot)[:, :2]
    z = -(base_height_m - robot.foot_radius_m)
    return jnp.concatenate(
        [jnp.asarray(xy, jnp.float32), jnp.broadcast_to(z, (4, 1)).astype(jnp.float32)], -1
    )


@functools.cache
def nominal_feet_b(robot: Robot) -> np.ndarray:
    """(4, 3) feet in B at the nominal pose [m] (float32 kinematics, as the rollout uses)."""
    with jax.ensure_compile_time_eval():
        q = jnp.asarray(robot.q_nominal, jnp.float32)
        return np.asarray(kinematics.foot_positions(robot, q))


def _smoothstep(x: jax.Array) -> jax.Array:
    x = jnp.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def swing_xy_progress(swing_progress: jax.Array) -> jax.Array:
    """Planned horizontal progress of a swing foot in [0, 1] from its swing progress.

    0 while the foot lifts (below SWING_XY_START), a smoothstep up to 1 at
    SWING_XY_END, 1 while it descends.
    """
    return _smoothstep((swing_progress - SWING_XY_START) / (SWING_XY_END - SWING_XY_START))


def _pattern(params: GaitParams):
    """Cycle length [s], swing fraction, per-leg lift-off phases (4,), as fractions."""
    is_trot = params.gait == TROT
    cycle = jnp.where(is_trot, params.period_s, 4.0 * params.period_s)
    swing = jnp.where(is_trot, 1.0 - params.duty, params.crawl_swing_frac / 4.0)
    trot_offset = jnp.array([0.0, 0.5, 0.5, 0.0])
    # crawl: pairs LH -> LF around 1/4 of the cycle and RH -> RF around 3/4
    half_gap = 0.5 * CRAWL_PAIR_GAP_S / cycle
    first = 0.25 - half_gap - swing  # LH, then RH half a cycle later
    second = 0.25 + half_gap  # LF, then RF
    crawl_offset = jnp.stack([second, second + 0.5, first, first + 0.5])  # LF, RF, LH, RH
    offset = jnp.where(is_trot, trot_offset, crawl_offset)
    return cycle, swing, offset


def _com_shift(robot: Robot, params: GaitParams, t: jax.Array) -> jax.Array:
    """Planned trunk shift relative to the feet, in B (2,), at time t since the start.

    During the stand the trunk moves back by the CoM offset, so that the CoM
    lies over the feet's centroid; in the crawl the CoM then sways sideways:
    to -crawl_sway_m (right) at the LH/LF pair's centre t_c = cycle / 4 and
    to +crawl_sway_m at the RH/RF pair's, y = -a cos(2 pi (t_gait - t_c) /
    cycle), reached from the centre by a smoothstep that ends at the first
    lift-off (LH).
    """
    com = jnp.asarray(robot.com_nominal_b[:2], jnp.float32)
    centre = -com * _smoothstep(t / STAND_S)
    t_gait = jnp.maximum(t - STAND_S, 0.0)
    cycle, swing, _ = _pattern(params)
    t_centre = 0.25 * cycle
    t_first = (0.25 - swing) * cycle - 0.5 * CRAWL_PAIR_GAP_S
    a = params.crawl_sway_m
    sway = jnp.where(
        t_gait < t_centre,
        -a * _smoothstep(t_gait / t_first),
        -a * jnp.cos(2.0 * jnp.pi * (t_gait - t_centre) / cycle),
    )
    sway = jnp.where(params.gait == TROT, 0.0, sway)
    return centre + jnp.stack([jnp.zeros_like(sway), sway])


def _feet(robot: Robot, params: GaitParams, t: jax.Array):
    """Desired feet in B (4, 3), stance (4,), load (4,), CoM shift (2,) at time t."""
    t_gait = t - STAND_S
    started = t_gait >= 0.0
    t_gait = jnp.maximum(t_gait, 0.0)
    cycle, swing, offset = _pattern(params)
    # trot: start just after the second pair's touchdown, so that all four
    # feet stand at t_gait = 0 and the first pair lifts off a little later
    # crawl: every leg stands at t_gait = 0 (LH lifts off first)
    lead = jnp.where(params.gait == TROT, jnp.maximum(0.5 - swing, 0.0), 0.0)
    phase = jnp.mod(t_gait / cycle - offset - lead, 1.0)  # (4,) 0 at lift-off
    stance = (phase >= swing) | ~started
    nominal = nominal_footholds_b(robot, params.base_height_m)
    # velocity of the trunk at each nominal foothold (yaw rate adds w x p)
    ramp = jnp.clip(t_gait / RAMP_S, 0.0, 1.0)
    # Feet are planned in ground coordinates G = xy_B + D(t), where D is the
    # planned trunk travel at each nominal foothold (the ramped velocity
    # v (+ yaw rate x p) integrated in closed form): a stance foot keeps its G
    # (it stays put in W, carrying the trunk), a swing foot moves its G from
    # the last foothold to the next. The foothold of a stance that begins at
    # t_td is +L/2 ahead of the nominal one, L = v(t_td) x stance time.
    v_full = params.vel_cmd_b[None, :] + params.yaw_rate * jnp.stack(
        [-nominal[:, 1], nominal[:, 0]], -1
    )  # (4, 2)
    stance_s = (1.0 - swing) * cycle
    swing_s = swing * cycle

    def travel(tg):  # (4,) times -> (4, 2) planned trunk travel D
        tg = jnp.maximum(tg, 0.0)
        d = jnp.where(tg < RAMP_S, 0.5 * tg * tg / RAMP_S, tg - 0.5 * RAMP_S)
        return v_full * d[:, None]

    def foothold(t_td):  # (4,) touchdown times -> (4, 2) G of that stance
        r = jnp.clip(t_td / RAMP_S, 0.0, 1.0)
        return 0.5 * v_full * (r * stance_s)[:, None] + travel(t_td)

    t_td_this = t_gait - (phase - swing) * cycle  # stance legs: their touchdown
    t_lo = t_gait - phase * cycle  # swing legs: their lift-off
    g_stance = foothold(t_td_this)
    g_from = foothold(t_lo - stance_s)
    g_to = foothold(t_lo + swing_s)
    # swing: the foot stays put in W while it lifts (s < SWING_XY_START) and
    # while it descends onto the ground (s > SWING_XY_END), so that an early or
    # late touchdown meets the ground at zero horizontal speed in W; in between
    # it moves along a smoothstep
    s_swing = jnp.clip(phase / swing, 0.0, 1.0)
    g = swing_xy_progress(s_swing)
    g_swing = g_from + (g_to - g_from) * g[:, None]
    now = travel(jnp.broadcast_to(t_gait, (4,)))
    xy_stance = g_stance - now
    xy_swing = g_swing - now
    # height above level ground: a fast sine rise from the stance target
    # (stance_depth_m below the ground) to the apex, then a descent that
    # meets the ground at s = 1 with a small downward speed touchdown_speed_mps;
    # after touchdown the foot presses on to stance_depth_m below the ground
    # over press_s (cubic, continuous in position and velocity).
    apex = SWING_APEX
    h = params.step_height_m
    depth = robot.defaults.stance_depth_m
    touchdown_speed = robot.defaults.touchdown_speed_mps
    press = press_s(robot)
    rise = -depth + (h + depth) * jnp.sin(0.5 * jnp.pi * jnp.clip(s_swing / apex, 0.0, 1.0))
    x = jnp.clip((s_swing - apex) / (1.0 - apex), 0.0, 1.0)
    m_end = -touchdown_speed * (1.0 - apex) * swing_s
    descend = h * (2 * x**3 - 3 * x**2 + 1) + m_end * (x**3 - x**2)
    z_swing = jnp.where(s_swing <= apex, rise, descend)
    t_since_touchdown = (phase - swing) * cycle
    # legs standing since before the gait started are already pressed in
    pressed = ~started | (t_since_touchdown >= t_gait - 1e-6)
    u = jnp.clip(t_since_touchdown / press, 0.0, 1.0)
    m_press = -touchdown_speed * press
    z_stance = m_press * (u**3 - 2 * u**2 + u) - depth * (-2 * u**3 + 3 * u**2)
    z_stance = jnp.where(pressed, -depth, z_stance)
    xy = jnp.where(stance[:, None], xy_stance, xy_swing)
    z = jnp.where(stance, z_stance, z_swing)
    shift = _com_shift(robot, params, t)
    pos = nominal + jnp.concatenate([xy - shift[None, :], z[:, None]], -1)
    # load share: fade out before lift-off, fade in after touchdown
    t_to_liftoff = (1.0 - phase) * cycle
    fade_out = jnp.minimum(FADE_OUT_S, 0.4 * (1.0 - swing) * cycle)
    # the first lift-offs after the start fade out from the start on
    fade_out = jnp.maximum(jnp.minimum(fade_out, t_gait + t_to_liftoff), 1e-3)
    # (feet standing since before the start carry their share from the start)
    fade_in = jnp.where(pressed, 1.0, jnp.clip(t_since_touchdown / FADE_IN_S, 0.0, 1.0))
    load = jnp.clip(t_to_liftoff / fade_out, 0.0, 1.0) * fade_in
    load = jnp.where(started, load, 1.0)
    load = jnp.where(stance, jnp.maximum(load, 0.02), 0.0)
    # the controller references a swing foot's height to the ground (true
    # trunk height) rather than to the trunk: weight 0 at lift-off, 1 from the
    # apex on, back to 0 over the press after touchdown
    ground_weight = jnp.where(
        stance,
        jnp.where(pressed, 0.0, 1.0 - _smoothstep(u)),
        _smoothstep(s_swing / apex),
    )
    # swing feet that must stay put in W horizontally (lifting, descending)
    lock = ~stance & ((s_swing < SWING_XY_START) | (s_swing > SWING_XY_END))
    # stance feet fading out before lift-off: 0 (full load) -> 1 (lift-off)
    unload = jnp.where(stance & started, 1.0 - jnp.clip(t_to_liftoff / fade_out, 0.0, 1.0), 0.0)
    extra = (ground_weight, lock.astype(jnp.float32), jnp.where(stance, 0.0, s_swing), unload)
    return pos, stance, load, shift, ramp, extra


def gait_reference(robot: Robot, params: GaitParams, t: jax.Array) -> GaitRef:
    """The planner at time ``t`` [s] (t >= 0), for one rollout.

    Velocities are the exact time derivatives of the planned positions
    (forward-mode autodiff through the planner).

    Args:
      robot: the robot (static).
      params: gait parameters (unbatched; vmap for many rollouts).
      t: () time since the start of the gait [s].

    Returns:
      GaitRef with desired foot positions/velocities in B and phases.
    """
    t = jnp.asarray(t, jnp.float32)

    def pos_and_shift(tt):
        pos, _, _, shift, _, _ = _feet(robot, params, tt)
        return pos, shift

    (pos, shift), (vel, shift_vel) = jax.jvp(pos_and_shift, (t,), (jnp.ones_like(t),))
    _, stance, load, _, ramp, (ground_weight, lock, swing_s, unload) = _feet(robot, params, t)
    base_vel = ramp * params.vel_cmd_b + shift_vel
    return GaitRef(
        pos,
        vel,
        stance,
        load,
        shift,
        shift_vel,
        base_vel,
        ramp * params.yaw_rate,
        ground_weight,
        lock,
        swing_s,
        unload,
    )
