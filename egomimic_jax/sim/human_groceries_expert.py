"""The simulated human doing Groceries: the left hand opens the bag and holds it open, the right
hand puts the three packs in, both at once, about 4x faster than the robot's teleoperator
(sim/groceries_expert.py).

Left hand: above the handle, down onto its bar (fingers down, pads closing across the bar), pinch,
then swing the flap open along the circle about its hinge, the hand turning with the flap (a
person's wrist follows the handle), and hold it there for the rest of the episode. A flap that
fell back (below `regrasp_angle`) is grasped again.

Right hand, for each pack not yet in the bag (lowest index first): above the pack, down, pinch
across its short side, lift (a pack that did not come up, or slipped out on the way, is picked
again from where it lies), carry above the bag once the flap is open (it waits with the pack
lifted), turning the pack's long side along the hinge, lower it between the walls, let go, back
up. When every pack is in, the hand goes back to rest.

Segments, head and gaze are sim/human_motion.py's (timing jitter and a per-episode pace, bent
transport paths, waypoint noise; the gaze leads the busy hands). Everything is a pure function
of (expert state, env state), jit/vmap-able.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from egomimic_jax import geometry
from egomimic_jax.sim import grocery_objects as go
from egomimic_jax.sim import groceries_task, human_motion, human_scene
from egomimic_jax.sim.groceries_env import GroceriesState
from egomimic_jax.sim.human_groceries_env import HumanGroceriesEnv
from egomimic_jax.sim.robot_expert import _horizontal

OPEN, CLOSED = human_scene.FINGER_OPEN, human_scene.FINGER_CLOSED
HANDLE_OPEN, RELAXED = 0.03, 0.04
HOLD_S = 1e3
PAD_HALF_X, PAD_HALF_Z = 0.013, 0.011  # pad box half sizes along the fingers, out of the back

# (name, base duration s, pad target); left hand's phases first, then the right hand's.
PHASES = (
    ("handle_above", 0.35, HANDLE_OPEN),
    ("handle_descend", 0.15, HANDLE_OPEN),
    ("handle_pinch", 0.12, CLOSED),
    ("flap_swing", 0.45, CLOSED),
    ("flap_hold", HOLD_S, CLOSED),
    ("pack_above", 0.3, OPEN),
    ("pack_descend", 0.14, OPEN),
    ("pack_pinch", 0.12, CLOSED),
    ("pack_lift", 0.16, CLOSED),
    ("bag_above", 0.3, CLOSED),
    ("bag_lower", 0.13, CLOSED),
    ("pack_release", 0.08, OPEN),
    ("bag_retreat", 0.12, OPEN),
    ("rest", HOLD_S, RELAXED),
)
PHASE = {n: i for i, (n, _, _) in enumerate(PHASES)}
DURATIONS = jnp.array([d for _, d, _ in PHASES])
PADS = jnp.array([f for _, _, f in PHASES])
X_AXIS, Y_AXIS, Z_AXIS = jnp.eye(3)


@dataclasses.dataclass(frozen=True)
class HumanGroceriesExpertConfig(human_motion.HumanMotionConfig):
  pace: tuple[float, float] = (0.9, 1.1)
  pos_noise: float = 0.003  # m, grasp noise (horizontal)
  drop_noise: float = 0.01  # m, noise of the drop spot over the bag (x, y)
  tilt: float = 0.2  # rad, the fingers' lean forward from vertical
  tilt_jitter: float = 0.1
  pad_clearance: float = 0.003  # m, the pads' lowest corner above the table at a pack grasp
  above: float = 0.06  # m above a grasp for the approach
  # Carrying a pack, the pinch point is this high: the pack then clears the sweep of the flap
  # (and the handle) about its hinge, which it would otherwise meet waiting for the bag to open.
  carry_z: float = 0.26
  drop_z: float = 0.095  # pinch-point height releasing a pack (inside the walls)
  drop_dy: float = -0.02  # drop spot from the bag's center along y (away from the open flap)
  flap_goal: float = 1.3  # rad the left hand swings the flap to
  gate_angle: float = 1.0  # rad: a pack is lowered only once the flap is this open
  regrasp_angle: float = 0.6  # rad: after the swing, less than this means the handle slipped


@struct.dataclass
class HumanGroceriesExpertState:
  hands: human_motion.Hands
  pack: jax.Array  # () int32 the pack the right hand is after
  regrasps: jax.Array  # () int32
  repicks: jax.Array  # () int32
  gaze: jax.Array  # (3,)
  head_phase: jax.Array  # (5,)
  pace: jax.Array  # ()
  rng: jax.Array


def _down_frame(tilt, y):
  """Fingers down, leaning forward (+x world) by tilt; closing along the horizontal y (3,) or its
  reverse, whichever puts the back of the hand toward the person (-x)."""
  x = jnp.cos(tilt) * -Z_AXIS + jnp.sin(tilt) * X_AXIS
  y = jnp.where(jnp.cross(x, y)[0] < 0, y, -y)
  return human_motion.frame(x, y)


class HumanGroceriesExpert:
  def __init__(self, env: HumanGroceriesEnv,
               cfg: HumanGroceriesExpertConfig = HumanGroceriesExpertConfig()):
    self.env, self.cfg = env, cfg
    self.dt = 1.0 / env.cfg.control_hz
    self.rest_R = jnp.tile(jnp.asarray(human_scene.rest_rot(), jnp.float32), (2, 1, 1))

  def _hinge(self, es):
    return es.data.xpos[self.env.bag_body] + jnp.asarray(go.BAG.hinge)

  def _packs_in(self, es):
    d = es.data
    return groceries_task.pack_in_bag(d.xpos[self.env.pack_body], d.xpos[self.env.bag_body])

  # ---- waypoints -------------------------------------------------------------------------------
  def _left(self, x: HumanGroceriesExpertState, es, phase, rng):
    """(p1 (3,), R1 (3, 3), arc_r0 (3,), arc_ang ()) of a left-hand phase."""
    cfg, env, h = self.cfg, self.env, x.hands
    d = es.data
    k_t, k_n = jax.random.split(rng)
    bar = d.geom_xpos[env.handle_geom]
    tilt = cfg.tilt + jax.random.uniform(k_t, (), minval=-cfg.tilt_jitter, maxval=cfg.tilt_jitter)
    R_g = _down_frame(tilt, Y_AXIS)
    noise = jax.random.uniform(k_n, (3,), minval=-cfg.pos_noise, maxval=cfg.pos_noise)
    grasp = bar + noise * jnp.array([1.0, 0.3, 0.0])
    hinge = self._hinge(es)
    r0 = (bar - hinge).at[0].set(0.0)
    ang = cfg.flap_goal - d.qpos[env.flap_qadr]
    above = phase == PHASE["handle_above"]
    descend = phase == PHASE["handle_descend"]
    swing = phase == PHASE["flap_swing"]
    p1 = jnp.where(above, grasp - cfg.above * R_g[:, 0], jnp.where(descend, grasp, h.p_cmd[0]))
    # Turning with the flap: the pinch keeps its hold on the bar instead of sliding round it.
    R_swing = geometry.axis_angle_to_mat(-X_AXIS, ang) @ h.R_cmd[0]
    R1 = jnp.where(above, R_g, jnp.where(swing, R_swing, h.R_cmd[0]))
    return p1, R1, jnp.where(swing, r0, 0.0), jnp.where(swing, ang, 0.0)

  def _right(self, x: HumanGroceriesExpertState, es, phase, rng):
    """(p1 (3,), R1 (3, 3)) of a right-hand phase."""
    cfg, env, h = self.cfg, self.env, x.hands
    d = es.data
    k_t, k_n, k_d, k_s = jax.random.split(rng, 4)
    body = jnp.asarray(env.pack_body)[x.pack]
    pack_p, pack_R = d.xpos[body], d.xmat[body]
    tilt = cfg.tilt + jax.random.uniform(k_t, (), minval=-cfg.tilt_jitter, maxval=cfg.tilt_jitter)
    R_g = _down_frame(tilt, _horizontal(pack_R[:, 1]))
    lowest = PAD_HALF_X * jnp.cos(tilt) + PAD_HALF_Z * jnp.sin(tilt)
    noise = jax.random.uniform(k_n, (3,), minval=-cfg.pos_noise, maxval=cfg.pos_noise).at[2].set(0)
    grasp = jnp.r_[pack_p[:2], cfg.pad_clearance + lowest] + noise
    bag = d.xpos[env.bag_body]
    drop = jax.random.uniform(k_d, (2,), minval=-cfg.drop_noise, maxval=cfg.drop_noise)
    over_bag = jnp.r_[bag[:2] + jnp.array([0.0, cfg.drop_dy]) + drop, cfg.carry_z]
    # Carried with the long side along the hinge: pads closing along world y.
    R_carry = _down_frame(tilt, Y_AXIS)
    rest = env.rest_pos[1] + jax.random.normal(k_s, (3,)) * 0.008
    table = {
        "pack_above": (grasp + cfg.above * Z_AXIS, R_g),
        "pack_descend": (grasp, h.R_cmd[1]),
        "pack_lift": (h.p_cmd[1].at[2].set(cfg.carry_z), h.R_cmd[1]),
        "bag_above": (over_bag, R_carry),
        "bag_lower": (h.p_cmd[1].at[2].set(cfg.drop_z), h.R_cmd[1]),
        "bag_retreat": (h.p_cmd[1].at[2].set(cfg.carry_z), h.R_cmd[1]),
        "rest": (rest, self.rest_R[1]),
    }
    p1, R1 = h.p_cmd[1], h.R_cmd[1]
    for name, (p, R) in table.items():
      p1 = jnp.where(phase == PHASE[name], p, p1)
      R1 = jnp.where(phase == PHASE[name], R, R1)
    return p1, R1

  def _begin(self, x: HumanGroceriesExpertState, es, which, phase):
    """Segments of `phase` (2,) (left's, right's) for the hands where which (2,), from es.t."""
    cfg = self.cfg
    rng, k_l, k_r, k_d, k_b = jax.random.split(x.rng, 5)
    # The right hand's next pack: the first one not in the bag.
    first_out = jnp.argmin(jnp.where(self._packs_in(es), 99, jnp.arange(go.N_PACKS)))
    pack = jnp.where(which[1] & (phase[1] == PHASE["pack_above"]), first_out, x.pack)
    x = x.replace(pack=pack.astype(jnp.int32))
    pl, Rl, r0, ang = self._left(x, es, phase[0], k_l)
    pr, Rr = self._right(x, es, phase[1], k_r)
    transport = (phase == PHASE["handle_above"]) | (phase == PHASE["pack_above"]) | (
        phase == PHASE["bag_above"]) | (phase == PHASE["rest"])
    bend = jnp.where(transport[:, None], human_motion.transport_bend(cfg, k_b), 0.0)
    dur = human_motion.durations(cfg, k_d, DURATIONS[phase], x.pace, self.dt)
    hands = x.hands.begin(
        which, es.t, phase, jnp.stack([pl, pr]), jnp.stack([Rl, Rr]), PADS[phase], dur, bend=bend,
        arc_axis=jnp.stack([-X_AXIS, X_AXIS]), arc_r0=jnp.stack([r0, jnp.zeros(3)]),
        arc_ang=jnp.r_[ang, 0.0])
    return x.replace(hands=hands, rng=rng)

  # ---- public API ------------------------------------------------------------------------------
  def init(self, es: GroceriesState, rng) -> HumanGroceriesExpertState:
    env = self.env
    k0, k1, k2 = jax.random.split(rng, 3)
    phase = jnp.array([PHASE["handle_above"], PHASE["pack_above"]])
    hands = human_motion.Hands.at_rest(env.rest_pos, self.rest_R, jnp.full((2,), RELAXED), es.t,
                                       phase)
    x = HumanGroceriesExpertState(
        hands=hands, pack=jnp.int32(0), regrasps=jnp.int32(0), repicks=jnp.int32(0),
        gaze=es.data.xpos[env.bag_body],
        head_phase=jax.random.uniform(k0, (5,), minval=0.0, maxval=2 * jnp.pi),
        pace=jax.random.uniform(k1, (), minval=self.cfg.pace[0], maxval=self.cfg.pace[1]), rng=k2)
    return self._begin(x, es, jnp.array([True, True]), phase)

  def start(self, rng, layout=None):
    """A new episode: (env state, expert state); layout: the bag's, as GroceriesEnv.reset."""
    k_env, k_expert = jax.random.split(rng)
    es = self.env.reset(k_env, layout)
    return es, self.init(es, k_expert)

  def act(self, x: HumanGroceriesExpertState, es: GroceriesState):
    """One control step -> (new expert state, action dict for the env's step, T_world_upright
    (4, 4) of the head's RGB view)."""
    cfg, env = self.cfg, self.env
    hands, p, R, f = x.hands.command(es.t)
    x = x.replace(hands=hands)
    head, x = self._head(x, es)
    action = dict(pos=p, quat=geometry.mat_to_quat(R), finger=f, elbow=human_motion.elbows(head))

    d = es.data
    ph = hands.phase
    done = hands.progress(es.t) >= 1.0
    nxt = jnp.minimum(ph + 1, jnp.array([PHASE["flap_hold"], PHASE["rest"]]))
    flap = d.qpos[env.flap_qadr]
    # Left: a flap that fell back after the swing is grasped again.
    slipped = ((ph[0] == PHASE["flap_swing"]) & done[0] | (ph[0] == PHASE["flap_hold"])) & (
        flap < cfg.regrasp_angle)
    done = done.at[0].set(done[0] | slipped)
    nxt = nxt.at[0].set(jnp.where(slipped, PHASE["handle_above"], nxt[0]))
    # Right: a pack that did not come up or slipped out is picked again; lowered only into an
    # open bag; after a drop, the next pack or rest.
    body = jnp.asarray(env.pack_body)[x.pack]
    pack_p = d.xpos[body]
    missed = (ph[1] == PHASE["pack_lift"]) & done[1] & (pack_p[2] < go.PACK.rest_z + 0.03)
    # (Against the hand itself: in a fast carry the commanded pinch point leads it by centimeters.)
    hand = d.xpos[env.hand_body[1]]
    lost = (ph[1] == PHASE["bag_above"]) & (jnp.linalg.norm(pack_p - hand) > 0.05)
    # It waits with the pack lifted over the packs' area until the flap is open (moving over the
    # bag earlier, the pack meets the left hand swinging the handle up), and over the bag should
    # the flap fall back.
    wait = (((ph[1] == PHASE["pack_lift"]) & ~missed) | ((ph[1] == PHASE["bag_above"]) & ~lost)) & (
        flap < cfg.gate_angle)
    r_done = (done[1] | lost) & ~wait
    r_next = jnp.where(missed | lost, PHASE["pack_above"], nxt[1])
    after = ph[1] == PHASE["bag_retreat"]
    r_next = jnp.where(after, jnp.where(jnp.all(self._packs_in(es)), PHASE["rest"],
                                        PHASE["pack_above"]), r_next)
    # At rest, a pack knocked out again is picked again.
    back = (ph[1] == PHASE["rest"]) & ~jnp.all(self._packs_in(es))
    r_done = r_done | back
    r_next = jnp.where(ph[1] == PHASE["rest"], jnp.where(back, PHASE["pack_above"], PHASE["rest"]),
                       r_next)
    done = done.at[1].set(r_done)
    nxt = nxt.at[1].set(r_next)
    x = x.replace(regrasps=x.regrasps + (slipped & (ph[0] == PHASE["flap_hold"])).astype(jnp.int32),
                  repicks=x.repicks + (missed | lost).astype(jnp.int32))
    return self._begin(x, es.replace(t=es.t + 1), done, nxt), action, head

  def _head(self, x: HumanGroceriesExpertState, es):
    cfg, h = self.cfg, x.hands
    busy = jnp.array([h.phase[0] != PHASE["flap_hold"], h.phase[1] != PHASE["rest"]])
    t = es.t.astype(jnp.float32) * self.dt
    T, gaze = human_motion.head_toward_busy_hands(cfg, h, busy, t, x.gaze, x.head_phase, self.dt)
    return T, x.replace(gaze=gaze)


episode = human_motion.episode  # (env, expert, rng, steps) -> (final env state, expert state)
