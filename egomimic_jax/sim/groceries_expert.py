"""The scripted bimanual teleoperator for Groceries, as a pure, batched policy.

Two task-space waypoint planners run side by side, one per arm, like the bowl expert's
(sim/robot_expert.py): each phase has a TCP pose and a gripper target computed from the simulator
state when the phase begins; between waypoints the TCP follows a minimum-jerk path (slerp for the
rotation), each control step solves IK warm-started from the previous command (falling back to a
joint-space blend toward the waypoint's own IK solution when a step misses), and joint commands are
rate limited like a teleoperator's. Everything happens through contact physics: the fingers pinch
the handle's bar and the packs; nothing is welded or teleported.

Left arm: above the handle, down onto its bar, close, then swing the flap open by moving the TCP
along the circle about the flap's hinge (the gripper keeps its orientation; the round bar turns
inside the pinch), and hold it open for the rest of the episode. A flap that slipped out of the
hand (lift below `regrasp_angle` after the swing) is grasped again.

Right arm, for each pack not yet in the bag (lowest index first): above the pack, down, close
across the pack's short side, lift (a pack that did not come up is approached again), carry it,
turned long side along the hinge (so it clears the open flap above the opening), to a waiting spot
beside the bag's right wall, outside the arc the flap and the left hand sweep while the bag opens
(held above the opening, the pack was knocked out of the hand by the rising flap), wait there
until the flap is open, move over the opening, lower to just above the walls, release, back up.
With the flap already open, the carry goes straight over the opening.
When every pack is in (or lies over the opening, propped up: the arm does not reach into the bag
for it), the arm rests where it is.

Demos differ through timing jitter (each phase's duration scaled by U(1 - j, 1 + j)), approach
noise on waypoints (the drop spot, the grasps) and the per-episode scene.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from egomimic_jax import geometry
from egomimic_jax.robots import ik as ik_lib
from egomimic_jax.robots import viperx
from egomimic_jax.sim import grocery_objects as go
from egomimic_jax.sim import groceries_env as genv
from egomimic_jax.sim import batch_switch, groceries_task, robot_expert, scene
from egomimic_jax.sim.robot_expert import CLOSED, OPEN, _horizontal, _min_jerk, _slerp_R

HOLD_S = 1e3  # duration of a phase that lasts until the episode ends, s

# (name, base duration s, gripper target)
LEFT_PHASES = (
    ("handle_above", 1.2, OPEN),
    ("handle_descend", 0.6, OPEN),
    ("handle_close", 0.45, CLOSED),
    ("flap_open", 1.6, CLOSED),
    ("flap_hold", HOLD_S, CLOSED),
)
RIGHT_PHASES = (
    ("pack_above", 1.0, OPEN),
    ("pack_descend", 0.5, OPEN),
    ("pack_close", 0.4, CLOSED),
    ("pack_lift", 0.5, CLOSED),
    ("bag_wait", 1.0, CLOSED),
    ("bag_above", 0.6, CLOSED),
    ("bag_lower", 0.4, CLOSED),
    ("pack_release", 0.3, OPEN),
    ("bag_retreat", 0.4, OPEN),
    ("rest", HOLD_S, OPEN),
)
LEFT = {n: i for i, (n, _, _) in enumerate(LEFT_PHASES)}
RIGHT = {n: i for i, (n, _, _) in enumerate(RIGHT_PHASES)}
# Approach tilt candidates, rad from vertical (negative: leaning back toward the shoulder).
PITCHES = jnp.array([0.25, 0.45, -0.2])
X_AXIS = jnp.array([1.0, 0.0, 0.0])
Y_AXIS = jnp.array([0.0, 1.0, 0.0])


def _handle_rotations():
  """(3, 3, 3) left-arm grasp rotations for the handle's bar (which runs along world x): approach
  tilted forward and toward the hinge side by (pitch, world azimuth), fingers closing across the
  bar, the closing axis reversed from approach_rot's (the wrist turned by pi from home). A scan of
  IK from the home pose over the ten bag positions and the whole swing (0 to 1.3 rad, the gripper
  keeping its orientation) found these reachable everywhere; a steeper approach (pitch <= 0.6 rad)
  loses the swing's upper half, the arm's wrist then being above its shoulder."""
  Rs = []
  for pitch, az in ((0.9, 0.7), (1.1, 0.35), (1.1, 0.7)):
    ap = ik_lib.tilted_down(jnp.float32(pitch), jnp.float32(az))
    R = ik_lib.approach_rot(ap, jnp.cross(ap, X_AXIS))
    Rs.append(R @ jnp.diag(jnp.array([1.0, -1.0, -1.0])))
  return jnp.stack(Rs)


HANDLE_RS = _handle_rotations()


@dataclasses.dataclass(frozen=True)
class GroceriesExpertConfig:
  timing_jitter: float = 0.2
  pos_noise: float = 0.004  # m, per-waypoint approach noise
  drop_noise: float = 0.01  # m, extra noise of the drop spot over the bag (x, y)
  above: float = 0.07  # m above a grasp for approach waypoints
  carry_z: float = 0.20  # TCP height carrying a pack
  drop_z: float = 0.035  # TCP above the walls' top when releasing
  drop_dy: float = -0.012  # drop spot from the bag's center along y (away from the open flap)
  wait_dy: float = -0.14  # waiting spot from the bag's center along y: past the right wall, where
  # the flap's free edge and the handle start (they swing toward +y)
  pack_grasp_dz: float = 0.007  # TCP above the pack's center when closing
  handle_depth: float = 0.008  # m the TCP goes past the bar's axis along the approach (the bar
  # then sits 18 mm from the fingertips, not at their edge)
  flap_goal: float = 1.3  # rad the left arm swings the flap to
  gate_angle: float = 1.0  # rad: the right arm lowers a pack only once the flap is this open
  regrasp_angle: float = 0.6  # rad: after the swing, less than this means the handle slipped
  track_iters: int = 8
  goal_iters: int = 20
  speed: float = 1.0  # >1 is faster
  max_joint_speed: float = 4.0  # rad/s


@struct.dataclass
class Track:
  """One arm's waypoint follower."""
  phase: jax.Array  # () int32
  t0: jax.Array  # () int32 control step the phase began
  dur: jax.Array  # () int32 steps
  p0: jax.Array  # (3,) TCP at the phase start (world)
  R0: jax.Array  # (3, 3)
  p1: jax.Array  # (3,) waypoint
  R1: jax.Array
  q_start: jax.Array  # (6,) commanded joints at the phase start
  q_goal: jax.Array  # (6,) IK of the waypoint
  q_cmd: jax.Array  # (6,) last command
  g0: jax.Array  # () gripper at the phase start


