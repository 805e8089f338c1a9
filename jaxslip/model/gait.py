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
planned touchdown with a small downward speed ``TOUCHDOWN_SPEED``; the stance
foot then presses on to ``STANCE_DEPTH_M`` below the ground over ``PRESS_S``.

* Trot: diagonal pairs LF+RH and RF+LH swing half a cycle apart;
  ``cycle_s = period_s`` and ``swing_frac = 1 - duty``.
* Crawl (statically stable): legs swing one at a time in the order
  LH -> LF -> RH -> RF. Each leg's slot of ``period_s`` seconds begins with a
  trunk shift of ``(1 - crawl_swing_frac) period_s`` seconds that moves the
  centre of mass 60 % of the way towards the centroid of the next support
  triangle, then the leg swings. ``cycle_s = 4 period_s``.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxslip.model import hyq, kinematics

CRAWL = 0
TROT = 1
GAITS = {"crawl": CRAWL, "trot": TROT}

# Crawl order LH -> LF -> RH -> RF as leg indices (LF 0, RF 1, LH 2, RH 3).
CRAWL_ORDER = (2, 0, 3, 1)
CRAWL_SHIFT_FRACTION = 0.6
# Standing time before the gait starts, and the speed ramp after it [s].
STAND_S = 0.5
# Stance feet are commanded this far below level ground [m].
STANCE_DEPTH_M = 0.01
RAMP_S = 1.0
# Swing-leg load fade-out before lift-off and fade-in after touchdown [s].
FADE_OUT_S = 0.15
FADE_IN_S = 0.03
# Swing shape (fractions of the swing): the foot moves horizontally (in W)
# only between SWING_XY_START and SWING_XY_END; its apex is at SWING_APEX.
SWING_XY_START = 0.1
SWING_XY_END = 0.75
SWING_APEX = 0.45
# Downward foot speed at the planned touchdown, and the time the foot then
# takes to press on to STANCE_DEPTH_M below the ground [m/s], [s].
TOUCHDOWN_SPEED = 0.15
PRESS_S = 2.0 * STANCE_DEPTH_M / TOUCHDOWN_SPEED


class GaitParams(NamedTuple):
    """Per-rollout gait parameters (all arrays, so they may be vmapped).

    Attributes:
      gait: () int, CRAWL or TROT.
      vel_cmd_b: (2,) commanded trunk velocity in B, x forward, y left [m/s].
      yaw_rate: () commanded yaw rate [rad/s].
      step_height_m: () swing apex height [m].
      period_s: () trot: gait cycle; crawl: one leg's slot (shift + swing) [s].
      duty: () trot duty factor (stance fraction of the cycle).
      crawl_swing_frac: () crawl: swing fraction of a leg's slot.
      base_height_m: () desired trunk origin height above the ground [m].
    """

    gait: jax.Array
    vel_cmd_b: jax.Array
    yaw_rate: jax.Array
    step_height_m: jax.Array
    period_s: jax.Array
    duty: jax.Array
    crawl_swing_frac: jax.Array
    base_height_m: jax.Array


