"""The simulated human folding the t-shirt (Laundry), both hands at once, about 4x faster than the
robot's teleoperator (sim/laundry_expert.py).

The same three stages (laundry_task.py) and the same grasp: each hand pinches its flap's knob with
the pads closing along the flap's fold line, so the knob turns between the pads while the hand
carries it along its arc about the hinge. The person overlaps what the robot does in turn:
  right hand  right sleeve, then the lower half's right hem corner;
  left hand   waits until the right hand starts folding, then the left sleeve, then its hem corner;
the lower half folds when both hands hold their hem corners (the first to get there waits), both
turning together. A sleeve (or the lower half) that does not lie folded after the hand has let go
is tried again, up to `retries` times. Then both hands go back to rest.

Per hand, the phases: above the knob, descend, pinch, fold (the arc), release, lift off (sleeve) or
retreat to rest (hem). Segments, head and gaze are sim/human_motion.py's: per-segment timing
jitter and a per-episode pace, bent transport paths, grasp noise and a random lean of the fingers
toward the fold line make every demonstration different; the gaze leads the busy hands.

Everything is a pure function of (expert state, env state), jit/vmap-able.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from egomimic_jax import geometry
from egomimic_jax.sim import garment, human_motion, human_scene, laundry_task
from egomimic_jax.sim.human_laundry_env import HumanLaundryEnv
from egomimic_jax.sim.laundry_env import LaundryState
from egomimic_jax.sim.robot_expert import _horizontal

CLOSED = human_scene.FINGER_CLOSED
KNOB_OPEN, RELAXED = 0.03, 0.04
# Pad box half sizes (human_scene._hand_body): along the fingers and out of the hand's back.
PAD_HALF_X, PAD_HALF_Z = 0.013, 0.011

# (name, base duration s, pad target)
PHASES = (
    ("wait", 0.3, RELAXED),
    ("sleeve_above", 0.45, KNOB_OPEN),
    ("sleeve_descend", 0.2, KNOB_OPEN),
    ("sleeve_pinch", 0.12, CLOSED),
    ("sleeve_fold", 0.7, CLOSED),
    ("sleeve_release", 0.1, RELAXED),
    ("sleeve_lift", 0.2, RELAXED),
    ("hem_above", 0.45, KNOB_OPEN),
    ("hem_descend", 0.2, KNOB_OPEN),
    ("hem_pinch", 0.12, CLOSED),
    ("hem_fold", 0.8, CLOSED),
    ("hem_release", 0.1, RELAXED),
    ("hem_retreat", 0.4, RELAXED),
    ("rest", 1e3, RELAXED),
)
PHASE = {n: i for i, (n, _, _) in enumerate(PHASES)}
DURATIONS = jnp.array([d for _, d, _ in PHASES])
PADS = jnp.array([f for _, _, f in PHASES])
# Each hand's flaps (garment.FLAPS index), hands in human_scene.SIDES order (left, right).
SLEEVE_FLAP = np.array([1, 0])
HEM_FLAP = np.array([3, 2])


@dataclasses.dataclass(frozen=True)
class HumanLaundryExpertConfig(human_motion.HumanMotionConfig):
  speed: float = 1.0
  pace: tuple[float, float] = (0.9, 1.1)
  pos_noise: float = 0.003  # m, horizontal grasp noise
  tilt: float = 0.25  # rad, lean of the fingers from vertical toward the fold line
  tilt_jitter: float = 0.1
  pad_clearance: float = 0.002  # m, lowest point of the pads above the table at the grasp
  above: float = 0.06  # m back along the fingers for the approach
  lift: float = 0.05  # m the hand backs off a folded sleeve
  land_margin: float = 0.03  # rad short of where the knob would touch the table again
  retries: int = 1


@struct.dataclass
class HumanLaundryExpertState:
  hands: human_motion.Hands
  grasp_p: jax.Array  # (2, 3) pinch point of each hand's grasp, world
  grasp_R: jax.Array  # (2, 3, 3)
  tries: jax.Array  # (2, 2) int32 attempts per hand at its sleeve and its hem
  gaze: jax.Array  # (3,) filtered gaze point, world
  head_phase: jax.Array  # (5,)
  pace: jax.Array  # () the person's speed factor this episode
  rng: jax.Array


class HumanLaundryExpert:
  def __init__(self, env: HumanLaundryEnv,
               cfg: HumanLaundryExpertConfig = HumanLaundryExpertConfig()):
    self.env, self.cfg = env, cfg
    self.dt = 1.0 / env.cfg.control_hz
    self.rest_R = jnp.tile(jnp.asarray(human_scene.rest_rot(), jnp.float32), (2, 1, 1))
    self.local_axis = jnp.asarray([env.shirt.hinge(f)[1] for f in garment.FLAPS], jnp.float32)

  # ---- geometry --------------------------------------------------------------------------------
  def _hinge(self, es, flap):
    """(point on the hinge line (3,), unit axis (3,)) of flap `flap` (traced int), world."""
    d = es.data
    body = jnp.asarray(self.env.panel_body[1:])[flap]
    return d.xpos[body], d.xmat[body] @ self.local_axis[flap]

  def _knob_r0(self, es, flap):
    """The knob's offset (3,) from its flap's hinge line, perpendicular to it; the axis (3,)."""
    knob = es.data.geom_xpos[jnp.asarray(self.env.knob_geom)[flap]]
    c, axis = self._hinge(es, flap)
    r0 = knob - c
    return r0 - jnp.dot(r0, axis) * axis, axis

  def _grasp(self, es, flap, rng):
    """Pinch point (3,) and hand orientation (3, 3) on flap `flap`'s knob: fingers down, leaning
    toward the fold line, pads closing along it, the back of the hand away from it; the pads'
    lowest corner `pad_clearance` above the table."""
    cfg = self.cfg
    k_t, k_n = jax.random.split(rng)
    knob = es.data.geom_xpos[jnp.asarray(self.env.knob_geom)[flap]]
    r0, axis = self._knob_r0(es, flap)
    toward = _horizontal(-r0)
    tilt = cfg.tilt + jax.random.uniform(k_t, (), minval=-cfg.tilt_jitter, maxval=cfg.tilt_jitter)
    c, s = jnp.cos(tilt), jnp.sin(tilt)
    x = c * jnp.array([0.0, 0.0, -1.0]) + s * toward
    y = jnp.where(jnp.dot(jnp.cross(x, axis), toward) < 0, axis, -axis)
    R = human_motion.frame(x, y)
    # Back along the fingers until the pads clear the table; the knob stays between the pads.
    lowest = PAD_HALF_X * c + PAD_HALF_Z * s
    back = jnp.clip((cfg.pad_clearance + lowest - knob[2]) / c, 0.0, PAD_HALF_X - 0.002)
    noise = jax.random.uniform(k_n, (3,), minval=-cfg.pos_noise, maxval=cfg.pos_noise).at[2].set(0)
    return knob - back * x + noise, R

  def _fold_angle(self, es, flap):
    """Rad the fold turns: short of where the knob comes back down to its height (as the
    robot's teleoperator folds)."""
    r0, _ = self._knob_r0(es, flap)
    c, _ = self._hinge(es, flap)
    knob = es.data.geom_xpos[jnp.asarray(self.env.knob_geom)[flap]]
    h = knob[2] - c[2]
    return jnp.pi - 2 * jnp.arctan2(h, jnp.linalg.norm(r0.at[2].set(0.0))) - self.cfg.land_margin

  def _folded(self, es):
    """(4,) bool: each flap lies folded over (laundry_task.folded_over)."""
    d = es.data
    return laundry_task.folded_over(self.env.cfg.task, d.geom_xpos[self.env.panel_geom],
                                    d.geom_xmat[self.env.panel_geom])

  # ---- phases ----------------------------------------------------------------------------------
  def _begin(self, x: HumanLaundryExpertState, es: LaundryState, which, phase):
    """Segments of `phase` (2,) for the hands where which (2,) from step es.t."""
    cfg, env = self.cfg, self.env
    rng, k_g, k_d, k_b, k_s = jax.random.split(x.rng, 5)
    hems = phase >= PHASE["hem_above"]
    flap = jnp.where(hems, jnp.asarray(HEM_FLAP), jnp.asarray(SLEEVE_FLAP))
    g_p, g_R = jax.vmap(self._grasp, in_axes=(None, 0, 0))(es, flap, jax.random.split(k_g, 2))
    planning = (phase == PHASE["sleeve_above"]) | (phase == PHASE["hem_above"])
    grasp_p = jnp.where(planning[:, None], g_p, x.grasp_p)
    grasp_R = jnp.where(planning[:, None, None], g_R, x.grasp_R)
    h = x.hands
    up = jnp.array([0.0, 0.0, 1.0])
    rest = env.rest_pos + jax.random.normal(k_s, (2, 3)) * 0.008
    fingers = grasp_R[:, :, 0]
    p1 = jnp.select(
        [planning[:, None],
         ((phase == PHASE["sleeve_descend"]) | (phase == PHASE["hem_descend"]))[:, None],
         (phase == PHASE["sleeve_lift"])[:, None],
         ((phase == PHASE["wait"]) | (phase == PHASE["hem_retreat"])
          | (phase == PHASE["rest"]))[:, None]],
        [grasp_p - cfg.above * fingers, grasp_p, h.p_cmd - cfg.lift * fingers + 0.02 * up, rest],
        h.p_cmd)
    to_rest = (phase == PHASE["wait"]) | (phase == PHASE["hem_retreat"]) | (phase == PHASE["rest"])
    R1 = jnp.where(to_rest[:, None, None], self.rest_R,
                   jnp.where(planning[:, None, None], grasp_R, h.R_cmd))
    # The fold: the pinch point carried with the knob along its arc about the hinge.
    folding = (phase == PHASE["sleeve_fold"]) | (phase == PHASE["hem_fold"])
    r0, axis = jax.vmap(self._knob_r0, in_axes=(None, 0))(es, flap)
    ang = jax.vmap(self._fold_angle, in_axes=(None, 0))(es, flap)
    arc_r0 = jnp.where(folding[:, None], r0, 0.0)
    transport = planning | (phase == PHASE["hem_retreat"])
    bend = human_motion.transport_bend(cfg, k_b, lift=0.0)
    bend = bend.at[:, 2].add(jnp.where(phase == PHASE["hem_retreat"], 0.05, 0.0))
    bend = jnp.where(transport[:, None], bend, 0.0)
    dur = human_motion.durations(cfg, k_d, DURATIONS[phase], x.pace, self.dt)
    # Both hands fold the lower half together: one duration.
    dur = jnp.where(phase == PHASE["hem_fold"], dur[1], dur)
    tries = x.tries.at[:, 0].add((which & (phase == PHASE["sleeve_above"])).astype(jnp.int32))
    tries = tries.at[:, 1].add((which & (phase == PHASE["hem_above"])).astype(jnp.int32))
    hands = h.begin(which, es.t, phase, p1, R1, PADS[phase], dur, bend=bend, arc_axis=axis,
                    arc_r0=arc_r0, arc_ang=jnp.where(folding, ang, 0.0))
    pick = lambda a, b: jnp.where(which.reshape((2,) + (1,) * (a.ndim - 1)), a, b)
    return x.replace(hands=hands, grasp_p=pick(grasp_p, x.grasp_p),
                     grasp_R=pick(grasp_R, x.grasp_R), tries=tries, rng=rng)

  # ---- public API ------------------------------------------------------------------------------
  def init(self, es: LaundryState, rng) -> HumanLaundryExpertState:
    env = self.env
    k0, k1, k2 = jax.random.split(rng, 3)
    hands = human_motion.Hands.at_rest(env.rest_pos, self.rest_R, jnp.full((2,), RELAXED), es.t,
                                       jnp.array([PHASE["wait"], PHASE["sleeve_above"]]))
    x = HumanLaundryExpertState(
        hands=hands, grasp_p=env.rest_pos, grasp_R=self.rest_R,
        tries=jnp.zeros((2, 2), jnp.int32), gaze=es.data.xpos[env.panel_body[0]],
        head_phase=jax.random.uniform(k0, (5,), minval=0.0, maxval=2 * jnp.pi),
        pace=jax.random.uniform(k1, (), minval=self.cfg.pace[0], maxval=self.cfg.pace[1]), rng=k2)
    return self._begin(x, es, jnp.array([True, True]), hands.phase)

  def start(self, rng):
    """A new episode: (env state, expert state)."""
    k_env, k_expert = jax.random.split(rng)
    es = self.env.reset(k_env)
    return es, self.init(es, k_expert)

  def act(self, x: HumanLaundryExpertState, es: LaundryState):
    """One control step -> (new expert state, action dict for the env's step, T_world_upright
    (4, 4) of the head's RGB view)."""
    cfg = self.cfg
    hands, p, R, f = x.hands.command(es.t)
    x = x.replace(hands=hands)
    head, x = self._head(x, es)
    action = dict(pos=p, quat=geometry.mat_to_quat(R), finger=f, elbow=human_motion.elbows(head))

    ph = hands.phase
    done = hands.progress(es.t) >= 1.0
    folded = self._folded(es)
    # The left hand starts when the right one starts folding its sleeve.
    done = jnp.where(ph == PHASE["wait"], ph[1] >= PHASE["sleeve_fold"], done)
    # The lower half folds once both hands hold their hem corners.
    ready = (ph == PHASE["hem_pinch"]) & done
    done = jnp.where(ph == PHASE["hem_pinch"], jnp.all(ready), done)
    nxt = ph + 1
    sleeve_ok = folded[jnp.asarray(SLEEVE_FLAP)]
    hem_ok = folded[2] & folded[3]
    nxt = jnp.where((ph == PHASE["sleeve_lift"]) & ~sleeve_ok & (x.tries[:, 0] <= cfg.retries),
                    PHASE["sleeve_above"], nxt)
    retry_hem = ~hem_ok & (x.tries[:, 1] <= cfg.retries)
    nxt = jnp.where(ph == PHASE["hem_retreat"], jnp.where(retry_hem, PHASE["hem_above"],
                                                           PHASE["rest"]), nxt)
    # A hand at rest goes back for its hem corner while the other one tries the lower half again.
    back = (ph == PHASE["rest"]) & retry_hem & (ph[::-1] == PHASE["hem_above"])
    done = done | back
    nxt = jnp.where(ph == PHASE["rest"], jnp.where(back, PHASE["hem_above"], PHASE["rest"]), nxt)
    x_next = self._begin(x, es.replace(t=es.t + 1), done, nxt)
    return x_next, action, head

  def _head(self, x: HumanLaundryExpertState, es: LaundryState):
    cfg, h = self.cfg, x.hands
    busy = (h.phase != PHASE["wait"]) & (h.phase != PHASE["rest"])
    t = es.t.astype(jnp.float32) * self.dt
    T, gaze = human_motion.head_toward_busy_hands(cfg, h, busy, t, x.gaze, x.head_phase, self.dt)
    return T, x.replace(gaze=gaze)


episode = human_motion.episode  # (env, expert, rng, steps) -> (final env state, expert state)