@struct.dataclass
class GroceriesExpertState:
  left: Track
  right: Track
  pack: jax.Array  # () int32 the pack the right arm is after
  flap0: jax.Array  # () flap angle when the swing began
  rng: jax.Array
  ik_fail: jax.Array  # (2,) int32 waypoints whose IK missed, per arm
  regrasps: jax.Array  # () int32
  repicks: jax.Array  # () int32


class GroceriesExpert:
  def __init__(self, env: genv.GroceriesEnv, cfg: GroceriesExpertConfig = GroceriesExpertConfig()):
    self.env = env
    self.cfg = cfg
    self.dt = 1.0 / env.cfg.control_hz
    self.phases = {"left": LEFT_PHASES, "right": RIGHT_PHASES}
    self.durations = {a: jnp.array([d for _, d, _ in p]) for a, p in self.phases.items()}
    self.grips = {a: jnp.array([g for _, _, g in p]) for a, p in self.phases.items()}

  # ---- helpers ---------------------------------------------------------------------------------
  def _T_base(self, es, arm):
    d = es.data
    return geometry.make_T(d.xmat[self.env.base_body[arm]], d.xpos[self.env.base_body[arm]])

  def _hinge(self, es):
    return es.data.xpos[self.env.bag_body] + jnp.asarray(go.BAG.hinge)

  def _solve(self, p, Rs, q_init, q_home, T_base, flip_first=False):
    """IK over rotation candidates Rs (K, 3, 3), each also with its closing axis reversed (seeded
    with wrist_rotate turned by pi: parallel jaws grasp the same either way, and one of the two is
    often the easy one), then Rs again from the home pose q_home (6,). Returns (q, ok, R) of the
    first candidate that solves, else the best."""
    K = Rs.shape[0]
    Rs_all = jnp.concatenate([Rs, Rs @ jnp.diag(jnp.array([1.0, -1.0, -1.0]))])
    q5 = q_init[5] - jnp.sign(q_init[5]) * jnp.pi
    q_turned = q_init.at[5].set(q5)
    # flip_first: Rs are already reversed (HANDLE_RS), so they are seeded with the turned wrist.
    q_a, q_b = jnp.where(flip_first, q_turned, q_init), jnp.where(flip_first, q_init, q_turned)
    # Last resort, the arm's home pose as the seed: after a long carry the warm start can sit on
    # a branch from which the local solver does not reach the waypoint.
    home = q_home.at[5].add(-jnp.sign(q_home[5]) * jnp.pi)
    q_h = jnp.where(flip_first, home, q_home)
    Rs_all = jnp.concatenate([Rs_all, Rs])
    q_all = jnp.concatenate([jnp.broadcast_to(q_a, (K, 6)), jnp.broadcast_to(q_b, (K, 6)),
                             jnp.broadcast_to(q_h, (K, 6))])
    res = jax.vmap(lambda R, q0: ik_lib.ik(p, R, q0, T_base, iters=self.cfg.goal_iters,
                                           wrap=False))(Rs_all, q_all)
    score = jnp.where(res.ok, jnp.arange(3 * K), 100 + res.pos_err * 1e3 + res.rot_err)
    i = jnp.argmin(score)
    return res.q[i], res.ok[i], Rs_all[i]

  def _down(self, p, hint, shoulder, cur_R):
    """(P, 3, 3) downward approaches at p, fingers closing along the horizontal +-hint (the sign
    nearer the current closing axis), tilted by PITCHES about the closing axis, away from the
    shoulder. Tilting about the closing axis keeps both fingers at one height: tilted across it,
    the open lower finger would reach 3 cm lower than the TCP and stand on the table."""
    hint = _horizontal(hint)
    hint = jnp.where(jnp.dot(hint, cur_R[:, 1]) < 0, -hint, hint)
    lean = jnp.array([-hint[1], hint[0]])
    lean = jnp.where(jnp.dot(lean, p[:2] - shoulder[:2]) < 0, -lean, lean)
    az = jnp.arctan2(lean[1], lean[0])
    return jax.vmap(lambda t: ik_lib.approach_rot(ik_lib.tilted_down(t, az), hint))(PITCHES)

  def _begin(self, tr: Track, arm, t, phase, p1, Rs, T_base, rng):
    """Start `phase` at control step t toward p1 with rotation candidates Rs. -> (Track, ik ok)."""
    cfg = self.cfg
    q_home = jnp.asarray(scene.HOME_ARM_QPOS[arm], jnp.float32)
    q_goal, ok, R1 = self._solve(p1, Rs, tr.q_cmd, q_home, T_base, flip_first=(arm == "left") & (phase == LEFT["handle_above"]))
    scale = jax.random.uniform(rng, (), minval=1 - cfg.timing_jitter, maxval=1 + cfg.timing_jitter)
    dur = jnp.maximum(1, jnp.round(self.durations[arm][phase] * scale / cfg.speed / self.dt))
    g_now = jnp.where(tr.phase >= 0, self.grips[arm][jnp.maximum(tr.phase, 0)], tr.g0)
    return tr.replace(phase=phase, t0=t, dur=dur.astype(jnp.int32), p0=tr.p1, R0=tr.R1, p1=p1,
                      R1=R1, q_start=tr.q_cmd, q_goal=q_goal, g0=g_now), ok

  def _track(self, tr: Track, arm, t, T_base, p_override=None, use_override=False):
    """One control step along the phase's path -> (Track with the new command, q (6,), g ())."""
    cfg = self.cfg
    a = _min_jerk((t - tr.t0 + 1).astype(jnp.float32) / tr.dur.astype(jnp.float32))
    p = tr.p0 + a * (tr.p1 - tr.p0)
    if p_override is not None:
      p = jnp.where(use_override, p_override(a), p)
    R = _slerp_R(tr.R0, tr.R1, a)
    res = ik_lib.ik(p, R, tr.q_cmd, T_base, iters=cfg.track_iters, wrap=False)
    q = jnp.where(res.ok, res.q, tr.q_start + a * (tr.q_goal - tr.q_start))
    step = cfg.max_joint_speed * self.dt
    q = tr.q_cmd + jnp.clip(q - tr.q_cmd, -step, step)
    g = tr.g0 + a * (self.grips[arm][tr.phase] - tr.g0)
    return tr.replace(q_cmd=q), q, g

  # ---- waypoints -------------------------------------------------------------------------------
  def _left_wp(self, x: GroceriesExpertState, es, phase, rng):
    """(p (3,), Rs (P, 3, 3)) of a left-arm phase."""
    cfg, env = self.cfg, self.env
    tr = x.left
    shoulder = self._T_base(es, "left")[:3, 3]
    bar = es.data.geom_xpos[env.handle_geom]
    noise = jax.random.uniform(rng, (3,), minval=-cfg.pos_noise, maxval=cfg.pos_noise)
    grasp = bar + cfg.handle_depth * HANDLE_RS[0, :, 0]
    keep = jnp.broadcast_to(tr.R1, (len(PITCHES), 3, 3))

    def above():
      # Along the approach axis, back from the grasp; the pads pinch the bar's middle.
      p = grasp - cfg.above * HANDLE_RS[0, :, 0] + noise * jnp.array([1.0, 0.3, 0.0])
      return p, HANDLE_RS

    def descend():
      return grasp + noise * jnp.array([1.0, 0.0, 0.0]), keep

    def hold():
      return tr.p1, keep

    def flap_open():
      # The swing's end: the grasp point turned about the hinge by the remaining angle.
      ang = cfg.flap_goal - es.data.qpos[env.flap_qadr]
      hinge = self._hinge(es)
      return hinge + geometry.axis_angle_to_mat(-X_AXIS, ang) @ (tr.p1 - hinge), keep

    table = dict(handle_above=above, handle_descend=descend, handle_close=hold,
                 flap_open=flap_open, flap_hold=hold)
    return jax.lax.switch(phase, [table[n] for n, _, _ in LEFT_PHASES])

  def _right_wp(self, x: GroceriesExpertState, es, phase, rng):
    """(p (3,), Rs (P, 3, 3)) of a right-arm phase."""
    cfg, env = self.cfg, self.env
    tr = x.right
    d = es.data
    shoulder = self._T_base(es, "right")[:3, 3]
    k1, k2 = jax.random.split(rng)
    noise = jax.random.uniform(k1, (3,), minval=-cfg.pos_noise, maxval=cfg.pos_noise)
    body = jnp.asarray(env.pack_body)[x.pack]
    pack_p = d.xpos[body]
    pack_R = d.xmat[body]
    grasp_z = pack_p[2] + cfg.pack_grasp_dz
    keep = jnp.broadcast_to(tr.R1, (len(PITCHES), 3, 3))
    bag = d.xpos[env.bag_body]

    def pack_above():
      p = jnp.r_[pack_p[:2], grasp_z + cfg.above] + noise
      return p, self._down(p, _horizontal(pack_R[:, 1]), shoulder, tr.R1)

    def pack_descend():
      return jnp.r_[tr.p1[:2], grasp_z], keep

    def hold():
      return tr.p1, keep

    def lift():
      return tr.p1.at[2].set(cfg.carry_z), keep

    def bag_above():
      drop = jax.random.uniform(k2, (2,), minval=-cfg.drop_noise, maxval=cfg.drop_noise)
      p = jnp.r_[bag[:2] + jnp.array([0.0, cfg.drop_dy]) + drop, cfg.carry_z]
      # Closing along y puts the pack's long side along x, parallel to the flap's hinge.
      return p, self._down(p, Y_AXIS, shoulder, tr.R1)

    def bag_wait():
      p = jnp.r_[bag[:2] + jnp.array([0.0, cfg.wait_dy]), cfg.carry_z]
      return p, self._down(p, Y_AXIS, shoulder, tr.R1)

    def bag_lower():
      return tr.p1.at[2].set(bag[2] + go.BAG.height + cfg.drop_z), keep

    table = dict(pack_above=pack_above, pack_descend=pack_descend, pack_close=hold,
                 pack_lift=lift, bag_wait=bag_wait, bag_above=bag_above, bag_lower=bag_lower, pack_release=hold,
                 bag_retreat=lift, rest=hold)
    return jax.lax.switch(phase, [table[n] for n, _, _ in RIGHT_PHASES])

  def _packs_done(self, es):
    """(N_PACKS,) bool: packs the right arm leaves alone: inside the bag, or above its opening
    (one propped up on another pack or on the open flap; reaching in for it drives the fingers
    into the bag's walls and flap)."""
    d = es.data
    p = d.xpos[self.env.pack_body] - d.xpos[self.env.bag_body]
    over = (jnp.abs(p[:, 0]) < go.BAG.outer_x) & (jnp.abs(p[:, 1]) < go.BAG.outer_y)
    return groceries_task.pack_in_bag(d.xpos[self.env.pack_body], d.xpos[self.env.bag_body]) | over

  # ---- public API ------------------------------------------------------------------------------
  def init(self, es: genv.GroceriesState, rng) -> GroceriesExpertState:
    tracks = {}
    for arm in scene.ARMS:
      q = es.data.qpos[self.env.arm_qadr[arm]]
      out = viperx.fk(q, self._T_base(es, arm))
      tracks[arm] = Track(phase=jnp.int32(-1), t0=es.t, dur=jnp.int32(1), p0=out.tcp_pos,
                          R0=out.tcp_rot, p1=out.tcp_pos, R1=out.tcp_rot, q_start=q, q_goal=q,
                          q_cmd=q, g0=jnp.float32(scene.HOME_FINGER))
    x = GroceriesExpertState(left=tracks["left"], right=tracks["right"], pack=jnp.int32(0),
                             flap0=jnp.float32(0.0), rng=rng, ik_fail=jnp.zeros(2, jnp.int32),
                             regrasps=jnp.int32(0), repicks=jnp.int32(0))
    x = self._next(x, es, "left", jnp.int32(0))
    return self._next(x, es, "right", jnp.int32(0))

  def _next(self, x: GroceriesExpertState, es, arm, phase) -> GroceriesExpertState:
    rng, k_wp, k_t = jax.random.split(x.rng, 3)
    if arm == "left":
      x = x.replace(flap0=jnp.where(phase == LEFT["flap_open"], es.data.qpos[self.env.flap_qadr],
                                    x.flap0))
      p, Rs = self._left_wp(x, es, phase, k_wp)
    else:
      # The right arm's next pack: the first one not in (or over) the bag.
      done = self._packs_done(es)
      first_out = jnp.argmin(jnp.where(done, 99, jnp.arange(go.N_PACKS))).astype(jnp.int32)
      x = x.replace(pack=jnp.where(phase == RIGHT["pack_above"], first_out, x.pack))
      p, Rs = self._right_wp(x, es, phase, k_wp)
    tr, ok = self._begin(getattr(x, arm), arm, es.t, phase, p, Rs, self._T_base(es, arm), k_t)
    i = 0 if arm == "left" else 1
    return x.replace(**{arm: tr}, rng=rng, ik_fail=x.ik_fail.at[i].add((~ok).astype(jnp.int32)))

  def act(self, x: GroceriesExpertState, es: genv.GroceriesState):
    """One control step: returns (new expert state, (14,) action)."""
    cfg, env = self.cfg, self.env
    d = es.data
    t = es.t
    hinge = self._hinge(es)
    swing = x.flap0
    tl = x.left

    def arc(a):
      ang = (cfg.flap_goal - swing) * a
      return hinge + geometry.axis_angle_to_mat(-X_AXIS, ang) @ (tl.p0 - hinge)

    left, ql, gl = self._track(tl, "left", t, self._T_base(es, "left"), arc,
                               tl.phase == LEFT["flap_open"])
    right, qr, gr = self._track(x.right, "right", t, self._T_base(es, "right"))
    action = jnp.r_[ql, gl, qr, gr]
    x = x.replace(left=left, right=right)
    flap = d.qpos[env.flap_qadr]
    es1 = es.replace(t=t + 1)

    # Left: the next phase; a handle that slipped during the swing is grasped again.
    done_l = t + 1 - left.t0 >= left.dur
    slipped = (left.phase == LEFT["flap_open"]) & (flap < cfg.regrasp_angle)
    slipped = slipped | ((left.phase == LEFT["flap_hold"]) & (flap < cfg.regrasp_angle))
    done_l = done_l | ((left.phase == LEFT["flap_hold"]) & slipped)
    nxt_l = jnp.where(slipped, LEFT["handle_above"], jnp.minimum(left.phase + 1, len(LEFT_PHASES) - 1))
    # Each arm's next waypoints and IK run only on the steps where some environment's phase ends.
    x = batch_switch.when(done_l, lambda a: self._next(a[0], a[1], "left", a[2]).replace(
        regrasps=a[0].regrasps + a[3].astype(jnp.int32)), (x, es1, nxt_l, slipped), x)

    # Right: the next phase; a pack that did not come up is approached again; the pack is lowered
    # only into an open bag; after a drop, the next pack, or rest when all are in.
    right = x.right
    done_r = t + 1 - right.t0 >= right.dur
    body = jnp.asarray(env.pack_body)[x.pack]
    tcp = d.site_xpos[env.tcp_site["right"]]
    missed = (right.phase == RIGHT["pack_lift"]) & (d.xpos[body][2] < go.PACK.rest_z + 0.03)
    # A pack that slipped out on the way is picked again from where it fell.
    carrying = (right.phase == RIGHT["bag_wait"]) | (right.phase == RIGHT["bag_above"])
    lost = carrying & (jnp.linalg.norm(d.xpos[body] - tcp) > 0.05)
    missed = missed | lost
    wait = (right.phase == RIGHT["bag_wait"]) & (flap < cfg.gate_angle) & ~lost
    nxt_r = right.phase + 1
    # Into an already open bag, straight over the opening.
    nxt_r = jnp.where((right.phase == RIGHT["pack_lift"]) & (flap >= cfg.gate_angle),
                      RIGHT["bag_above"], nxt_r)
    # A flap that fell shut again (the handle slipped): back to the waiting spot.
    nxt_r = jnp.where((right.phase == RIGHT["bag_above"]) & (flap < cfg.gate_angle) & ~lost,
                      RIGHT["bag_wait"], nxt_r)
    nxt_r = jnp.where(missed, RIGHT["pack_above"], nxt_r)
    nxt_r = jnp.where(wait, right.phase, nxt_r)
    after_drop = right.phase == RIGHT["bag_retreat"]
    all_in = jnp.all(self._packs_done(es))
    nxt_r = jnp.where(after_drop, jnp.where(all_in, RIGHT["rest"], RIGHT["pack_above"]), nxt_r)
    nxt_r = jnp.where(right.phase == RIGHT["rest"], RIGHT["rest"], nxt_r)
    x = batch_switch.when(done_r, lambda a: self._next(a[0], a[1], "right", a[2]).replace(
        repicks=a[0].repicks + a[3].astype(jnp.int32)), (x, es1, nxt_r, missed), x)
    return x, action


episode = robot_expert.episode  # (env, expert, rng, steps, layout=None) -> (env, expert) states
