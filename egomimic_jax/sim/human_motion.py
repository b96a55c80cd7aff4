"""How the simulated person moves, whatever the task: hand segments and the head.

Hands: task-space minimum-jerk segments between waypoints (pinch-point position, hand orientation
slerped, pad offset), a segment's path bent through a via offset at its middle and, for folds and
swings, turned about a hinge (the pinch point carried by what a point at `arc_r0` from the hinge
line travels when turned by `arc_ang` about `arc_axis`). Each segment's duration is its base
duration scaled by the person's pace and a random per-segment factor, so no two demonstrations
move alike. `Hands` holds one segment per hand (left, right), each with its own start and length.

Head (the Aria glasses): the eye sits above the table's near edge, drifts a few cm (slow sinusoids
of random phase) and bobs; the gaze leads the hands (a low-pass filter toward a point between the
busy hand's next waypoint and where the hand is now). The pose is the upright view of the RGB
camera (sim/aria_camera.py).

Pure jnp functions, jit/vmap-able.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from egomimic_jax import geometry
from egomimic_jax.data import masking
from egomimic_jax.sim import aria_camera
from egomimic_jax.sim.robot_expert import _min_jerk, _slerp_R


@dataclasses.dataclass(frozen=True)
class HumanMotionConfig:
  """What every task's simulated person shares (task experts extend it)."""
  speed: float = 1.0  # >1 is faster
  pace: tuple[float, float] = (1.0, 1.0)  # per-episode speed factor range (the person's pace)
  timing_jitter: tuple[float, float] = (0.75, 1.3)  # duration factor range per segment
  bend: float = 0.03  # m, typical via offset of transport segments
  pos_noise: float = 0.005  # m, per waypoint
  # Head (upright RGB view): eye position, drift and bob amplitudes (m), gaze filter time (s).
  eye: tuple[float, float, float] = (-0.16, 0.0, 0.52)
  drift: float = 0.025
  bob: float = 0.006
  gaze_tau: float = 0.12
  gaze_lead: float = 0.6  # weight of the next waypoint against the hand's position


def segment_pose(p0, p1, R0, R1, bend, f0, f1, s):
  """Command at progress s () or (H,) of segments p0, p1, bend (H, 3), R0, R1 (H, 3, 3), pad
  offsets f0, f1 (H,) -> (p (H, 3), R (H, 3, 3), f (H,)). The pads reach their target at 2/3 of
  the segment (a hand closes faster than it moves)."""
  s = jnp.asarray(s)
  a = _min_jerk(s)
  via = jnp.sin(jnp.pi * jnp.clip(s, 0.0, 1.0))
  ac, vc = (a, via) if a.ndim == 0 else (a[:, None], via[:, None])
  p = p0 + ac * (p1 - p0) + vc * bend
  R = jax.vmap(_slerp_R, in_axes=(0, 0, None if a.ndim == 0 else 0))(R0, R1, a)
  f = f0 + jnp.clip(s * 1.5, 0.0, 1.0) * (f1 - f0)
  return p, R, f


def head_pose(cfg: HumanMotionConfig, t, gaze, target, head_phase, dt):
  """The head at time t () s: gaze (3,) filtered toward target (3,) world; head_phase (5,) the
  episode's random phases of drift and bob. -> (T_world_upright (4, 4), new gaze (3,))."""
  target = target.at[2].set(target[2] * 0.5)  # look at the work, not at the hand's back
  k = 1.0 - jnp.exp(-dt / cfg.gaze_tau)
  gaze = gaze + k * (target - gaze)
  ph = head_phase
  drift = cfg.drift * jnp.array([jnp.sin(2 * jnp.pi * 0.11 * t + ph[0]),
                                 jnp.sin(2 * jnp.pi * 0.17 * t + ph[1]),
                                 0.4 * jnp.sin(2 * jnp.pi * 0.13 * t + ph[2])])
  bob = cfg.bob * jnp.array([0.0, 0.5 * jnp.sin(2 * jnp.pi * 0.9 * t + ph[3]),
                             jnp.sin(2 * jnp.pi * 1.8 * t + ph[4])])
  eye = jnp.asarray(cfg.eye) + drift + bob
  # Half of the gaze's sideways turn is the head's own translation (people lean toward the work).
  eye = eye.at[1].add(0.25 * (gaze[1] - eye[1]))
  return aria_camera.look_at_upright(eye, gaze), gaze


def head_toward_busy_hands(cfg: HumanMotionConfig, hands, busy, t, gaze, head_phase, dt):
  """head_pose looking where the busy hands (busy (2,) bool) are heading: each hand's point
  gaze_lead of the way from its command to its waypoint, averaged over the busy hands (over both
  when neither is). hands: Hands. -> (T_world_upright (4, 4), new gaze (3,))."""
  busy = busy.astype(jnp.float32)
  lead = cfg.gaze_lead * hands.p1 + (1 - cfg.gaze_lead) * hands.p_cmd
  w = jnp.where(jnp.sum(busy) > 0, busy, jnp.ones(2))
  target = jnp.sum(w[:, None] * lead, 0) / jnp.sum(w)
  return head_pose(cfg, t, gaze, target, head_phase, dt)


def elbows(T_up):
  """(2, 3) elbow guesses (left, right) for the head's upright view T_up (4, 4)."""
  return jnp.stack([masking.elbow_guess(T_up[:3, 3], T_up[:3, 0], i) for i in range(2)])


