"""The simulated human demonstrator: both hands and the head doing the bowl task, about 4x faster
than the robot teleoperator.

Hands: task-space minimum-jerk segments between waypoints (pinch-point position and hand
orientation, slerped), each segment's duration scaled by a random factor and its path bent through a
random via offset, so no two demonstrations move alike. One cycle: the hand nearer the toy picks it
(pinch across its long axis), carries it in an arc over the rim and drops it into the bowl; the
hand nearer the bowl pinches the rim, lifts the bowl, tips it about the rim's tangent until the toy
falls out, tips it back, sets it down a hand's width clear of where the dumped toy is rolling (a toy
left against the wall gets pinched together with the wall by the next pick) and lets go; then
again. The hand that is not busy rests in front of the body,
swaying a little.

Head (the Aria glasses, sim/human_motion.py `head_pose`): the eye sits above the table's near
edge, drifts and bobs; the gaze leads the busy hand toward its next waypoint. The pose returned is
the upright view of the RGB camera (sim/aria_camera.py); the device pose follows from the
calibration's T_device_rgb. The segments and the head are the ones every task's simulated person
uses (sim/human_motion.py).

Everything is a pure function of (expert state, env state), jit/vmap-able.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from egomimic_jax import geometry
from egomimic_jax.sim import bowl_task, human_motion, human_scene, objects
from egomimic_jax.sim.env import EnvState
from egomimic_jax.sim.human_env import HumanEnv
from egomimic_jax.sim.robot_expert import _horizontal

OPEN, CLOSED = human_scene.FINGER_OPEN, human_scene.FINGER_CLOSED
RIM_OPEN, RELAXED = 0.026, 0.04
TOY_HAND, BOWL_HAND, NONE = 0, 1, 2

# (name, base duration s, which hand moves, its finger target, the path bends)
PHASES = (
    ("reach_toy", 0.50, TOY_HAND, OPEN, True),
    ("descend_toy", 0.24, TOY_HAND, OPEN, False),
    ("pinch_toy", 0.14, TOY_HAND, CLOSED, False),
    ("carry_toy", 0.50, TOY_HAND, CLOSED, True),
    ("drop_toy", 0.14, TOY_HAND, OPEN, False),
    ("reach_rim", 0.45, BOWL_HAND, RIM_OPEN, True),
    ("descend_rim", 0.24, BOWL_HAND, RIM_OPEN, False),
    ("pinch_rim", 0.14, BOWL_HAND, CLOSED, False),
    ("lift_bowl", 0.35, BOWL_HAND, CLOSED, False),
    ("pour", 0.50, BOWL_HAND, CLOSED, False),
    ("pour_hold", 0.30, BOWL_HAND, CLOSED, False),
    ("unpour", 0.45, BOWL_HAND, CLOSED, False),
    ("lower_bowl", 0.35, BOWL_HAND, CLOSED, False),
    ("release_rim", 0.16, BOWL_HAND, OPEN, False),
    ("retreat", 0.30, BOWL_HAND, RELAXED, True),
)
PHASE = {n: i for i, (n, *_) in enumerate(PHASES)}
DURATIONS = jnp.array([p[1] for p in PHASES])
MOVER = jnp.array([p[2] for p in PHASES])
FINGERS = jnp.array([p[3] for p in PHASES])
BENDS = jnp.array([p[4] for p in PHASES])


@dataclasses.dataclass(frozen=True)
class HumanExpertConfig(human_motion.HumanMotionConfig):
  speed: float = 1.6  # >1 is faster; 1.6: a cycle in about 3.3 s, 3.9x faster than the teleoperator
  above: float = 0.06  # m above a grasp for the approach
  drop_height: float = 0.07  # m above the rim when dropping the toy
  carry_arc: float = 0.05  # m, extra height of the carry's path over the rim
  set_down_gap: float = 0.10  # m from the rim to the dumped toy where the bowl is set down
  lift_z: float = 0.24  # pinch-point height while pouring
  pour_angle: tuple[float, float] = (1.6, 1.9)  # rad
  rim_depth: float = 0.02  # pinch point below the rim's top
  finger_pitch: float = 0.95  # rad below horizontal of the fingers pinching the toy
  rim_pitch: float = 1.2  # rad below horizontal of the fingers pinching the rim


@struct.dataclass
class HumanExpertState:
  phase: jax.Array  # () int32
  t0: jax.Array  # () int32 control step the phase began
  dur: jax.Array  # () int32 steps
  p0: jax.Array  # (2, 3) commanded pinch points at the phase start
  R0: jax.Array  # (2, 3, 3)
  p1: jax.Array  # (2, 3) waypoints
  R1: jax.Array
  bend: jax.Array  # (2, 3) via offset at the segment's middle
  f0: jax.Array  # (2,) finger command at the phase start
  f1: jax.Array  # (2,) finger targets
  p_cmd: jax.Array  # (2, 3) last commands
  R_cmd: jax.Array  # (2, 3, 3)
  toy_hand: jax.Array  # () int32 0 left, 1 right
  bowl_hand: jax.Array  # () int32
  anchor_p: jax.Array  # (3,) rim grasp pinch point
  anchor_R: jax.Array  # (3, 3)
  anchor_c: jax.Array  # (3,) bowl center when the rim was grasped
  lift_R: jax.Array  # (3, 3) hand orientation of the lifted bowl
  pour: jax.Array  # () rad, this cycle's tip
  gaze: jax.Array  # (3,) filtered gaze point, world
  head_phase: jax.Array  # (5,) random phases of the head's drift and bob
  rng: jax.Array
  cycles: jax.Array  # () int32


def rest_rot():
  """Hand orientation at rest (3, 3) world (human_scene.rest_rot)."""
  return jnp.asarray(human_scene.rest_rot(), jnp.float32)


_frame = human_motion.frame


class HumanExpert:
  def __init__(self, env: HumanEnv, cfg: HumanExpertConfig = HumanExpertConfig()):
    self.env, self.cfg = env, cfg
    self.dt = 1.0 / env.cfg.control_hz
    self.rest_R = jnp.stack([rest_rot(), rest_rot()])
    self.flare = jnp.array([b.flare for b in objects.BOWLS], jnp.float32)

  # ---- waypoints -------------------------------------------------------------------------------
  def _toy_grasp(self, es: EnvState, hand, rng):
    env, cfg = self.env, self.cfg
    d = es.data
    toy_p = d.xpos[env.toy_body]
    axis = _horizontal(d.xmat[env.toy_body].reshape(3, 3)[:, 0])
    # Next to the bowl the fingers point at it, so the pads close across the line to it and
    # neither lands on the bowl's wall.
    to_bowl = d.xpos[env.bowl_body] - toy_p
    near = jnp.linalg.norm(to_bowl[:2]) < env.rim_radius[es.bowl] + 0.07
    axis = jnp.where(near, _horizontal(to_bowl), axis)
    # Fingers along the toy's long axis, pointing away from the hand's rest spot.
    away = toy_p - env.rest_pos[hand]
    axis = jnp.where(jnp.dot(axis[:2], away[:2]) < 0, -axis, axis)
    pitch = cfg.finger_pitch + jax.random.uniform(rng, (), minval=-0.15, maxval=0.15)
    x = jnp.cos(pitch) * axis - jnp.sin(pitch) * jnp.array([0.0, 0.0, 1.0])
    y = jnp.cross(jnp.array([0.0, 0.0, 1.0]), axis)
    p = toy_p.at[2].set(jnp.maximum(toy_p[2], 0.021))
    return p, _frame(x, y)

  def _rim_grasp(self, es: EnvState, hand, rng):
    env, cfg = self.env, self.cfg
    d = es.data
    c = d.xpos[env.bowl_body]
    k1, k2 = jax.random.split(rng)
    r = _horizontal(env.rest_pos[hand] - c)
    ang = jax.random.uniform(k1, (), minval=-0.5, maxval=0.5)
    ca, sa = jnp.cos(ang), jnp.sin(ang)
    r = jnp.array([ca * r[0] - sa * r[1], sa * r[0] + ca * r[1], 0.0])
    z = jnp.array([0.0, 0.0, 1.0])
    t = jnp.cross(z, r)
    t = jnp.where(jnp.dot(t[:2], (c - env.rest_pos[hand])[:2]) < 0, -t, t)
    # The pads close along the wall's normal, so that they lie flat on the flared wall (closing
    # horizontally they would touch it along one edge, about which the bowl then pivots).
    flare = self.flare[es.bowl]
    normal = jnp.cos(flare) * r - jnp.sin(flare) * z
    down = -(jnp.sin(flare) * r + jnp.cos(flare) * z)  # along the wall, toward the bottom
    pitch = cfg.rim_pitch + jax.random.uniform(k2, (), minval=-0.15, maxval=0.15)
    x = jnp.cos(pitch) * t + jnp.sin(pitch) * down
    top = c + env.rim_radius[es.bowl] * r + env.rim_z[es.bowl] * z
    return top + cfg.rim_depth * down, _frame(x, normal), down

  def _next_phase(self, x: HumanExpertState, es: EnvState, phase) -> HumanExpertState:
    env, cfg = self.env, self.cfg
    rng, k_t, k_b, k_n, k_g, k_p, k_h = jax.random.split(x.rng, 7)
    d = es.data
    toy_p, bowl_p = d.xpos[env.toy_body], d.xpos[env.bowl_body]
    # Which hand: the one nearer (in y) the toy / the bowl, chosen when its part of the cycle begins.
    toy_hand = jnp.where(phase == PHASE["reach_toy"], (toy_p[1] < 0).astype(jnp.int32), x.toy_hand)
    bowl_hand = jnp.where(phase == PHASE["reach_rim"], (bowl_p[1] < -0.1).astype(jnp.int32),
                          x.bowl_hand)
    noise = jax.random.normal(k_n, (3,)) * cfg.pos_noise * jnp.array([1.0, 1.0, 0.3])
    up = jnp.array([0.0, 0.0, 1.0])
    g_p, g_R = self._toy_grasp(es, toy_hand, k_g)
    r_p, r_R, r_down = self._rim_grasp(es, bowl_hand, k_g)
    anchor_p = jnp.where(phase == PHASE["reach_rim"], r_p, x.anchor_p)
    anchor_c = jnp.where(phase == PHASE["reach_rim"], bowl_p, x.anchor_c)
    # Set the bowl down clear of where the dumped toy lies (on it, the bowl sits tilted and the
    # next pick knocks it over): shift the spot away from the toy by what is missing.
    # The dumped toy may still be falling or rolling when the bowl starts down: aim clear of where
    # it is about to be. A toy still in the lifted bowl (a failed dump) sits as high as the bowl.
    need = env.rim_radius[es.bowl] + cfg.set_down_gap
    toy_v = d.qvel[env.toy_vadr:env.toy_vadr + 3]
    off = (anchor_c - toy_p - 0.3 * toy_v)[:2]
    dist = jnp.linalg.norm(off)
    dumped = toy_p[2] < bowl_p[2] - 0.03
    push = jnp.where(dumped, jnp.maximum(need - dist, 0.0), 0.0) * off / jnp.maximum(dist, 1e-6)
    set_down = anchor_p.at[:2].add(push)
    anchor_R = jnp.where(phase == PHASE["reach_rim"], r_R, x.anchor_R)
    pour = jnp.where(phase == PHASE["pour"],
                     jax.random.uniform(k_p, (), minval=cfg.pour_angle[0], maxval=cfg.pour_angle[1]),
                     x.pour)
    # The busy hand's waypoint of each phase.
    hb = bowl_hand
    lift_p = anchor_p.at[2].set(cfg.lift_z)
    # Tip about the rim's tangent so that the bowl swings down and away from the hand.
    tangent = jnp.cross(up, _horizontal(anchor_p - bowl_p.at[2].set(anchor_p[2])))
    R_tip = geometry.axis_angle_to_mat(tangent, -pour) @ x.lift_R
    wp = {
        "reach_toy": (g_p + cfg.above * up + noise, g_R),
        "descend_toy": (g_p + noise * jnp.array([0.3, 0.3, 0.0]), g_R),
        "pinch_toy": (x.p1[toy_hand], x.R1[toy_hand]),
        "carry_toy": (bowl_p + (env.rim_z[es.bowl] + cfg.drop_height) * up + 2 * noise,
                      x.R1[toy_hand]),
        "drop_toy": (x.p1[toy_hand], x.R1[toy_hand]),
        # Down onto the rim along the wall (vertically the outer pad would hit the flared wall).
        "reach_rim": (r_p - cfg.above * r_down + noise * jnp.array([1.0, 1.0, 0.0]), r_R),
        "descend_rim": (anchor_p, anchor_R),
        "pinch_rim": (x.p1[hb], x.R1[hb]),
        "lift_bowl": (lift_p, anchor_R),
        "pour": (lift_p, R_tip),
        "pour_hold": (x.p1[hb], x.R1[hb]),
        "unpour": (lift_p, x.lift_R),
        "lower_bowl": (set_down + jnp.array([0.0, 0.0, 0.004]), anchor_R),
        "release_rim": (x.p1[hb], x.R1[hb]),
        "retreat": (env.rest_pos[hb], self.rest_R[hb]),
    }
    ps = jnp.stack([wp[n][0] for n, *_ in PHASES])
    Rs = jnp.stack([wp[n][1] for n, *_ in PHASES])
    p_busy, R_busy = ps[phase], Rs[phase]
    busy = jnp.where(MOVER[phase] == TOY_HAND, toy_hand, bowl_hand)
    # Every other hand goes (back) to rest unless it holds something mid-task.
    sway = jax.random.normal(k_h, (2, 3)) * 0.008
    p1 = env.rest_pos + sway
    R1 = self.rest_R
    p1 = p1.at[busy].set(p_busy)
    R1 = R1.at[busy].set(R_busy)
    scale = jax.random.uniform(k_t, (), minval=cfg.timing_jitter[0], maxval=cfg.timing_jitter[1])
    dur = jnp.maximum(1, jnp.round(DURATIONS[phase] * scale / cfg.speed / self.dt)).astype(jnp.int32)
    bend = jax.random.normal(k_b, (2, 3)) * cfg.bend * jnp.array([0.5, 0.5, 0.0])
    bend = bend.at[:, 2].set(jnp.abs(jax.random.normal(k_b, (2,))) * cfg.bend)
    # Leaving the bowl, the hand goes up before it goes home (a pad must not drag the rim along);
    # carrying the toy, it arcs over the rim instead of sweeping the bowl along.
    bend = bend.at[:, 2].add(jnp.where(phase == PHASE["retreat"], 0.05, 0.0))
    bend = bend.at[:, 2].add(jnp.where(phase == PHASE["carry_toy"], cfg.carry_arc, 0.0))
    bend = jnp.where(BENDS[phase], bend, 0.0) * (jnp.arange(2) == busy)[:, None]
    f1 = jnp.full((2,), RELAXED).at[busy].set(FINGERS[phase])
    lift_R = jnp.where(phase == PHASE["lift_bowl"], anchor_R, x.lift_R)
    return x.replace(phase=phase, t0=es.t, dur=dur, p0=x.p_cmd, R0=x.R_cmd, p1=p1, R1=R1, bend=bend,
                     f0=x.f1, f1=f1, toy_hand=toy_hand, bowl_hand=bowl_hand, anchor_p=anchor_p,
                     anchor_c=anchor_c,
                     anchor_R=anchor_R, lift_R=lift_R, pour=pour, rng=rng)

  # ---- control ---------------------------------------------------------------------------------
  def init(self, es: EnvState, rng) -> HumanExpertState:
    env = self.env
    k0, k1 = jax.random.split(rng)
    p = env.rest_pos
    R = self.rest_R
    x = HumanExpertState(
        phase=jnp.int32(0), t0=es.t, dur=jnp.int32(1), p0=p, R0=R, p1=p, R1=R,
        bend=jnp.zeros((2, 3)), f0=jnp.full((2,), RELAXED), f1=jnp.full((2,), RELAXED), p_cmd=p,
        R_cmd=R, toy_hand=jnp.int32(1), bowl_hand=jnp.int32(1), anchor_p=p[1], anchor_R=R[1],
        anchor_c=es.data.xpos[env.bowl_body],
        lift_R=R[1], pour=jnp.float32(1.9),
        gaze=es.data.xpos[env.toy_body],
        head_phase=jax.random.uniform(k0, (5,), minval=0.0, maxval=2 * jnp.pi),
        rng=k1, cycles=jnp.int32(0))
    return self._next_phase(x, es, jnp.int32(0))

  def start(self, rng):
    """A new episode: (env state, expert state)."""
    k_env, k_expert = jax.random.split(rng)
    pos, quat = self.start_pose()
    s = self.env.reset(k_env, pos, quat)
    return s, self.init(s, k_expert)

  def start_pose(self):
    """(2, 3), (2, 4) hand positions and quaternions to reset the env with."""
    return self.env.rest_pos, geometry.mat_to_quat(self.rest_R)

  def act(self, x: HumanExpertState, es: EnvState):
    """One control step -> (new expert state, action dict for HumanEnv.step, T_world_upright
    (4, 4) of the head's RGB view at this step)."""
    env = self.env
    s = (es.t - x.t0 + 1).astype(jnp.float32) / x.dur.astype(jnp.float32)
    p, R, f = human_motion.segment_pose(x.p0, x.p1, x.R0, x.R1, x.bend, x.f0, x.f1, s)
    x = x.replace(p_cmd=p, R_cmd=R)
    head, x = self._head(x, es)
    elbow = human_motion.elbows(head)
    action = dict(pos=p, quat=geometry.mat_to_quat(R), finger=f, elbow=elbow)

    done = es.t + 1 - x.t0 >= x.dur
    nxt = x.phase + 1
    d = es.data
    # A toy that did not come up with the fingers is approached again.
    toy_z = d.xpos[env.toy_body][2]
    missed = (x.phase == PHASE["carry_toy"]) & (s > 0.4) & (toy_z < env.toy_rest_z[es.toy] + 0.02)
    # A toy that missed the bowl is picked again instead of pouring an empty bowl.
    in_bowl = bowl_task.toy_in_bowl(d.xpos[env.toy_body], d.xpos[env.bowl_body],
                                    d.xmat[env.bowl_body].reshape(3, 3), env.rim_radius[es.bowl],
                                    env.rim_z[es.bowl])
    # (Right after opening the toy is still falling: above the bowl's opening counts as in.)
    off = d.xpos[env.toy_body][:2] - d.xpos[env.bowl_body][:2]
    over_bowl = (jnp.linalg.norm(off) < env.rim_radius[es.bowl]) & (toy_z > d.xpos[env.bowl_body][2])
    missed_bowl = (x.phase == PHASE["drop_toy"]) & ~(in_bowl | over_bowl)
    restart = missed | (done & missed_bowl)
    nxt = jnp.where(restart, PHASE["reach_toy"], nxt)
    wrapped = nxt >= len(PHASES)
    nxt = jnp.where(wrapped, 0, nxt)
    x = x.replace(cycles=x.cycles + (done & wrapped).astype(jnp.int32))
    go = done | missed
    x_next = self._next_phase(x.replace(t0=es.t + 1), es.replace(t=es.t + 1), nxt)
    x = jax.tree.map(lambda a_, b_: jnp.where(go, a_, b_), x_next, x)
    return x, action, head

  def _head(self, x: HumanExpertState, es: EnvState):
    cfg = self.cfg
    t = es.t.astype(jnp.float32) * self.dt
    busy = jnp.where(MOVER[x.phase] == TOY_HAND, x.toy_hand, x.bowl_hand)
    target = cfg.gaze_lead * x.p1[busy] + (1 - cfg.gaze_lead) * x.p_cmd[busy]
    T, gaze = human_motion.head_pose(cfg, t, x.gaze, target, x.head_phase, self.dt)
    return T, x.replace(gaze=gaze)


episode = human_motion.episode  # (env, expert, rng, steps) -> (final env state, expert state)
