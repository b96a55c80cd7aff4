"""The scripted bimanual teleoperator for Laundry, as a pure, batched policy.

Three stages, each the same six phases: above the knob(s), descend, close, fold, release, retreat.
Stage 1 folds the right sleeve with the right arm, stage 2 the left sleeve with the left arm,
stage 3 the lower body half with both arms at once (each pinches its hem corner). While one arm
folds a sleeve the other goes home.

Grasp and fold. Each arm pinches its flap's knob (sim/garment.py) with the fingers closing along
the flap's fold line and the approach leaning toward that line (the hand comes in from beyond the
flap's edge), upright, or, where neither reaches (shirts near the robot), leaning away from it.
The fold carries the knob along its arc about the hinge while the hand keeps its orientation or
turns about the fold line: the pinched knob turns freely between the pads (pin-like contact)
while the flap turns under it. The lean, the turn, the closing direction and
the wrist branch are chosen, when the stage starts, as the first candidate whose IK reaches the
grasp and four points along the arc. The arc stops where the knob comes back down to the table
beyond the fold line, the fingers open, and the hand backs out along its approach. Everything runs
through contact physics: the flap follows only because the pads hold its knob.

Between waypoints the TCP follows a minimum-jerk path (a straight line, or the fold's arc); each
control step solves IK warm-started from the previous command and falls back to a joint-space
blend toward the waypoint's own IK solution when a step's IK misses; joint rates are limited like
a teleoperator's. The move to above a grasp rises at its middle (its joint-space fallback runs
through the raised midpoint's IK on the goal's wrist branch), and the descent starts only once
the arms are above their grasps (or a second late). A stage that did not score by the end of its
retreat is tried again (up to `retries` times). Demos differ through timing jitter (each phase's
duration scaled by U(1 - j, 1 + j)), approach noise on the grasp points, and the per-episode
scene.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from egomimic_jax import geometry
from egomimic_jax.robots import ik as ik_lib
from egomimic_jax.robots import viperx
from egomimic_jax.sim import batch_switch, garment, laundry_env, robot_expert, scene

OPEN, CLOSED, RELEASE = 0.057, 0.021, 0.042
SUBPHASES = (("above", 1.2, OPEN), ("descend", 0.6, OPEN), ("close", 0.4, CLOSED),
             ("fold", 2.8, CLOSED), ("release", 0.3, RELEASE), ("retreat", 0.6, RELEASE))
SUB = {n: i for i, (n, _, _) in enumerate(SUBPHASES)}
NUM_SUB = len(SUBPHASES)
NUM_STAGES = 3
DONE = NUM_STAGES * NUM_SUB  # the phase after the last stage: hold still
DURATIONS = jnp.array([d for _, d, _ in SUBPHASES])
GRIPS = jnp.array([g for _, _, g in SUBPHASES])
# Per stage: which arms work (scene.ARMS order: left, right) and each arm's flap (garment.FLAPS
# index; -1 idle).
STAGE_ARMS = np.array([[False, True], [True, False], [True, True]])
STAGE_FLAP = np.array([[-1, 0], [1, -1], [3, 2]])
# Approach lean about the fold line, rad from vertical (+ toward the fold line), in preference
# order. Sleeves at the area's edges and yaws need the steep ones.
TILTS = (0.3, 0.6, 0.0, 0.9, 1.2)
# Turns of the hand about the fold line over the fold, rad (the pinched knob turns freely about
# that line, so the hand may turn with the flap where a fixed orientation leaves the arm's reach).
DTILTS = (0.0, 0.5)
# (lean, turn) pairs in preference order: TILTS x DTILTS, then the wider turn, then a lean away
# from the fold line (the hand over the body). The last two are what a shirt near the robot needs:
# there a right cuff at (0.42, -0.28) m is out of reach at every lean toward the fold line, and
# the upright approach misses the arc's top by about a centimeter unless the hand turns by 1 rad.
LEANS = np.array([(t, d) for t in TILTS for d in DTILTS] + [(t, 1.0) for t in TILTS]
                 + [(-0.3, d) for d in (0.0, 0.5, 1.0)], np.float32)
# Fractions of the fold's arc checked by the plan (the tracking IK misses most often mid-arc).
ARC_CHECKS = (0.25, 0.5, 0.75, 1.0)


@dataclasses.dataclass(frozen=True)
class LaundryExpertConfig:
  timing_jitter: float = 0.2
  pos_noise: float = 0.004  # m, per-grasp approach noise (horizontal)
  above: float = 0.06  # m back along the approach for the approach waypoint
  pad_clearance: float = 0.0015  # m, lowest point of the pads above the table at the grasp
  land_margin: float = 0.03  # rad short of where the knob would touch the table again
  retries: int = 2  # extra attempts per stage
  track_iters: int = 12
  track_tol: float = 0.006  # m: a tracking IK this close is used even when it misses ik's tolerance
  goal_iters: int = 20
  speed: float = 1.0  # >1 is faster
  max_joint_speed: float = 3.0  # rad/s
  # "above" ends once the commanded TCP is this close to its waypoint (m, rad), or `max_wait` s
  # after its planned end: an arm still swinging in (a wrist branch change under the joint-speed
  # limit) would otherwise descend sideways and push the knob out from between the pads.
  reach_tol: float = 0.005
  reach_rot_tol: float = 0.1
  max_wait: float = 1.0
  # The move to "above" rises this far (m) at its middle, in its Cartesian path and in its
  # joint-space fallback (through the IK of the raised midpoint on the goal's wrist branch): a
  # change of wrist branch under the joint-speed limit otherwise swings the hand low across the
  # shirt and shifts it.
  transfer_lift: float = 0.10


@struct.dataclass
class LaundryExpertState:
  phase: jax.Array  # () int32: stage * NUM_SUB + subphase, DONE at the end
  t0: jax.Array  # () int32 control step the phase began
  dur: jax.Array  # () int32 steps
  p0: jax.Array  # (2, 3) TCP at the phase start per arm (world)
  p1: jax.Array  # (2, 3) waypoint
  R: jax.Array  # (2, 3, 3) grasp rotation (kept from the approach to the retreat)
  R0: jax.Array  # (2, 3, 3) rotation at the phase start
  q_start: jax.Array  # (2, 6) commanded joints at the phase start
  q_goal: jax.Array  # (2, 6) IK of the waypoint
  q_via: jax.Array  # (2, 6) the joint-space fallback's midpoint (the raised one for "above")
  q_cmd: jax.Array  # (2, 6) last command
  g0: jax.Array  # (2,) gripper at the phase start
  arc_c: jax.Array  # (2, 3) a point on the fold's hinge line (world)
  arc_axis: jax.Array  # (2, 3) the hinge axis (world)
  arc_end: jax.Array  # (2,) rad the fold turns
  arc_turn: jax.Array  # (2,) rad the hand turns about the fold line over the fold
  arc_k: jax.Array  # (2, 3) the knob's offset from the hinge line (perpendicular to it), grasp time
  tries: jax.Array  # (3,) int32 attempts per stage
  rng: jax.Array
  ik_fail: jax.Array  # () int32 waypoints whose IK missed


def _arc_point(c, axis, r0, ang):
  """c + Rot(axis, ang) r0: (3,) points on a circle about the line through c along axis."""
  return c + geometry.axis_angle_to_mat(axis, ang) @ r0


class LaundryExpert:
  def __init__(self, env: laundry_env.LaundryEnv, cfg: LaundryExpertConfig = LaundryExpertConfig()):
    self.env = env
    self.cfg = cfg
    self.dt = 1.0 / env.cfg.control_hz
    self.local_axis = jnp.asarray([env.shirt.hinge(f)[1] for f in garment.FLAPS], jnp.float32)
    self.home = jnp.stack([env.home_q14[:6], env.home_q14[7:13]])

  # ---- helpers ---------------------------------------------------------------------------------
  def _T_base(self, es):
    d = es.data
    return jnp.stack([geometry.make_T(d.xmat[self.env.base_body[a]], d.xpos[self.env.base_body[a]])
                      for a in scene.ARMS])

  def _q(self, es):
    return jnp.stack([es.data.qpos[self.env.arm_qadr[a]] for a in scene.ARMS])

  def _hinge(self, es, flap):
    """World (point on the hinge line, unit axis) of flap index `flap` (traced int)."""
    d = es.data
    body = jnp.asarray(self.env.panel_body[1:])[flap]
    return d.xpos[body], d.xmat[body] @ self.local_axis[flap]

  def _grasp_plan(self, es, flap, q_cmd, T_base, rng):
    """For one arm and one flap: the grasp TCP pose, the fold's arc and IK along it.

    Candidates: LEANS x both closing directions x two wrist branches (the current joints turned
    so the fingers' order matches, and that seed's other wrist solution). The first candidate in
    that order whose grasp and the arc's points at ARC_CHECKS all solve
    (within the tracking tolerance) wins, else the one with the smallest summed error.
    Returns dict(p_grasp (3,), R (3, 3) at the grasp, q_grasp (6,), q_end (6,), c (3,) and axis
    (3,) of the hinge, r0 (3,) the knob's offset from the hinge line, end () the arc's angle,
    dtilt () the hand's turn over the fold, ok (), err ()), world frame.
    """
    cfg = self.cfg
    knob = es.data.geom_xpos[jnp.asarray(self.env.knob_geom)[flap]]
    c, axis = self._hinge(es, flap)
    # Lean: the approach leans toward the fold line (hand coming in from beyond the flap's edge),
    # the way the arm reaches both ends of the arc with one wrist branch.
    r_h = (c - knob).at[2].set(0.0)
    r_h = r_h - jnp.dot(r_h, axis) * axis
    away = r_h / jnp.maximum(jnp.linalg.norm(r_h), 1e-6)
    down = jnp.array([0.0, 0.0, -1.0])
    noise = jax.random.uniform(rng, (3,), minval=-cfg.pos_noise, maxval=cfg.pos_noise).at[2].set(0)

    def candidate(tilt, dtilt, sign, wrist_flip):
      approach = jnp.cos(tilt) * down + jnp.sin(tilt) * away
      R = ik_lib.approach_rot(approach, sign * axis)
      # The TCP sits between the pads 1 cm above their tips; keep the pads' lowest corner (tip +-
      # 12 mm across) clear of the table, with the knob between the pads' lower halves.
      lift = cfg.pad_clearance + 0.010 * jnp.cos(tilt) + 0.012 * jnp.abs(jnp.sin(tilt))
      p = knob + noise
      p = p.at[2].set(lift)
      r0 = knob - c
      r0 = r0 - jnp.dot(r0, axis) * axis
      # Stop where the knob would be back at its resting height (it lands through the body panel
      # onto the table), a little short of it.
      h = knob[2] - c[2]
      end = jnp.pi - 2 * jnp.arctan2(h, jnp.linalg.norm(r0.at[2].set(0.0))) - cfg.land_margin
      off = p - knob
      along = knob - c - r0
      it = cfg.goal_iters
      q5 = jnp.where(jnp.dot(sign * axis, _closing_axis(q_cmd, T_base)) < 0,
                     q_cmd[5] - jnp.sign(q_cmd[5]) * jnp.pi, q_cmd[5])
      seed = q_cmd.at[5].set(q5)
      seed = jnp.where(wrist_flip, ik_lib.wrist_flip(seed), seed)
      r_g = ik_lib.ik(p, R, seed, T_base, iters=it, wrap=False)
      # Along the arc, each point seeded with the one before (as the tracking IK will be); a point
      # within the tracking tolerance counts as reached, as it will when tracking.
      def arc_step(q, frac):
        R_f = geometry.axis_angle_to_mat(axis, frac * dtilt) @ R
        r = ik_lib.ik(_arc_point(c, axis, r0, frac * end) + off + along, R_f, q, T_base,
                      iters=it, wrap=False)
        return r.q, (r.ok | ((r.pos_err < cfg.track_tol) & (r.rot_err < 10 * cfg.track_tol)),
                     r.pos_err + 0.1 * r.rot_err)
      q_end, (oks, errs) = jax.lax.scan(arc_step, r_g.q, jnp.array(ARC_CHECKS))
      return dict(p_grasp=p, R=R, q_grasp=r_g.q, q_end=q_end, c=c, axis=axis, r0=r0, end=end,
                  dtilt=dtilt,
                  ok=r_g.ok & jnp.all(oks), err=r_g.pos_err + 0.1 * r_g.rot_err + jnp.sum(errs))

    which, sign, flip = (v.reshape(-1) for v in jnp.meshgrid(
        jnp.arange(len(LEANS)), jnp.array([1.0, -1.0]), jnp.array([False, True]), indexing="ij"))
    lean = jnp.asarray(LEANS)[which]
    cands = jax.vmap(candidate)(lean[:, 0], lean[:, 1], sign, flip)
    # Preference: the LEANS order first, then the closing sign and wrist branch.
    order = jnp.arange(which.shape[0])
    score = jnp.where(cands["ok"], order, 1000 + cands["err"] * 1e3)
    i = jnp.argmin(score)
    return jax.tree.map(lambda v: v[i], cands)

  # ---- phases ----------------------------------------------------------------------------------
  def _next_phase(self, x: LaundryExpertState, es, phase) -> LaundryExpertState:
    """State at the start of `phase` (traced int32) from the simulator state."""
    cfg = self.cfg
    rng, k_plan, k_t = jax.random.split(x.rng, 3)
    stage = jnp.minimum(phase // NUM_SUB, NUM_STAGES - 1)
    sub = jnp.where(phase >= DONE, NUM_SUB - 1, phase % NUM_SUB)
    active = jnp.asarray(STAGE_ARMS)[stage] & (phase < DONE)
    flaps = jnp.asarray(STAGE_FLAP)[stage]
    T_base = self._T_base(es)
    is_above = sub == SUB["above"]
    # The grasp plan (most of the expert's cost) is only needed when a stage starts.
    plans = batch_switch.when(
        is_above, lambda a: jax.vmap(self._grasp_plan, in_axes=(None, 0, 0, 0, 0))(*a),
        (es, jnp.maximum(flaps, 0), x.q_cmd, T_base, jax.random.split(k_plan, 2)))
    tcp = viperx.fk(x.q_cmd, T_base)

    is_fold = sub == SUB["fold"]
    # The grasp plan is made at "above" and kept until the retreat.
    R = jnp.where(is_above, plans["R"], x.R)
    arc_c = jnp.where(is_above, plans["c"], x.arc_c)
    arc_axis = jnp.where(is_above, plans["axis"], x.arc_axis)
    arc_end = jnp.where(is_above, plans["end"], x.arc_end)
    arc_k = jnp.where(is_above, plans["r0"], x.arc_k)
    arc_turn = jnp.where(is_above, plans["dtilt"], x.arc_turn)
    R_end = jax.vmap(lambda ax, t, R_: geometry.axis_angle_to_mat(ax, t) @ R_)(
        arc_axis, arc_turn, R)
    R = jnp.where(is_fold, R_end, R)
    approach = R[:, :, 0]
    # The fold carries the TCP by the knob's displacement along its arc.
    arc = jax.vmap(lambda c, a, r0, e, p: p + _arc_point(c, a, r0, e) - (c + r0))
    p1 = jnp.select(
        [is_above, sub == SUB["descend"], is_fold, sub == SUB["retreat"]],
        [plans["p_grasp"] - cfg.above * plans["R"][:, :, 0], x.p1 + cfg.above * approach,
         arc(arc_c, arc_axis, arc_k, arc_end, x.p1), x.p1 - cfg.above * approach],
        x.p1)
    # Joint goals (the fallback when a step's IK misses): IK of the waypoint, seeded with the
    # plan's grasp solution at "above" (its wrist branch) and through the arc's middle for the fold.
    ik = jax.vmap(lambda p, R_, q, T: ik_lib.ik(p, R_, q, T, iters=cfg.goal_iters, wrap=False))
    p_mid = arc(arc_c, arc_axis, arc_k, arc_end / 2, x.p1)
    seed = jnp.where(is_above, plans["q_grasp"],
                     jnp.where(is_fold, ik(p_mid, R, x.q_cmd, T_base).q, x.q_cmd))
    goal = ik(p1, R, seed, T_base)
    # Idle arms go home at a stage's start and stay.
    q_goal = jnp.where(active[:, None], goal.q, jnp.where(is_above, self.home, x.q_cmd))
    # The transfer to "above" passes through the raised midpoint on the goal's wrist branch.
    p_via = (tcp.tcp_pos + p1) / 2 + jnp.array([0.0, 0.0, cfg.transfer_lift])
    via = ik(p_via, R, q_goal, T_base)
    lift = is_above & active
    q_via = jnp.where(lift[:, None], via.q, (x.q_cmd + q_goal) / 2)
    ok = goal.ok & jnp.where(is_above, plans["ok"], True)
    p1 = jnp.where(active[:, None], p1, tcp.tcp_pos)
    R = jnp.where(active[:, None, None], R, tcp.tcp_rot)
    scale = jax.random.uniform(k_t, (), minval=1 - cfg.timing_jitter, maxval=1 + cfg.timing_jitter)
    dur = jnp.maximum(1, jnp.round(DURATIONS[sub] * scale / cfg.speed / self.dt)).astype(jnp.int32)
    dur = jnp.where(phase >= DONE, jnp.int32(1 << 30), dur)
    g_prev = jnp.where(x.phase >= 0, GRIPS[jnp.maximum(x.phase, 0) % NUM_SUB], x.g0)
    g0 = jnp.where(active, g_prev, x.g0)
    tries = x.tries.at[stage].add((is_above & (phase < DONE)).astype(jnp.int32))
    n_fail = jnp.sum(active & ~ok).astype(jnp.int32)
    return x.replace(phase=phase, t0=es.t, dur=dur, p0=tcp.tcp_pos, p1=p1, R0=tcp.tcp_rot, R=R,
                     q_start=x.q_cmd, q_goal=q_goal, q_via=q_via, g0=g0, arc_c=arc_c,
                     arc_axis=arc_axis, arc_end=arc_end, arc_k=arc_k, arc_turn=arc_turn,
                     tries=tries, rng=rng, ik_fail=x.ik_fail + n_fail)

  _advance = robot_expert.BowlExpert._advance  # (x, es, next phase) -> state at its start

  # ---- public API --------------------------------------------------------------------------------
  def init(self, es, rng) -> LaundryExpertState:
    T_base = self._T_base(es)
    q = self._q(es)
    out = viperx.fk(q, T_base)
    z3 = jnp.zeros((2, 3))
    x = LaundryExpertState(
        phase=jnp.int32(-1), t0=es.t, dur=jnp.int32(0), p0=out.tcp_pos, p1=out.tcp_pos,
        R=out.tcp_rot, R0=out.tcp_rot, q_start=q, q_goal=q, q_via=q, q_cmd=q,
        g0=jnp.full((2,), scene.HOME_FINGER, jnp.float32), arc_c=z3, arc_axis=z3,
        arc_end=jnp.zeros((2,)), arc_k=z3, arc_turn=jnp.zeros((2,)),
        tries=jnp.zeros((NUM_STAGES,), jnp.int32), rng=rng, ik_fail=jnp.int32(0))
    return self._next_phase(x, es, jnp.int32(0))

  def act(self, x: LaundryExpertState, es):
    """One control step: returns (new expert state, (14,) action)."""
    cfg = self.cfg
    stage = jnp.minimum(x.phase // NUM_SUB, NUM_STAGES - 1)
    sub = jnp.where(x.phase >= DONE, NUM_SUB - 1, x.phase % NUM_SUB)
    active = jnp.asarray(STAGE_ARMS)[stage] & (x.phase < DONE)
    s = (es.t - x.t0 + 1).astype(jnp.float32) / x.dur.astype(jnp.float32)
    a = robot_expert._min_jerk(s)
    T_base = self._T_base(es)
    is_fold = sub == SUB["fold"]
    bump = jnp.where(sub == SUB["above"], 4 * a * (1 - a) * cfg.transfer_lift, 0.0)
    p_line = x.p0 + a * (x.p1 - x.p0) + jnp.array([0.0, 0.0, 1.0]) * bump
    p_arc = jax.vmap(lambda c, ax, r0, e, p0: p0 + _arc_point(c, ax, r0, a * e) - (c + r0))(
        x.arc_c, x.arc_axis, x.arc_k, x.arc_end, x.p0)
    p = jnp.where(is_fold, p_arc, p_line)
    R = jax.vmap(robot_expert._slerp_R, in_axes=(0, 0, None))(x.R0, x.R, a)
    R_arc = jax.vmap(lambda ax, t, R0: geometry.axis_angle_to_mat(ax, a * t) @ R0)(
        x.arc_axis, x.arc_turn, x.R0)
    R = jnp.where(is_fold, R_arc, R)
    res = ik_lib.ik(p, R, x.q_cmd, T_base, iters=cfg.track_iters, wrap=False)
    # Joint-space fallback: the quadratic Bezier from q_start to q_goal through q_via at a = 1/2
    # (a straight blend when q_via is the middle).
    ctrl = 2 * x.q_via - (x.q_start + x.q_goal) / 2
    q_blend = (1 - a) ** 2 * x.q_start + 2 * a * (1 - a) * ctrl + a ** 2 * x.q_goal
    # A step whose IK is close (a few mm) still beats the joint-space blend, which leaves the
    # fold's arc and drags the shirt.
    near = (res.pos_err < cfg.track_tol) & (res.rot_err < 10 * cfg.track_tol)
    q = jnp.where(((res.ok | near) & active)[:, None], res.q, q_blend)
    step = cfg.max_joint_speed * self.dt
    q = x.q_cmd + jnp.clip(q - x.q_cmd, -step, step)
    g = jnp.where(active, x.g0 + a * (GRIPS[sub] - x.g0), x.g0)
    action = jnp.concatenate([q[0], g[:1], q[1], g[1:]])
    x = x.replace(q_cmd=q)
    done = es.t + 1 - x.t0 >= x.dur
    # The approach waits for the arms to be above their grasps (see LaundryExpertConfig).
    tcp = viperx.fk(q, T_base)
    pos_err = jnp.linalg.norm(tcp.tcp_pos - x.p1, axis=-1)
    cos = (jnp.einsum("aij,aij->a", tcp.tcp_rot, x.R) - 1) / 2  # trace(R_tcp^T R) = 1 + 2 cos
    rot_err = jnp.arccos(jnp.clip(cos, -1.0, 1.0))
    there = ~active | ((pos_err < cfg.reach_tol) & (rot_err < cfg.reach_rot_tol))
    late = es.t + 1 - x.t0 >= x.dur + int(round(cfg.max_wait / self.dt))
    done = done & ((sub != SUB["above"]) | jnp.all(there) | late)
    nxt = x.phase + 1
    # A stage that has not scored by the end of its retreat starts over.
    failed = (sub == SUB["retreat"]) & (es.task.points <= stage) & (x.tries[stage] <= cfg.retries)
    nxt = jnp.where(failed & (x.phase < DONE), stage * NUM_SUB, jnp.minimum(nxt, DONE))
    # The next phase's plan and IK run only on the steps where some environment's phase ends.
    x = batch_switch.when(done, self._advance, (x, es, nxt), x)
    return x, action


def _closing_axis(q, T_base):
  """(3,) world closing axis of the TCP at joints q (6,)."""
  return viperx.fk(q, T_base).tcp_rot[:, 1]


episode = robot_expert.episode  # (env, expert, rng, steps, layout=None) -> (env, expert) states