class GaitRef(NamedTuple):
    """Planner output at one instant.

    Attributes:
      foot_pos_des_b: (4, 3) desired foot positions in B [m].
      foot_vel_des_b: (4, 3) desired foot velocities in B [m/s].
      stance: (4,) bool, planned stance phase.
      load: (4,) in [0, 1], planned share of trunk support (fades around swing).
      com_shift_b: (2,) planned CoM shift in B (crawl; zero for trot) [m].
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


def default_params(gait: str = "trot", speed_mps: float = 0.3, **overrides) -> GaitParams:
    """Returns sensible parameters for ``gait`` ("crawl" or "trot") at forward speed."""
    if gait not in GAITS:
        raise ValueError(f"unknown gait {gait!r}; expected one of {sorted(GAITS)}")
    values = dict(
        gait=GAITS[gait],
        vel_cmd_b=np.array([speed_mps, 0.0]),
        yaw_rate=0.0,
        step_height_m=0.1 if gait == "crawl" else 0.06,
        period_s=1.6 if gait == "crawl" else 0.7,
        duty=0.6,
        crawl_swing_frac=0.375,
        base_height_m=hyq.nominal_base_height(),
    )
    values.update(overrides)
    return GaitParams(
        **{
            k: jnp.asarray(v, dtype=jnp.int32 if k == "gait" else jnp.float32)
            for k, v in values.items()
        }
    )


def nominal_footholds_b(base_height_m: jax.Array) -> jax.Array:
    # the foot-site height when the sphere touches level ground (no stance depth)
    """Nominal stance footholds in B (4, 3) for a trunk at ``base_height_m`` [m]."""
    xy = _nominal_feet_b()[:, :2]
    z = -(base_height_m - hyq.FOOT_RADIUS_M)
    return jnp.concatenate(
        [jnp.asarray(xy, jnp.float32), jnp.broadcast_to(z, (4, 1)).astype(jnp.float32)], -1
    )


@functools.cache
def _nominal_feet_b() -> np.ndarray:
    with jax.ensure_compile_time_eval():
        return np.asarray(kinematics.foot_positions(jnp.asarray(hyq.Q_NOMINAL, jnp.float32)))


@functools.cache
def _crawl_targets() -> np.ndarray:
    """CoM shift target (4, 2) in B for each crawl slot k (the slot's swing leg)."""
    feet = _nominal_feet_b()[:, :2]
    com = _nominal_com_b()
    targets = []
    for leg in CRAWL_ORDER:
        support = [i for i in range(4) if i != leg]
        targets.append(CRAWL_SHIFT_FRACTION * (feet[support].mean(0) - com))
    return np.asarray(targets)


@functools.cache
def _nominal_com_b() -> np.ndarray:
    # Whole-robot CoM in B at Q_NOMINAL, from the model (x 0.039, y 0.015 m).
    model = hyq.hyq_model()
    data = mujoco.MjData(model)
    data.qpos[7:] = hyq.Q_NOMINAL
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    return np.asarray(data.subtree_com[model.body("trunk").id][:2] - data.qpos[:2])


def _smoothstep(x: jax.Array) -> jax.Array:
    x = jnp.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _pattern(params: GaitParams):
    """Cycle length [s], swing fraction, per-leg swing offsets (4,), as fractions."""
    is_trot = params.gait == TROT
    cycle = jnp.where(is_trot, params.period_s, 4.0 * params.period_s)
    swing = jnp.where(is_trot, 1.0 - params.duty, params.crawl_swing_frac / 4.0)
    trot_offset = jnp.array([0.0, 0.5, 0.5, 0.0])
    # crawl: slot k = position of the leg in CRAWL_ORDER; its swing starts after the shift
    slot = np.argsort(CRAWL_ORDER).astype(np.float32)
    crawl_offset = (slot + 1.0 - params.crawl_swing_frac) / 4.0
    offset = jnp.where(is_trot, trot_offset, crawl_offset)
    return cycle, swing, offset


def _com_shift(params: GaitParams, t: jax.Array) -> jax.Array:
    """Crawl CoM shift in B (2,) at time t: smooth moves between slot targets."""
    targets = jnp.asarray(_crawl_targets(), jnp.float32)
    slot_f = t / params.period_s
    k = jnp.floor(slot_f).astype(jnp.int32)
    frac = slot_f - k
    shift_frac = 1.0 - params.crawl_swing_frac
    blend = _smoothstep(frac / shift_frac)
    prev = targets[(k - 1) % 4]
    cur = targets[k % 4]
    # the first slot starts from the nominal pose
    prev = jnp.where(k == 0, jnp.zeros(2), prev)
    shift = prev + blend * (cur - prev)
    return jnp.where(params.gait == TROT, jnp.zeros(2), shift)


def _feet(params: GaitParams, t: jax.Array):
    """Desired feet in B (4, 3), stance (4,), load (4,), CoM shift (2,) at time t."""
    t_gait = t - STAND_S
    started = t_gait >= 0.0
    t_gait = jnp.maximum(t_gait, 0.0)
    cycle, swing, offset = _pattern(params)
    # trot: start just after the second pair's touchdown, so that all four
    # feet stand at t_gait = 0 and the first pair lifts off a little later
    # crawl: the last leg of the order starts exactly at its touchdown phase;
    # a small negative lead keeps it in stance against rounding
    lead = jnp.where(params.gait == TROT, jnp.maximum(0.5 - swing, 0.0), -1e-3)
    phase = jnp.mod(t_gait / cycle - offset - lead, 1.0)  # (4,) 0 at lift-off
    stance = (phase >= swing) | ~started
    nominal = nominal_footholds_b(params.base_height_m)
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
    g = _smoothstep((s_swing - SWING_XY_START) / (SWING_XY_END - SWING_XY_START))
    g_swing = g_from + (g_to - g_from) * g[:, None]
    now = travel(jnp.broadcast_to(t_gait, (4,)))
    xy_stance = g_stance - now
    xy_swing = g_swing - now
    # height above level ground: a fast sine rise from the stance target
    # (STANCE_DEPTH_M below the ground) to the apex, then a descent that
    # meets the ground at s = 1 with a small downward speed TOUCHDOWN_SPEED;
    # after touchdown the foot presses on to STANCE_DEPTH_M below the ground
    # over PRESS_S (cubic, continuous in position and velocity).
    apex = SWING_APEX
    h = params.step_height_m
    depth = STANCE_DEPTH_M
    rise = -depth + (h + depth) * jnp.sin(0.5 * jnp.pi * jnp.clip(s_swing / apex, 0.0, 1.0))
    x = jnp.clip((s_swing - apex) / (1.0 - apex), 0.0, 1.0)
    m_end = -TOUCHDOWN_SPEED * (1.0 - apex) * swing_s
    descend = h * (2 * x**3 - 3 * x**2 + 1) + m_end * (x**3 - x**2)
    z_swing = jnp.where(s_swing <= apex, rise, descend)
    t_since_touchdown = (phase - swing) * cycle
    # legs standing since before the gait started are already pressed in
    pressed = ~started | (t_since_touchdown >= t_gait - 1e-6)
    u = jnp.clip(t_since_touchdown / PRESS_S, 0.0, 1.0)
    m_press = -TOUCHDOWN_SPEED * PRESS_S
    z_stance = m_press * (u**3 - 2 * u**2 + u) - depth * (-2 * u**3 + 3 * u**2)
    z_stance = jnp.where(pressed, -depth, z_stance)
    xy = jnp.where(stance[:, None], xy_stance, xy_swing)
    z = jnp.where(stance, z_stance, z_swing)
    shift = _com_shift(params, t_gait)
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


def gait_reference(params: GaitParams, t: jax.Array) -> GaitRef:
    """The planner at time ``t`` [s] (t >= 0), for one rollout.

    Velocities are the exact time derivatives of the planned positions
    (forward-mode autodiff through the planner).

    Args:
      params: gait parameters (unbatched; vmap for many rollouts).
      t: () time since the start of the gait [s].

    Returns:
      GaitRef with desired foot positions/velocities in B and phases.
    """
    t = jnp.asarray(t, jnp.float32)

    def pos_and_shift(tt):
        pos, _, _, shift, _, _ = _feet(params, tt)
        return pos, shift

    (pos, shift), (vel, shift_vel) = jax.jvp(pos_and_shift, (t,), (jnp.ones_like(t),))
    _, stance, load, _, ramp, (ground_weight, lock, swing_s, unload) = _feet(params, t)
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