@struct.dataclass
class Hands:
  """One segment per hand (leading axis 2: left, right), world frame."""
  phase: jax.Array  # (2,) int32, the task's phase of each hand
  t0: jax.Array  # (2,) int32 control step the segment began
  dur: jax.Array  # (2,) int32 steps
  p0: jax.Array  # (2, 3) pinch point at the segment's start (the last command)
  p1: jax.Array  # (2, 3) waypoint (a pure arc keeps p1 = p0)
  R0: jax.Array  # (2, 3, 3)
  R1: jax.Array
  bend: jax.Array  # (2, 3) via offset at the segment's middle
  f0: jax.Array  # (2,) pad offsets, m
  f1: jax.Array
  arc_axis: jax.Array  # (2, 3) unit hinge axis of an arc segment
  arc_r0: jax.Array  # (2, 3) the carried point's offset from the hinge line (0: no arc)
  arc_ang: jax.Array  # (2,) rad the arc turns
  p_cmd: jax.Array  # (2, 3) last commands
  R_cmd: jax.Array  # (2, 3, 3)
  f_cmd: jax.Array  # (2,)

  @classmethod
  def at_rest(cls, p, R, f, t, phase):
    """Both hands holding p (2, 3), R (2, 3, 3), f (2,) from step t () in phases (2,)."""
    z3 = jnp.zeros((2, 3))
    return cls(phase=jnp.asarray(phase, jnp.int32), t0=jnp.full((2,), t, jnp.int32),
               dur=jnp.ones((2,), jnp.int32), p0=p, p1=p, R0=R, R1=R, bend=z3, f0=f, f1=f,
               arc_axis=z3.at[:, 2].set(1.0), arc_r0=z3, arc_ang=jnp.zeros((2,)), p_cmd=p,
               R_cmd=R, f_cmd=f)

  def progress(self, t):
    """(2,) segment progress after control step t () (1 at the segment's last step)."""
    return (t - self.t0 + 1).astype(jnp.float32) / self.dur.astype(jnp.float32)

  def command(self, t):
    """The commands of control step t -> (Hands with p_cmd/R_cmd/f_cmd set, p (2, 3),
    R (2, 3, 3), f (2,))."""
    s = self.progress(t)
    p, R, f = segment_pose(self.p0, self.p1, self.R0, self.R1, self.bend, self.f0, self.f1, s)
    a = _min_jerk(s)
    turn = jax.vmap(geometry.axis_angle_to_mat)(self.arc_axis, a * self.arc_ang)
    p = p + jnp.einsum("hij,hj->hi", turn, self.arc_r0) - self.arc_r0
    return self.replace(p_cmd=p, R_cmd=R, f_cmd=f), p, R, f

  def begin(self, which, t, phase, p1, R1, f1, dur, bend=None, arc_axis=None, arc_r0=None,
            arc_ang=None):
    """New segments from step t for the hands where which (2,) bool: toward p1 (2, 3), R1, f1,
    lasting dur (2,) steps; an arc when arc_r0 is nonzero. Other hands keep theirs."""
    z3 = jnp.zeros((2, 3))
    new = self.replace(
        phase=jnp.asarray(phase, jnp.int32), t0=jnp.full((2,), t, jnp.int32),
        dur=jnp.maximum(1, dur).astype(jnp.int32), p0=self.p_cmd, p1=p1, R0=self.R_cmd, R1=R1,
        bend=z3 if bend is None else bend, f0=self.f_cmd, f1=f1,
        arc_axis=self.arc_axis if arc_axis is None else arc_axis,
        arc_r0=z3 if arc_r0 is None else arc_r0,
        arc_ang=jnp.zeros((2,)) if arc_ang is None else arc_ang)
    pick = lambda a, b: jnp.where(which.reshape((2,) + (1,) * (a.ndim - 1)), a, b)
    return jax.tree.map(pick, new, self)


def frame(x, y):
  """Rotation (3, 3) with columns x, y (orthonormalized), z = x cross y."""
  x = x / jnp.linalg.norm(x)
  y = y - jnp.dot(y, x) * x
  y = y / jnp.linalg.norm(y)
  return jnp.stack([x, y, jnp.cross(x, y)], -1)


def durations(cfg: HumanMotionConfig, rng, base, pace, dt):
  """Steps (2,) of segments with base durations base (2,) s at the episode's pace ()."""
  scale = jax.random.uniform(rng, (2,), minval=cfg.timing_jitter[0], maxval=cfg.timing_jitter[1])
  return jnp.maximum(1, jnp.round(base * scale / (cfg.speed * pace) / dt)).astype(jnp.int32)


def transport_bend(cfg: HumanMotionConfig, rng, lift=0.0):
  """(2, 3) via offsets of transport segments: sideways noise, upward bulge (+ lift m)."""
  k1, k2 = jax.random.split(rng)
  b = jax.random.normal(k1, (2, 3)) * cfg.bend * jnp.array([0.5, 0.5, 0.0])
  return b.at[:, 2].set(jnp.abs(jax.random.normal(k2, (2,))) * cfg.bend + lift)


def episode(env, expert, rng, steps: int):
  """One seeded episode of `steps` control steps of any task's simulated person (an expert with
  `start(rng) -> (env state, expert state)` and `act`) -> (final env state, expert state)."""
  del env  # the expert's own
  s, x = expert.start(rng)

  def body(c, _):
    s, x = c
    x, a, _ = expert.act(x, s)
    return (expert.env.step(s, a), x), None

  (s, x), _ = jax.lax.scan(body, (s, x), None, length=steps)
  return s, x
