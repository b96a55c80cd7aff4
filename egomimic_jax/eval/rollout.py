"""Policy-in-the-loop rollouts: E environments for each of P policies of one spec, one program.

Any of the three task worlds (sim/worlds.py: the env config's type picks bowl, laundry or
groceries); the task's per-episode metrics are read from its state inside the program at the end
(eval/tasks.py).

Receding horizon, as the paper deploys the policy: every `infer_every_s` (1 s) the cameras are
rendered at the policy's image sizes, its visual mode is drawn, proprio is normalized with the
policy's own statistics, and the policy predicts a joint chunk (4 s at 25 Hz for chunk 100);
the control loop executes its first `execute_s` (1 s) at the 50 Hz control rate, each step's target
linearly interpolated between the chunk's steps (chunk step k lies `policies.chunk_offsets` control
steps ahead). With `ensemble`, each step's target is instead a weighted mean over every buffered
chunk still within its first `execute_s` (ACT's temporal ensembling: the i-th oldest gets weight
exp(-ensemble_k i)); that only differs when inference runs more often than execute_s.

Layout of one program (jit; physics, rendering, masking, the networks and the task metrics all in
it): state arrays are (P, E, ...): policies stacked on the first axis (physics vmapped over it, the
networks run one policy after another by default: RolloutConfig.policy_batching), environments on
the second, which is sharded over the mesh's 'data' axis, so the same program runs
on one CPU, one GPU or all GPUs of a host (E a multiple of the device count; `evaluate` pads).
Every policy of the program starts from the same E conditions (a paired comparison).

Policies whose specs differ (architecture, image size, visual mode, chunk length) cannot share one
vmap: `evaluate` runs one program per group of equal specs (policies.group), one after another.
Equal specs share the compiled program across calls of a process (`program` is cached).

Time: `reset_fn` resets the conditions (one compilation for every program of an env config),
`init` copies them for every policy, then `segment` advances `segment_s` of simulated time per
call (carry donated), so a caller can show progress and a long episode never is one huge
dispatch. Each inference period is, by default (RolloutConfig.programs), two compiled programs
dispatched back to back without waiting: `infer` (cameras, visual mode, networks, chunk buffers)
and `advance` (the period's control steps); "fused" compiles a whole segment as one. With
video_episodes V, the first V environments of every policy also record the video camera every
`video_every` control steps, the policy's input image and its predicted chunk at every inference
(eval/video.py draws them). A physical blow-up freezes its environment
(sim/env.py) and is reported with the results.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax.sharding import NamedSharding, PartitionSpec as P

from egomimic_jax import cpu_runtime, repeatable
from egomimic_jax.eval import conditions as cond_lib
from egomimic_jax.eval import env_map, observation, policies, tasks
from egomimic_jax.sim import cameras
from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import worlds
from egomimic_jax.train import sharding


PROGRAMS = ("split", "fused")


@dataclasses.dataclass(frozen=True)
class RolloutConfig:
  infer_every_s: float = 1.0  # 1 Hz inference
  execute_s: float = 1.0  # of each chunk (>= infer_every_s)
  ensemble: bool = False
  ensemble_k: float = 0.01
  segment_s: float = 5.0  # simulated seconds per dispatched call (progress granularity)
  video_episodes: int = 0  # the first V episodes of every policy record a video
  video_every: int = 5  # control steps per video frame (10 fps at 50 Hz)
  video_hw: tuple = (240, 320)
  # Environments whose cameras are rendered at once per device (eval/env_map.py; 0: all at once).
  # 8: the evaluation's H200 figures were taken so, and on an H100 the collection's program with
  # 32 sim-default head frames per map step did not compile in 60 s, with 8 in 3.8 s.
  render_chunk: int = 8
  # How the P policies' networks run in the program (policies.predict_stacked): "map" one after
  # another, "vmap" all at once (grouped convolutions).
  policy_batching: str = "map"
  # How a segment's inference periods are compiled: "split" as two programs per period, dispatched
  # one after the other (cameras, visual mode and networks; then the control steps), "fused" as
  # one program for the whole segment. Both compute the same; split compiles the two halves apart
  # (each its own entry of JAX's compile cache, each compile timed by bench_eval).
  programs: str = "split"
  # XLA's deterministic ops in every program (egomimic_jax/repeatable.py), so that on a GPU an
  # evaluation run twice gives the same episodes, as they made a collection; no effect on the CPU.
  deterministic: bool = True

  def __post_init__(self):
    object.__setattr__(self, "video_hw", tuple(int(x) for x in self.video_hw))
    if self.policy_batching not in policies.POLICY_BATCHING:
      raise ValueError(f"RolloutConfig.policy_batching={self.policy_batching!r}: expected one of "
                       f"{policies.POLICY_BATCHING}")
    if self.programs not in PROGRAMS:
      raise ValueError(f"RolloutConfig.programs={self.programs!r}: expected one of {PROGRAMS}")


@dataclasses.dataclass(frozen=True)
class Timing:
  """RolloutConfig in control steps for one env config and chunk length."""
  infer_steps: int
  execute_steps: int
  buffer: int  # chunks kept for ensembling
  infers: int  # inferences per episode
  segment_infers: int  # inferences per dispatched call
  frame_block: int  # control steps between recorded frames

  @property
  def segments(self) -> int:
    return self.infers // self.segment_infers


def _steps(seconds: float, hz: float, field: str) -> int:
  n = seconds * hz
  if n < 1 or abs(n - round(n)) > 1e-6:
    raise ValueError(f"RolloutConfig.{field}={seconds} s is not a positive whole number of "
                     f"{hz:g} Hz control steps")
  return int(round(n))


def timing(rcfg: RolloutConfig, env_cfg: env_lib.EnvConfig, chunk: int) -> Timing:
  hz = env_cfg.control_hz
  infer = _steps(rcfg.infer_every_s, hz, "infer_every_s")
  execute = _steps(rcfg.execute_s, hz, "execute_s")
  if execute < infer:
    raise ValueError(f"RolloutConfig: execute_s={rcfg.execute_s} is shorter than infer_every_s="
                     f"{rcfg.infer_every_s}: the steps in between would have no action")
  if env_cfg.episode_steps % infer:
    raise ValueError(f"EnvConfig.episode_s={env_cfg.episode_s} is not a multiple of "
                     f"infer_every_s={rcfg.infer_every_s}")
  horizon = int(policies.chunk_offsets(chunk)[-1]) + 1
  if execute > horizon and chunk > 1:
    raise ValueError(f"RolloutConfig.execute_s={rcfg.execute_s}: a chunk of {chunk} steps reaches "
                     f"{horizon} control steps ahead")
  infers = env_cfg.episode_steps // infer
  want = max(1, int(round(rcfg.segment_s / rcfg.infer_every_s)))
  seg = max(d for d in range(1, infers + 1) if infers % d == 0 and d <= want)
  block = infer
  if rcfg.video_episodes:
    if infer % rcfg.video_every:
      raise ValueError(f"RolloutConfig.video_every={rcfg.video_every} must divide the {infer} "
                       "control steps between inferences")
    block = rcfg.video_every
  return Timing(infer, execute, math.ceil(execute / infer), infers, seg, block)


def interpolate(chunk, offsets, d):
  """The target `d` control steps after the observation: chunk (C, 14) at offsets (C,) steps,
  linear in between, held past the last step. -> (14,)."""
  if chunk.shape[0] == 1:
    return chunk[0]
  off = jnp.asarray(offsets)
  i = jnp.clip(jnp.searchsorted(off, d, side="right") - 1, 0, len(offsets) - 2)
  lo, hi = off[i], off[i + 1]
  alpha = jnp.clip((d - lo).astype(jnp.float32) / (hi - lo).astype(jnp.float32), 0.0, 1.0)
  return chunk[i] + alpha * (chunk[i + 1] - chunk[i])


def buffered_action(chunks, t0, valid, t, offsets, execute_steps: int, ensemble: bool = False,
                    k: float = 0.01):
  """One environment's target at control step t (()) from its chunk buffer: chunks (K, C, 14)
  oldest first, predicted at steps t0 (K,), valid (K,) -> (14,). Without ensembling the newest
  chunk's; with it the mean over chunks with 0 <= t - t0 < execute_steps, the i-th oldest
  weighted exp(-k i)."""
  d = t - t0
  a = jax.vmap(lambda c, dd: interpolate(c, offsets, dd))(chunks, d)  # (K, 14)
  if not ensemble:
    return a[-1]
  use = valid & (d >= 0) & (d < execute_steps)
  rank = jnp.cumsum(use) - 1
  w = jnp.where(use, jnp.exp(-k * rank), 0.0)
  return jnp.sum(w[:, None] * a, 0) / jnp.maximum(jnp.sum(w), 1e-12)


@struct.dataclass
class Carry:
  """state (P, E) the task's env state; chunks (P, E, K, C, 14) the last K predictions, oldest
  first; t0 (P, E, K) int32 control step each was predicted at; valid (P, E, K) bool; episode (E,)
  int32 the index of each environment's condition; expert (P, E) the scripted teleoperator's state
  (replay programs only, else None)."""
  state: Any
  chunks: jax.Array
  t0: jax.Array
  valid: jax.Array
  episode: jax.Array
  expert: Any = None


class Program:
  """The compiled rollout of one spec (module docstring). `reset(keys, layouts)` -> (E,) states;
  `init(params, states, episode, keys)` -> Carry; `segment(params, carry)` -> (carry, record),
  through the jitted `infer` and `advance` (or `fused`); `metrics(carry)` -> dict.

  A replay program (spec.kind "replay") also carries the scripted teleoperator: a policy whose
  params say closed_loop acts through it at every control step instead of through chunks, and the
  program records every executed target, so the expert's streams and their replays come from one
  compilation (eval/replay.py)."""

  def __init__(self, env: env_lib.BowlEnv, spec: policies.PolicySpec, rcfg: RolloutConfig,
               mesh=None):
    self.env, self.spec, self.rcfg = env, spec, rcfg
    self.mesh = sharding.make_mesh() if mesh is None else mesh
    self.timing = timing(rcfg, env.cfg, spec.chunk)
    self.offsets = policies.chunk_offsets(spec.chunk)
    self.sensors = observation.Sensors(env, spec)
    self.expert = worlds.make_expert(env) if spec.kind == "replay" else None
    self.video_rig = (cameras.CameraRig.build(env.mj_model, rcfg.video_hw, (8, 8))
                      if rcfg.video_episodes else None)
    det = rcfg.deterministic
    self.reset = reset_fn(env.cfg, self.mesh, det)
    self.init = repeatable.jit(self._init, det)
    self.infer = repeatable.jit(self._infer, det, donate_argnums=1)
    self.advance = repeatable.jit(self._advance, det, donate_argnums=1)
    self.fused = (repeatable.jit(self._segment, det, donate_argnums=1)
                  if rcfg.programs == "fused" else None)
    self.metrics = repeatable.jit(self._metrics, det)

  @property
  def devices(self) -> int:
    return self.mesh.devices.size

  def _constrain(self, tree):
    """(P, E, ...) leaves: E on the data axis; (E,) leaves likewise."""
    def one(x):
      spec = P(sharding.DATA_AXIS) if x.ndim == 1 else P(None, sharding.DATA_AXIS)
      return jax.lax.with_sharding_constraint(x, NamedSharding(self.mesh, spec))
    return jax.tree.map(one, tree)

  def _constrain_blocks(self, tree):
    """(m, P, D, c, ...) blocks of env_map.map_envs: D on the data axis."""
    spec = NamedSharding(self.mesh, P(None, None, sharding.DATA_AXIS))
    return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, spec), tree)

  def _init(self, params, states, episode, keys) -> Carry:
    """states: (E,) reset EnvStates (`reset_fn`) of the conditions' keys (E,) -> every policy's
    copy, empty chunk buffers (and the teleoperator, seeded with fold_in(key, 1))."""
    n_pol = jax.tree.leaves(params)[0].shape[0]
    per_policy = lambda t: jax.tree.map(lambda x: jnp.broadcast_to(x[None], (n_pol,) + x.shape), t)
    expert = None
    if self.expert is not None:
      ks = jax.vmap(lambda k: jax.random.fold_in(k, 1))(keys)
      expert = per_policy(jax.vmap(self.expert.init)(states, ks))
    E, K, C = episode.shape[0], self.timing.buffer, self.spec.chunk
    carry = Carry(state=per_policy(states), chunks=jnp.zeros((n_pol, E, K, C, 14), jnp.float32),
                  t0=jnp.zeros((n_pol, E, K), jnp.int32), valid=jnp.zeros((n_pol, E, K), bool),
                  episode=episode.astype(jnp.int32), expert=expert)
    return self._constrain(carry)

  def _action(self, chunks, t0, valid, t):
    return buffered_action(chunks, t0, valid, t, self.offsets, self.timing.execute_steps,
                           self.rcfg.ensemble, self.rcfg.ensemble_k)

  def _observe(self, carry: Carry) -> dict:
    obs = env_map.map_envs(self.sensors, carry.state, self.rcfg.render_chunk, self.devices,
                           self._constrain_blocks)
    obs["t"] = carry.state.t
    obs["episode"] = jnp.broadcast_to(carry.episode[None], carry.state.t.shape)
    return obs

  def _infer(self, params, c: Carry):
    """The first half of an inference period: cameras, visual mode and every policy's chunk,
    pushed into the buffers. -> (carry, record: chunk, t, input with video, else {})."""
    V = self.rcfg.video_episodes
    obs = self._observe(c)
    chunk = policies.predict_stacked(self.spec, params, obs, self.rcfg.policy_batching)
    t = c.state.t[..., None]
    c = c.replace(chunks=jnp.concatenate([c.chunks[:, :, 1:], chunk[:, :, None]], 2),
                  t0=jnp.concatenate([c.t0[:, :, 1:], t], 2),
                  valid=jnp.concatenate([c.valid[:, :, 1:], jnp.ones_like(t, bool)], 2))
    rec = {}
    if V:
      rec.update(chunk=chunk[:, :V], t=c.state.t[:, :V])
      if "images" in obs:
        rec["input"] = obs["images"]["head"][:, :V]
    return self._constrain(c), rec

  def _advance(self, params, c: Carry):
    """The second half: the period's control steps from the buffers (the teleoperator's in replay
    programs). -> (carry, record: frames with video, actions (infer_steps, P, E, 14) in replay
    programs, else {})."""
    tm, V = self.timing, self.rcfg.video_episodes
    step_all = jax.vmap(jax.vmap(self.env.step))
    act_all = jax.vmap(jax.vmap(self._action))

    def control(c: Carry, _):
      a = act_all(c.chunks, c.t0, c.valid, c.state.t)
      if self.expert is None:
        return c.replace(state=step_all(c.state, a)), None
      x, a_expert = jax.vmap(jax.vmap(self.expert.act))(c.expert, c.state)
      a = jnp.where(params["closed_loop"][:, None, None], a_expert, a)
      return c.replace(state=step_all(c.state, a), expert=x), a

    def block(c: Carry, _):
      rec = {}
      if V:
        sv = jax.tree.map(lambda x: x[:, :V], c.state)
        rgb = jax.vmap(jax.vmap(lambda s: self.video_rig.render_head(s)[0]))(sv)
        rec = dict(frame=rgb, points=sv.task.points, t=sv.t)
      c, actions = jax.lax.scan(control, c, None, length=tm.frame_block)
      if actions is not None:
        rec["actions"] = actions  # (frame_block, P, E, 14)
      return c, rec

    c, frames = jax.lax.scan(block, c, None, length=tm.infer_steps // tm.frame_block)
    rec = {}
    if "actions" in frames:  # (blocks, frame_block, P, E, 14) -> (infer_steps, P, E, 14)
      a = frames.pop("actions")
      rec["actions"] = a.reshape((-1,) + a.shape[2:])
    if V:
      rec["frames"] = frames
    return c, rec

  def _segment(self, params, carry: Carry):
    """segment_infers periods in one program (programs="fused")."""
    def period(c: Carry, _):
      c, rec = self._infer(params, c)
      c, more = self._advance(params, c)
      return c, {**rec, **more}

    return jax.lax.scan(period, carry, None, length=self.timing.segment_infers)

  def compile(self, params, carry: Carry) -> None:
    """Compiles the programs `segment` and `metrics` run on these arguments, without running them
    (into the persistent compilation cache when it is on)."""
    for f in ([self.fused] if self.fused is not None else [self.infer, self.advance]):
      f.lower(params, carry).compile()
    self.metrics.lower(carry).compile()

  def segment(self, params, carry: Carry, log: Callable[[str, float], None] | None = None):
    """Advances `segment_s` of simulated time (carry donated) -> (carry, record), the record's
    leaves with a leading (segment_infers,) axis, {} without video or replay. log(name, seconds),
    if given, is called after each dispatched program with its wall time, waiting for it (the
    first call of each includes its compile)."""
    def timed(name, f, *args):
      t = time.perf_counter()
      out = f(*args)
      if log is not None:
        jax.block_until_ready(out)
        log(name, time.perf_counter() - t)
      return out

    if self.fused is not None:
      return timed("segment", self.fused, params, carry)
    recs = []
    for _ in range(self.timing.segment_infers):
      carry, rec = timed("infer", self.infer, params, carry)
      carry, more = timed("advance", self.advance, params, carry)
      recs.append({**rec, **more})
    if not recs[0]:
      return carry, {}
    return carry, jax.tree.map(lambda *x: jnp.stack(x), *recs)

  def _metrics(self, carry: Carry) -> dict:
    """(P, E) per-episode metrics of the task (tasks.final_metrics)."""
    return tasks.final_metrics(self.env, carry.state)


@functools.lru_cache(maxsize=16)
def reset_fn(env_cfg: env_lib.EnvConfig, mesh, deterministic: bool = True):
  """jit(vmap(env.reset)) over (keys (E,), layouts (E, ...) the task's), E on the mesh's data
  axis. Keyed on the env config without its episode length, which resets do not read, so programs
  of different episode lengths (and the expert's rollouts, eval/replay.py) share one compilation;
  `deterministic` as RolloutConfig's."""
  env = worlds.make(dataclasses.replace(env_cfg, episode_s=type(env_cfg).episode_s))
  data = NamedSharding(mesh, P(sharding.DATA_AXIS))
  return repeatable.jit(jax.vmap(env.reset), deterministic, in_shardings=(data, data))


@functools.lru_cache(maxsize=16)
def program(env: env_lib.BowlEnv, spec: policies.PolicySpec, rcfg: RolloutConfig, mesh=None):
  """A Program, cached: repeated evaluations of one spec in a process compile once per shape."""
  return Program(env, spec, rcfg, mesh)


@dataclasses.dataclass
class PolicyResults:
  """One policy's episodes of one task, in condition order. points (N,) int; blowup (N,) bool;
  qpos (N, 14) final joints; labels (N,) conditions; videos: per recorded episode dict(episode,
  frames (F, h, w, 3) uint8, frame_points (F,), frame_t (F,), chunks (I, C, 14), infer_t (I,),
  inputs (I, H, W, 3) uint8 or None); actions (N, T, 14) every executed target (replay programs
  only, else None); task: "bowl", "laundry" or "groceries"; metrics: the task's other per-episode
  arrays (N, ...) of tasks.final_metrics (success, its flags and counts, and extras such as the
  bowl's final toy_pos, laundry's stage_t). Raw: reports apply the blow-up rule."""
  name: str
  meta: dict
  spec: policies.PolicySpec
  points: np.ndarray
  blowup: np.ndarray
  qpos: np.ndarray
  labels: tuple
  videos: list
  actions: np.ndarray | None = None
  task: str = "bowl"
  metrics: dict = dataclasses.field(default_factory=dict)


def _pad(n: int, multiple: int) -> int:
  return -(-n // multiple) * multiple


def _collect_video(recs: list, p: int, v: int, episode: int) -> dict:
  """Stacks segment records of policy p, recorded environment v."""
  frames = np.concatenate([r["frames"]["frame"][:, :, p, v].reshape((-1,) + r["frames"]["frame"]
                                                                    .shape[4:]) for r in recs])
  pts = np.concatenate([r["frames"]["points"][:, :, p, v].reshape(-1) for r in recs])
  ft = np.concatenate([r["frames"]["t"][:, :, p, v].reshape(-1) for r in recs])
  chunks = np.concatenate([r["chunk"][:, p, v] for r in recs])
  it = np.concatenate([r["t"][:, p, v] for r in recs])
  inputs = (np.concatenate([r["input"][:, p, v] for r in recs]) if "input" in recs[0] else None)
  return dict(episode=episode, frames=frames, frame_points=pts, frame_t=ft, chunks=chunks,
              infer_t=it, inputs=inputs)


def evaluate(env_cfg: env_lib.EnvConfig, pols: list, conds: cond_lib.Conditions,
             rcfg: RolloutConfig = RolloutConfig(), mesh=None, batch_envs: int | None = None,
             progress: Callable[[float], None] | None = None,
             compile_only: bool = False) -> tuple[list, dict]:
  """Every policy on every condition -> ([PolicyResults] in `pols` order, timing dict).

  compile_only: compile each group's programs for the first dispatch and return ([], timing)
  without running an episode: with the persistent compilation cache on, a later evaluation of
  policies of the same specs, counts and conditions loads them from it (experiments.sweep does
  this while its runs train).

  batch_envs: environments per policy per dispatch (default: all conditions at once; padded to a
  multiple of the device count). progress(k) is called with episodes finished (fractional).
  Timing: wall_s, per group compile-inclusive seconds, robot_s (simulated policy-seconds).
  """
  # A scene variant is drawn at reset only (table, wall and light live in the episode's state),
  # so every scene runs the episode program of the default one: evaluating the new scene after
  # the default compiles nothing more. Resets use the scene asked for.
  env = worlds.make(dataclasses.replace(env_cfg, scene_variant=type(env_cfg).scene_variant))
  task = worlds.task_of(env_cfg)
  N = len(conds)
  if rcfg.video_episodes > N:
    rcfg = dataclasses.replace(rcfg, video_episodes=N)
  out: list = [None] * len(pols)
  info = dict(groups=[], wall_s=0.0, robot_s=0.0)
  t_all = time.perf_counter()
  for spec, idx in policies.group(pols):
    prog = program(env, spec, rcfg, mesh)
    reset = reset_fn(env_cfg, prog.mesh, rcfg.deterministic)
    params = policies.stack([pols[i].params for i in idx])
    B = _pad(min(batch_envs or N, N), prog.devices)
    cpu_runtime.warn_large_batch(len(idx) * B, f"evaluate ({spec.kind}, {len(idx)} policies)")
    V = rcfg.video_episodes
    acc: dict = {}
    videos = [[] for _ in idx]
    actions = []  # per dispatch: (P, B_real, T, 14), replay programs only
    t_group = time.perf_counter()
    for start in range(0, N, B):
      ep = np.arange(start, start + B)
      real = ep < N
      ep = np.where(real, ep, N - 1)  # padding repeats the last condition; dropped below
      c = conds.take(ep)
      states = reset(c.keys, jnp.asarray(c.layouts))
      carry = prog.init(params, states, ep.astype(np.int32), c.keys)
      if compile_only:
        prog.compile(params, carry)
        break
      recs, acts = [], []
      for _ in range(prog.timing.segments):
        carry, rec = prog.segment(params, carry)
        if "actions" in rec:  # (segment_infers, infer_steps, P, E, 14)
          a = np.asarray(jax.device_get(rec.pop("actions")))
          acts.append(a.reshape((-1,) + a.shape[2:]))
        if rec and start == 0:
          recs.append(jax.device_get(rec))
        if progress is not None:
          progress(len(idx) * int(real.sum()) / prog.timing.segments)
      m = jax.device_get(prog.metrics(carry))
      for k, v in m.items():
        if k != "t":
          acc.setdefault(k, []).append(np.asarray(v)[:, real])
      if acts:
        actions.append(np.concatenate(acts).transpose(1, 2, 0, 3)[:, real])
      if recs:
        for j in range(len(idx)):
          videos[j] = [_collect_video(recs, j, v, int(ep[v]))
                       for v in range(min(V, int(real.sum())))]
    seconds = time.perf_counter() - t_group
    info["groups"].append(dict(kind=spec.kind, policies=[pols[i].name for i in idx],
                               envs_per_dispatch=B, devices=prog.devices, wall_s=seconds))
    if compile_only:
      continue
    for j, i in enumerate(idx):
      cat = {k: np.concatenate([a[j] for a in v]) for k, v in acc.items()}
      top = {k: cat.pop(k) for k in ("points", "blowup", "qpos")}
      out[i] = PolicyResults(name=pols[i].name, meta=pols[i].meta, spec=spec, labels=conds.labels,
                             videos=videos[j],
                             actions=np.concatenate([a[j] for a in actions]) if actions else None,
                             task=task, metrics=cat, **top)
  info["wall_s"] = time.perf_counter() - t_all
  if compile_only:
    return [], info
  info["robot_s"] = len(pols) * N * env_cfg.episode_s
  return out, info
