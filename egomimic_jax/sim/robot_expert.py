"""The scripted teleoperator for Continuous Object-in-Bowl (right arm), as a pure, batched policy.

A task-space waypoint planner: each phase of the cycle (approach the toy, descend, close, lift, carry
over the bowl, release, approach the bowl's rim, grasp it, lift, roll the bowl to dump the toy, roll
back, set the bowl down, open, retreat) has a TCP pose and a gripper target computed from the
simulator state when the phase begins. Between waypoints the TCP follows a minimum-jerk path (slerp
for rotation); each control step solves IK warm-started from the previous command, falling back to
a joint-space minimum-jerk blend toward the waypoint's own IK solution if a step's IK misses. The
actuators execute the joint targets through contact physics: no welds, no teleporting.

Demos differ through timing jitter (each phase's duration scaled by U(1 - j, 1 + j)), approach noise
on waypoints, and the per-episode scene. The bowl is grasped at the middle of one octagon wall on its
side as seen from the shoulder, pads flush with the flared wall, closing across the wall toward the
bowl's center; it is carried to a pour spot chosen so the dumped toy lands clear of where the bowl
returns, tipped about the closing axis and rocked while tipped, tipped again the other way if the
toy stayed in, brought back and set down where it was picked up (moved away from the toy if the toy
landed there).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

from egomimic_jax import geometry
from egomimic_jax.robots import ik as ik_lib
from egomimic_jax.robots import viperx
from egomimic_jax.sim import batch_switch, bowl_task
from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import objects

OPEN, CLOSED = 0.057, 0.021
# Fingers around the bowl's wall open only this far: the inner pad then stays clear of a toy
# resting against the wall inside the bowl, and closing on the 8 mm wall takes less time.
RIM_OPEN = 0.040

# (name, base duration s, gripper target)
PHASES = (
    ("toy_above", 1.1, OPEN),
    ("toy_descend", 0.6, OPEN),
    ("toy_close", 0.45, CLOSED),
    ("toy_lift", 0.6, CLOSED),
    ("bowl_above", 1.0, CLOSED),
    ("bowl_lower", 0.4, CLOSED),
    ("toy_release", 0.35, OPEN),
    ("rim_above", 1.0, RIM_OPEN),
    ("rim_descend", 0.6, RIM_OPEN),
    ("rim_close", 0.45, CLOSED),
    ("bowl_lift", 0.8, CLOSED),
    ("bowl_carry", 0.8, CLOSED),
    ("pour", 1.0, CLOSED),
    ("pour_hold", 0.5, CLOSED),
    ("unpour", 1.0, CLOSED),
    ("bowl_return", 0.8, CLOSED),
    ("bowl_down", 0.8, CLOSED),
    ("bowl_settle", 0.2, CLOSED),
    ("rim_release", 0.35, RIM_OPEN),
    ("retreat", 0.5, RIM_OPEN),
)
PHASE = {n: i for i, (n, _, _) in enumerate(PHASES)}
DURATIONS = jnp.array([d for _, d, _ in PHASES])
GRIPS = jnp.array([g for _, _, g in PHASES])
# Bowl carries before pouring, (outward along the grasp's radius, along the rim's tangent) m.
CARRIES = jnp.array([[-0.09, 0.0], [-0.05, 0.13], [-0.05, -0.13], [0.04, 0.17], [0.04, -0.17]])
PITCHES = jnp.array([0.5, 0.3, 0.75, 1.0])  # approach tilt candidates, rad from vertical


@dataclasses.dataclass(frozen=True)
class ExpertConfig:
  timing_jitter: float = 0.2
  pos_noise: float = 0.004  # m, per-waypoint approach noise
  above: float = 0.08  # m above a grasp for approach waypoints
  carry_z: float = 0.14  # TCP height while carrying the toy
  pour_z: float = 0.17  # TCP height while pouring
  pour_angle: float = 1.8  # rad
  rim_depth: float = 0.018  # m along the wall from the rim's top to the TCP
  track_iters: int = 8
  goal_iters: int = 30
  speed: float = 1.0  # >1 is faster
  # While the tipped bowl is held it is rocked back by this fraction of the pour, at shake_hz: the
  # jolts free a toy lying against the down-hill wall.
  shake: float = 0.15
  shake_hz: float = 3.0
  max_pours: int = 2  # pours of one grasp while the toy stays in the bowl
  max_joint_speed: float = 4.0  # rad/s


@struct.dataclass
class ExpertState:
  phase: jax.Array  # () int32
  t0: jax.Array  # () int32 control step the phase began
  dur: jax.Array  # () int32 steps
  p0: jax.Array  # (3,) TCP start of the phase (world)
  R0: jax.Array  # (3, 3)
  p1: jax.Array  # (3,) waypoint
  R1: jax.Array
  q_start: jax.Array  # (6,) commanded joints at the phase start
  q_goal: jax.Array  # (6,) IK of the waypoint
  q_cmd: jax.Array  # (6,) last command
  g0: jax.Array  # () gripper at phase start
  anchor_p: jax.Array  # (3,) rim grasp pose, kept for pouring and setting the bowl down
  anchor_R: jax.Array
  anchor_q: jax.Array  # (6,) commanded joints holding the lifted bowl, where unpouring returns
  pour_sign: jax.Array  # () +-1
  pours: jax.Array  # () int32 pours of the current bowl grasp
  rng: jax.Array
  cycles: jax.Array  # () int32 completed cycles
  ik_fail: jax.Array  # () int32 waypoints whose IK missed


def _min_jerk(s):
  s = jnp.clip(s, 0.0, 1.0)
  return s**3 * (10 - 15 * s + 6 * s * s)


def _slerp_R(R0, R1, s):
  dR = R1 @ R0.T
  w = geometry.rot_log(dR)
  ang = jnp.linalg.norm(w)
  axis = w / jnp.maximum(ang, 1e-9)
  return geometry.axis_angle_to_mat(axis, ang * s) @ R0


def _horizontal(v):
  v = v.at[2].set(0.0)
  return v / jnp.maximum(jnp.linalg.norm(v), 1e-9)


class BowlExpert:
  def __init__(self, env: env_lib.BowlEnv, cfg: ExpertConfig = ExpertConfig()):
    self.env = env
    self.cfg = cfg
    self.dt = 1.0 / env.cfg.control_hz
    self.flare = jnp.array([b.flare for b in objects.BOWLS], jnp.float32)
    self.toy_half = jnp.array([t.half_extent_x for t in objects.TOYS], jnp.float32)

  # ---- helpers ---------------------------------------------------------------------------------
  def _T_base(self, es):
    return env_lib.geometry.make_T(es.data.xmat[self.env.base_body["right"]],
                                   es.data.xpos[self.env.base_body["right"]])

  def _q_right(self, es):
    return es.data.qpos[self.env.arm_qadr["right"]]

  def _solve(self, p, Rs, q_init, T_base, flip):
    """IK over rotation candidates Rs (K, 3, 3). Returns (q, ok, R) of the first candidate that
    solves, else the best one. With `flip`, each candidate's closing axis may also be reversed
    (a half turn about the approach axis, seeded with wrist_rotate turned by pi): the fingers are
    symmetric, and the home pose keeps forearm_roll and wrist_rotate near their +-pi limits, so
    one of the two finger orders is often out of range while the other is easy."""
    K = Rs.shape[0]
    flipR = Rs @ jnp.diag(jnp.array([1.0, -1.0, -1.0]))
    q5 = q_init[5] - jnp.sign(q_init[5]) * jnp.pi
    Rs_all = jnp.concatenate([Rs, flipR])
    q_all = jnp.concatenate([jnp.broadcast_to(q_init, (K, 6)),
                             jnp.broadcast_to(q_init.at[5].set(q5), (K, 6))])
    res = jax.vmap(lambda R, q0: ik_lib.ik(p, R, q0, T_base, iters=self.cfg.goal_iters,
                                           wrap=False))(Rs_all, q_all)
    allowed = jnp.r_[jnp.ones(K, bool), jnp.full(K, flip)]
    ok = res.ok & allowed
    # Prefer the first ok candidate; among none, the smallest error.
    score = jnp.where(ok, jnp.arange(2 * K), 100 + res.pos_err * 1e3 + res.rot_err
                      + jnp.where(allowed, 0.0, 1e6))
    i = jnp.argmin(score)
    return res.q[i], ok[i], Rs_all[i]

  def _down_rot(self, p, closing_hint, shoulder_xy, cur_R):
    """R_fn for a downward approach at p leaning away from the shoulder, fingers along ±hint
    (the sign closer to the current closing axis, to spare the wrist a half turn)."""
    az = jnp.arctan2(p[1] - shoulder_xy[1], p[0] - shoulder_xy[0])
    hint = jnp.where(jnp.dot(closing_hint, cur_R[:, 1]) < 0, -closing_hint, closing_hint)
    return lambda pitch: ik_lib.approach_rot(ik_lib.tilted_down(pitch, az), hint)

  # ---- waypoint of a phase -----------------------------------------------------------------------
  def _waypoint(self, x: ExpertState, es: env_lib.EnvState, phase, rng):
    env, cfg = self.env, self.cfg
    d = es.data
    toy_p = d.xpos[env.toy_body]
    toy_R = d.xmat[env.toy_body]
    bowl_p = d.xpos[env.bowl_body]
    rim_r = env.rim_radius[es.bowl]
    rim_z = env.rim_z[es.bowl]
    T_base = self._T_base(es)
    shoulder = T_base[:3, 3]
    noise = jax.random.uniform(rng, (3,), minval=-cfg.pos_noise, maxval=cfg.pos_noise)
    toy_close = _horizontal(toy_R[:, 1])  # across the toy's long axis
    grasp_z = jnp.maximum(toy_p[2] - 0.002, 0.02)
    # Rim grasp: the bowl's side as seen from the shoulder, on the side toward the right arm, at
    # the middle of the octagon's nearest wall (a seam between two walls would give the pads two
    # faces at an angle, and its radius is 8% larger). The pads lie flush with the flared wall:
    # vertical pads touch a wall leaning 0.3 rad outward along one line only, and the bowl then
    # pivots about that line until the wall is flat against them (tilting the bowl by the flare).
    bowl_R = d.xmat[env.bowl_body]
    flare = self.flare[es.bowl]
    u = _horizontal(bowl_p - shoulder)
    v = jnp.array([-u[1], u[0], 0.0])
    v = jnp.where(v[1] < 0, v, -v)  # from the grasp toward the center
    db = bowl_R.T @ -v
    step = 2 * math.pi / objects.N_BOWL_WALLS
    phi = jnp.round(jnp.arctan2(db[1], db[0]) / step) * step
    e = bowl_R @ jnp.array([jnp.cos(phi), jnp.sin(phi), 0.0])  # outward through the wall's middle
    zb = bowl_R[:, 2]
    rim_top = bowl_p + rim_r * e + rim_z * zb
    wall_down = -jnp.sin(flare) * e - jnp.cos(flare) * zb  # along the wall, toward its foot
    wall_in = -jnp.cos(flare) * e + jnp.sin(flare) * zb  # the wall's inward normal
    tang = jnp.cross(zb, e)
    tang = jnp.where(jnp.dot(tang, u) > 0, tang, -tang)  # leaning away from the shoulder
    rim_grasp = rim_top + cfg.rim_depth * wall_down
    hint_in = jnp.where(jnp.dot(wall_in, x.R1[:, 1]) < 0, -wall_in, wall_in)

    def rim_rot(pitch):
      return ik_lib.approach_rot(jnp.cos(pitch) * wall_down + jnp.sin(pitch) * tang, hint_in)

    # Where the bowl is poured. Tipped about the closing axis, the bowl swings over the hand and
    # the toy lands on the grasp's far side, about a rim radius and a few cm beyond the bowl's
    # center (against e); set down again on top of the toy the bowl lands tilted and is knocked
    # over by the next pick. Of a few carries (in the grasp's radial/tangent frame), take the one
    # whose predicted landing spot is clear of the bowl's return spot and inside the placement
    # area, with the pour spot in reach.
    e_h = _horizontal(e)
    t_h = jnp.array([-e_h[1], e_h[0], 0.0])
    lo = jnp.array([env.cfg.area_x[0], env.cfg.area_y[0]])
    hi = jnp.array([env.cfg.area_x[1], env.cfg.area_y[1]])
    carries = CARRIES[:, :1] * e_h[None, :2] + CARRIES[:, 1:] * t_h[None, :2]  # (C, 2)
    spots = bowl_p[None, :2] + carries
    land = spots - (rim_r + 0.04) * e_h[None, :2]
    clear = jnp.linalg.norm(land - bowl_p[None, :2], axis=-1) - (rim_r + 0.09)
    in_area = jnp.minimum(jnp.min(land - lo, -1), jnp.min(hi - land, -1))
    reach = 0.55 - jnp.linalg.norm(spots - shoulder[None, :2], axis=-1)
    score = jnp.minimum(jnp.minimum(clear, in_area + 0.03), reach) - 0.01 * jnp.arange(len(CARRIES))
    carry = jnp.r_[carries[jnp.argmax(score)], 0.0]

    def down(p, hint):
      return p, self._down_rot(p, hint, shoulder[:2], x.R1)

    # Each entry: (position, R_fn or fixed R, use_fixed_R)
    def wp_toy_above():
      return down(jnp.r_[toy_p[:2], grasp_z + cfg.above] + noise, toy_close)

    def keep_R(p, hint):
      # The approach's rotation first, so the hand does not turn while closing in on an object.
      R_fn = self._down_rot(p, hint, shoulder[:2], x.R1)
      return p, (lambda pitch: jnp.where(pitch == PITCHES[0], x.R1, R_fn(pitch)))

    def wp_toy_descend():
      return keep_R(jnp.r_[x.p1[:2], grasp_z], toy_close)

    def wp_hold():
      return x.p1, (lambda pitch: x.R1)

    def wp_toy_lift():
      return x.p1.at[2].set(cfg.carry_z), (lambda pitch: x.R1)

    def wp_bowl_above():
      return down(jnp.r_[bowl_p[:2] + noise[:2], jnp.maximum(bowl_p[2] + rim_z + 0.07, cfg.carry_z)],
                  x.R1[:, 1])

    def wp_bowl_lower():
      return x.p1.at[2].set(bowl_p[2] + rim_z + 0.045), (lambda pitch: x.R1)

    def wp_rim_above():
      return rim_grasp - cfg.above * wall_down + noise * jnp.array([1, 1, 0]), rim_rot

    def wp_rim_descend():
      # Along the wall, keeping the approach's rotation (the pads slide parallel to the wall).
      return rim_grasp, (lambda pitch: x.R1)

    def wp_bowl_lift():
      return x.p1.at[2].set(cfg.pour_z), (lambda pitch: x.R1)

    def wp_bowl_carry():
      return x.p1 + carry, (lambda pitch: x.R1)

    def wp_pour():
      axis = x.R1[:, 1]  # the closing axis: along the bowl's diameter through the grasp
      # Candidates (in the slots of the approach tilts): the preferred direction, the other one,
      # then both a little less far; the first one IK reaches wins.
      ang = cfg.pour_angle * x.pour_sign * jnp.array([1.0, 0.8, -1.0, -0.8])
      return x.p1, (lambda a: geometry.axis_angle_to_mat(axis, a) @ x.R1), ang

    def wp_unpour():
      return x.p1, (lambda pitch: x.anchor_R)

    def wp_bowl_return():
      return x.anchor_p.at[2].set(x.p1[2]), (lambda pitch: x.anchor_R)

    def wp_bowl_down():
      # A little below the grasp height, so the bowl seats flat on the table before the fingers open.
      return x.anchor_p.at[2].add(-0.004), (lambda pitch: x.anchor_R)

    def wp_retreat():
      # Back out along the approach: straight up, the flared wall would run into the outer pad.
      return x.p1 - cfg.above * x.R1[:, 0], (lambda pitch: x.R1)

    table = {
        "toy_above": wp_toy_above, "toy_descend": wp_toy_descend, "toy_close": wp_hold,
        "toy_lift": wp_toy_lift, "bowl_above": wp_bowl_above, "bowl_lower": wp_bowl_lower,
        "toy_release": wp_hold, "rim_above": wp_rim_above, "rim_descend": wp_rim_descend,
        "rim_close": wp_hold, "bowl_lift": wp_bowl_lift, "bowl_carry": wp_bowl_carry,
        "pour": wp_pour, "pour_hold": wp_hold, "unpour": wp_unpour, "bowl_return": wp_bowl_return,
        "bowl_down": wp_bowl_down, "bowl_settle": wp_hold, "rim_release": wp_hold,
        "retreat": wp_retreat,
    }
    # Under vmap every branch runs, so branches only build candidates; one IK solves the chosen.
    branches = []
    for name, _, _ in PHASES:
      def branch(_, fn=table[name]):
        p, R_fn, *args = fn()
        return p, jax.vmap(R_fn)(args[0] if args else PITCHES)
      branches.append(branch)
    p, Rs = jax.lax.switch(phase, branches, None)
    flip = ((phase == PHASE["toy_above"]) | (phase == PHASE["rim_above"])
            | (phase == PHASE["bowl_above"]))
    q, ok, R = self._solve(p, Rs, x.q_cmd, T_base, flip)
    # Unpouring retraces the pour in joint space: IK from the tipped wrist may land on another
    # branch, and a wrong branch swings the bowl high and sets it down tilted (it then flips).
    unpour = phase == PHASE["unpour"]
    q = jnp.where(unpour, x.anchor_q, q)
    # Holding the tipped bowl stays where the pour ended, in joint space (the shake rocks about it).
    hold = phase == PHASE["pour_hold"]
    q = jnp.where(hold, x.q_cmd, q)
    ok = ok | unpour | hold
    return p, R, q, ok

  # ---- public API --------------------------------------------------------------------------------
  def init(self, es: env_lib.EnvState, rng) -> ExpertState:
    T_base = self._T_base(es)
    q = self._q_right(es)
    out = viperx.fk(q, T_base)
    x = ExpertState(
        phase=jnp.int32(-1), t0=es.t, dur=jnp.int32(0), p0=out.tcp_pos, R0=out.tcp_rot,
        p1=out.tcp_pos, R1=out.tcp_rot, q_start=q, q_goal=q, q_cmd=q,
        g0=jnp.float32(env_lib.scene.HOME_FINGER), anchor_p=out.tcp_pos, anchor_R=out.tcp_rot,
        anchor_q=q, pour_sign=jnp.float32(1.0), pours=jnp.int32(0), rng=rng, cycles=jnp.int32(0), ik_fail=jnp.int32(0))
    return self._next_phase(x, es, jnp.int32(0))

  def _return_spot(self, x: ExpertState, es):
    """The grasp pose where the bowl is set down: where it was picked up, moved away from the
    dumped toy if that landed close (a bowl set down on the toy sits tilted and the next pick
    knocks it over). The toy's landing scatters a few cm, so this reads where it actually lies."""
    env = self.env
    d = es.data
    toy_xy = d.xpos[env.toy_body][:2]
    # Bowl center at the return spot: the anchor plus the bowl's offset from the hand (rigid grip).
    center = x.anchor_p[:2] + d.xpos[env.bowl_body][:2] - x.p1[:2]
    rim = env.rim_radius[es.bowl]
    need = rim + self.toy_half[es.toy] + 0.03
    off = center - toy_xy
    dist = jnp.linalg.norm(off)
    on_table = d.xpos[env.toy_body][2] < env.toy_rest_z[es.toy] + 0.02
    push = jnp.where(on_table, jnp.maximum(need - dist, 0.0), 0.0) * off / jnp.maximum(dist, 1e-6)
    lo = jnp.array([env.cfg.area_x[0], env.cfg.area_y[0]]) + rim
    hi = jnp.array([env.cfg.area_x[1], env.cfg.area_y[1]]) + jnp.array([-rim, -rim])
    new_center = jnp.clip(center + push, lo, hi)
    return x.anchor_p.at[:2].add(new_center - center)

  def _next_phase(self, x: ExpertState, es, phase) -> ExpertState:
    cfg = self.cfg
    x = x.replace(anchor_p=jnp.where(phase == PHASE["bowl_return"], self._return_spot(x, es),
                                     x.anchor_p))
    rng, k_wp, k_t = jax.random.split(x.rng, 3)
    p1, R1, q_goal, ok = self._waypoint(x, es, phase, k_wp)
    scale = jax.random.uniform(k_t, (), minval=1 - cfg.timing_jitter, maxval=1 + cfg.timing_jitter)
    dur = jnp.maximum(1, jnp.round(DURATIONS[phase] * scale / cfg.speed / self.dt)).astype(jnp.int32)
    is_rim = phase == PHASE["rim_descend"]
    is_pour = phase == PHASE["pour"]
    g_now = jnp.where(x.phase >= 0, GRIPS[jnp.maximum(x.phase, 0)], x.g0)
    return x.replace(
        phase=phase, t0=es.t, dur=dur, p0=x.p1, R0=x.R1, p1=p1, R1=R1, q_start=x.q_cmd,
        q_goal=q_goal, g0=g_now,
        anchor_p=jnp.where(is_rim, p1, x.anchor_p), anchor_R=jnp.where(is_rim, R1, x.anchor_R),
        pour_sign=jnp.where(is_rim, 1.0, x.pour_sign),
        pours=jnp.where(is_rim, 0, x.pours + is_pour.astype(jnp.int32)),
        anchor_q=jnp.where(is_pour, x.q_cmd, x.anchor_q),
        rng=rng, ik_fail=x.ik_fail + (~ok).astype(jnp.int32))

  def _advance(self, args):
    """(expert state, env state, next phase) at step es.t -> the state at that phase's start."""
    x, es, nxt = args
    return self._next_phase(x.replace(t0=es.t + 1), es.replace(t=es.t + 1), nxt)

  def act(self, x: ExpertState, es: env_lib.EnvState):
    """One control step: returns (new expert state, (14,) action)."""
    cfg = self.cfg
    env = self.env
    s = (es.t - x.t0 + 1).astype(jnp.float32) / x.dur.astype(jnp.float32)
    a = _min_jerk(s)
    p = x.p0 + a * (x.p1 - x.p0)
    R = _slerp_R(x.R0, x.R1, a)
    T_base = self._T_base(es)
    res = ik_lib.ik(p, R, x.q_cmd, T_base, iters=cfg.track_iters, wrap=False)
    q_blend = x.q_start + a * (x.q_goal - x.q_start)
    # Tipping the bowl and back moves in joint space: the wrist turns far, and a Cartesian path
    # through it is where step-wise IK jumps between branches.
    hold = x.phase == PHASE["pour_hold"]
    joint_space = (x.phase == PHASE["pour"]) | (x.phase == PHASE["unpour"]) | hold
    tau = (es.t - x.t0 + 1).astype(jnp.float32) * self.dt
    rock = 0.5 * (1 - jnp.cos(2 * jnp.pi * cfg.shake_hz * tau))
    q_blend = q_blend - jnp.where(hold, cfg.shake * rock, 0.0) * (x.q_start - x.anchor_q)
    q = jnp.where(res.ok & ~joint_space, res.q, q_blend)
    # Like a teleoperator's joint-speed limit: no command jumps, whatever the IK returned.
    step = cfg.max_joint_speed * self.dt
    q = x.q_cmd + jnp.clip(q - x.q_cmd, -step, step)
    g = x.g0 + a * (GRIPS[x.phase] - x.g0)
    action = env.home_q14.at[7:13].set(q).at[13].set(g)
    x = x.replace(q_cmd=q)
    done = es.t + 1 - x.t0 >= x.dur
    nxt = x.phase + 1
    # A toy that did not come up with the gripper is approached again.
    toy_z = es.data.xpos[env.toy_body][2]
    missed = (x.phase == PHASE["toy_lift"]) & (toy_z < env.toy_rest_z[es.toy] + 0.03)
    nxt = jnp.where(missed, PHASE["toy_above"], nxt)
    # A toy still in the bowl after the pour: tip the bowl again, the other way.
    d = es.data
    still_in = bowl_task.toy_in_bowl(d.xpos[env.toy_body], d.xpos[env.bowl_body],
                                     d.xmat[env.bowl_body], env.rim_radius[es.bowl],
                                     env.rim_z[es.bowl])
    again = (x.phase == PHASE["unpour"]) & still_in & (x.pours < cfg.max_pours)
    nxt = jnp.where(again, PHASE["pour"], nxt)
    x = x.replace(pour_sign=jnp.where(done & again, -x.pour_sign, x.pour_sign))
    wrapped = nxt >= len(PHASES)
    nxt = jnp.where(wrapped, 0, nxt)
    x = x.replace(cycles=x.cycles + (done & wrapped).astype(jnp.int32))
    # The next phase's waypoint and IK run only on the steps where some environment's phase ends.
    x = batch_switch.when(done, self._advance, (x, es, nxt), x)
    return x, action


def episode(env, expert, rng, steps: int, layout=None):
  """One seeded episode of `steps` control steps driven by a robot expert (jit/vmap over `rng`),
  for any task world whose `reset(rng, layout)` and expert's `init`/`act` follow BowlEnv's and
  BowlExpert's. Returns the final (env state, expert state)."""
  k_env, k_expert = jax.random.split(rng)
  s = env.reset(k_env, layout)
  return rollout(env, expert, (s, expert.init(s, k_expert)), steps)


def rollout(env, expert, carry, steps: int):
  """`steps` control steps of an expert from carry = (env state, expert state), as one scan
  (jit/vmap over the carry); an `act` may return more than (expert state, action), the rest is
  dropped. Returns the final (env state, expert state)."""
  def body(c, _):
    s, x = c
    x, a = expert.act(x, s)[:2]
    return (env.step(s, a), x), None

  return jax.lax.scan(body, carry, None, length=steps)[0]
