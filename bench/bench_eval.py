"""Evaluation throughput with vision policies in the loop: the batched MJX program vs one
environment at a time through MuJoCo's C engine (the way ACT and LeRobot evaluate).

  python bench/bench_eval.py --config=bowl.py:smoke --envs=4 --policies=2 --episode_s=4   # CPU
  python bench/bench_eval.py --config=bowl.py --envs=512 --policies=2 --episode_s=10 \
    --out=eval_bench.json                                            # E x P = 1024 on one GPU

Batched: `--policies` untrained policies of the config's method (same architecture, different
random weights, identity normalization) x `--envs` grid conditions in one rollout program
(egomimic_jax/eval/rollout.py): physics, the policy's cameras, its visual mode, inference at 1 Hz,
chunk execution at 50 Hz. The first episode includes compilation and is reported apart; a second,
whole episode is timed.

One at a time (`--cpu_episodes`, 0 to skip): the first policy on the first conditions, each episode
with MuJoCo C physics (mj_step, one thread) of the episode's toy and bowl templates from the same
reset state, MuJoCo's OpenGL renderer (MUJOCO_GL=egl) for the cameras, the same jitted overlay,
proprio and policy call for a batch of one on JAX's default device, and the same chunk
interpolation on the host. Colors are the templates' (no per-episode jitter): rendering cost is
the same. Two ways to render (`--baseline_render`):
  infer  the cameras only when the policy is called (1 Hz): the leanest loop, the conservative
         baseline;
  step   the cameras at every control step, as a gym-style environment returns its observation
         (ACT's simulated ALOHA tasks and LeRobot's gym environments render each step's images),
         the policy still called at 1 Hz on the latest frames.

The batched program runs the same episodes twice; the row says whether the two ended alike
(`repeat`: on a GPU they need not without XLA's deterministic ops, `--deterministic off`).

The one-at-a-time baselines run first (seconds), then the batched program (minutes of compile on
a GPU); the JSON is rewritten after each, so a run stopped early keeps what it reached.

Rates: robot-seconds per wall-second (simulated policy-time / wall time) and control steps per
second over every environment of every policy.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from egomimic_jax.eval import conditions, observation, policies, rollout  # noqa: E402
from egomimic_jax.sim import cameras, scene  # noqa: E402
from egomimic_jax.sim import env as env_lib  # noqa: E402
from egomimic_jax.train import sharding  # noqa: E402
from experiments import config_loading  # noqa: E402


def bench_batched(env, pols, conds, rcfg) -> dict:
  prog = rollout.program(env, pols[0].spec, rcfg, None)
  params = jax.device_put(policies.stack([p.params for p in pols]))
  E, P = len(conds), len(pols)
  ep = np.arange(E, dtype=np.int32)

  calls = {}  # per program: seconds of each call of the logged episode (the first compiles)

  def episode(log: bool = False):
    t = time.perf_counter()
    states = prog.reset(conds.keys, jnp.asarray(conds.layouts))
    carry = prog.init(params, states, ep, conds.keys)
    jax.block_until_ready(carry)
    if log:
      print(f"batched: reset and init {time.perf_counter() - t:.1f} s", flush=True)
    def timed(name, seconds):
      calls.setdefault(name, []).append(seconds)
      if len(calls[name]) == 1:
        print(f"batched: first {name} call {seconds:.1f} s (at {time.perf_counter() - t:.1f} s)",
              flush=True)

    for _ in range(prog.timing.segments):
      carry, _ = prog.segment(params, carry, timed if log else None)
      if log:
        jax.block_until_ready(carry)
        print(f"batched: segment done at {time.perf_counter() - t:.1f} s", flush=True)
    m = prog.metrics(carry)
    jax.block_until_ready(m)
    return jax.device_get(m)

  t0 = time.perf_counter()
  m_first = episode(log=True)
  first = time.perf_counter() - t0
  t0 = time.perf_counter()
  m = episode()
  wall = time.perf_counter() - t0
  steps = P * E * env.cfg.episode_steps
  return dict(engine="mjx batched", devices=prog.devices, envs=E, policies=P,
              episode_s=env.cfg.episode_s, render_chunk=rcfg.render_chunk,
              policy_batching=rcfg.policy_batching, programs=rcfg.programs,
              first_call_s={k: v[0] for k, v in calls.items()},
              later_call_s={k: float(np.mean(v[1:] or v)) for k, v in calls.items()},
              first_episode_s=first, wall_s=wall,
              robot_s_per_wall_s=P * E * env.cfg.episode_s / wall, env_steps_per_s=steps / wall,
              inferences_per_s=P * E * prog.timing.infers / wall,
              blowups=int(np.sum(m["blowup"])), repeat=repeat_check(m_first, m))


def repeat_check(a: dict, b: dict) -> dict:
  """Two runs of the same episodes (same conditions, parameters and executables) -> whether they
  ended alike: identical (every final metric equal), the largest final-qpos difference, the
  episodes whose points differ. With XLA's default GPU kernels they need not
  (egomimic_jax/repeatable.py)."""
  q = float(np.max(np.abs(np.asarray(a["qpos"], np.float64) - np.asarray(b["qpos"], np.float64)),
                   initial=0.0))
  same = all(np.array_equal(np.asarray(a[k]), np.asarray(b[k])) for k in a)
  return dict(identical=bool(same), final_qpos_max_abs=q,
              points_differ=int(np.sum(np.asarray(a["points"]) != np.asarray(b["points"]))))


class OneEnv:
  """One episode of one policy: MuJoCo C physics and OpenGL cameras, the policy on JAX's device."""

  def __init__(self, env, pol, rcfg):
    self.env, self.pol, self.spec = env, pol, pol.spec
    self.timing = rollout.timing(rcfg, env.cfg, self.spec.chunk)
    self.offsets = policies.chunk_offsets(self.spec.chunk)
    self.T, self.K = observation.calibration(env, self.spec.head_hw)
    spec = self.spec
    self.params = jax.device_put(pol.params)

    @jax.jit
    def infer(params, head, wrists, q14, t):
      obs = {"proprio": observation.proprio(q14, self.T)[None], "t": t[None],
             "episode": jnp.zeros((1,), jnp.int32)}
      img = observation.overlay(head, q14, self.T, self.K, spec.visual_mode)
      obs["images"] = {"head": img[None]}
      if spec.wrist_hw is not None:
        obs["images"].update(left_wrist=wrists[0][None], right_wrist=wrists[1][None])
      return policies.predict(spec, params, obs)[0]

    self.infer = infer

  def run(self, state: env_lib.EnvState, every_step: bool = False) -> tuple[float, dict]:
    """Simulates one episode from an MJX reset state -> wall seconds, seconds per part
    (physics: MuJoCo C steps; render: OpenGL frames; policy: the jitted overlay + policy call).
    every_step: render the cameras at every control step (a gym-style observation), not only
    when the policy is called."""
    env, spec = self.env, self.spec
    m = scene.bowl_model(int(state.toy), int(state.bowl))
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(state.data.qpos)
    d.ctrl[:] = np.asarray(state.ctrl)
    mujoco.mj_forward(m, d)
    head = mujoco.Renderer(m, *spec.head_hw)
    wrist = mujoco.Renderer(m, *spec.wrist_hw) if spec.wrist_hw else None
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    wrist_imgs = np.zeros((2, 8, 8, 3), np.uint8)
    n = self.timing.infer_steps
    parts = dict(physics=0.0, render=0.0, policy=0.0)
    t0 = time.perf_counter()
    for t in range(env.cfg.episode_steps):
      if every_step or t % n == 0:
        tr = time.perf_counter()
        head.update_scene(d, camera=cameras.HEAD)
        h_img = head.render()
        if wrist is not None:
          imgs = []
          for cam in cameras.WRISTS:
            wrist.update_scene(d, camera=cam)
            imgs.append(wrist.render())
          wrist_imgs = np.stack(imgs)
        parts["render"] += time.perf_counter() - tr
      if t % n == 0:
        tp = time.perf_counter()
        chunk = np.asarray(self.infer(self.params, h_img, wrist_imgs,
                                      d.qpos[env.qadr14].astype(np.float32), jnp.int32(t)))
        parts["policy"] += time.perf_counter() - tp
        # The next n targets at once (the batched program interpolates the same way).
        a = np.stack([np.interp(np.arange(n), self.offsets, chunk[:, j]) for j in range(14)], -1)
        ctrl = np.clip(np.concatenate([a[:, :7], a[:, 6:7], a[:, 7:], a[:, 13:14]], -1), lo, hi)
      d.ctrl[:] = ctrl[t % n]
      ts = time.perf_counter()
      for _ in range(env.substeps):
        mujoco.mj_step(m, d)
      parts["physics"] += time.perf_counter() - ts
    wall = time.perf_counter() - t0
    head.close()
    if wrist is not None:
      wrist.close()
    return wall, parts


BASELINE_RENDER = {"infer": "cameras when the policy is called",
                   "step": "cameras at every control step"}


def bench_one_at_a_time(env, pol, conds, rcfg, episodes: int, render: str = "infer") -> dict:
  one = OneEnv(env, pol, rcfg)
  every_step = render == "step"
  states = rollout.reset_fn(env.cfg, sharding.make_mesh())(conds.keys,
                                                                   jnp.asarray(conds.layouts))
  first = jax.tree.map(lambda x: x[0], states)
  t0 = time.perf_counter()
  one.run(first, every_step)  # compiles the policy call, warms the renderer
  warm = time.perf_counter() - t0
  runs = [one.run(jax.tree.map(lambda x, i=i: x[i], states), every_step)
          for i in range(episodes)]
  wall = float(np.sum([w for w, _ in runs]))
  parts = {f"{k}_s": float(np.sum([p[k] for _, p in runs])) for k in runs[0][1]}
  return dict(engine=f"mujoco-c + OpenGL, one env at a time, {BASELINE_RENDER[render]}",
              baseline_render=render, devices=1, envs=1, policies=1,
              episodes=episodes, episode_s=env.cfg.episode_s, first_episode_s=warm, wall_s=wall,
              robot_s_per_wall_s=episodes * env.cfg.episode_s / wall,
              env_steps_per_s=episodes * env.cfg.episode_steps / wall,
              inferences_per_s=episodes * one.timing.infers / wall, **parts)


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--config", default="bowl.py:smoke")
  p.add_argument("--method", default="", help="override the config's method")
  p.add_argument("--envs", type=int, default=4)
  p.add_argument("--policies", type=int, default=2)
  p.add_argument("--episode_s", type=float, default=4.0)
  p.add_argument("--cpu_episodes", type=int, default=1)
  p.add_argument("--render_chunk", type=int, default=8,
                 help="environments rendered at once per device (0: all)")
  p.add_argument("--policy_batching", default="map", choices=policies.POLICY_BATCHING,
                 help="the networks of the P policies one after another (map) or at once (vmap)")
  p.add_argument("--programs", default="split", choices=rollout.PROGRAMS,
                 help="each inference period as two programs (split) or a segment as one (fused)")
  p.add_argument("--deterministic", default="on", choices=("on", "off"),
                 help="XLA's deterministic ops in the batched programs (RolloutConfig; on since "
                 "2026-12-25, the GPU figures before were taken without)")
  p.add_argument("--baseline_render", default="infer,step",
                  help="one-at-a-time baselines to run, comma-separated: infer (cameras when the "
                  "policy is called), step (cameras at every control step, gym-style)")
  p.add_argument("--out", default="")
  a = p.parse_args(argv)
  renders = [r for r in a.baseline_render.split(",") if r]
  for r in renders:
    if r not in BASELINE_RENDER:
      p.error(f"--baseline_render: {r!r} is not one of {sorted(BASELINE_RENDER)}")
  config = config_loading.load(a.config)
  if a.method:
    config.method = a.method
  env = env_lib.make(env_lib.EnvConfig(episode_s=a.episode_s))
  rcfg = rollout.RolloutConfig(segment_s=a.episode_s, render_chunk=a.render_chunk,
                               policy_batching=a.policy_batching, programs=a.programs,
                               deterministic=a.deterministic == "on")
  pols = [policies.from_config(config, jax.random.key(i), name=f"init{i}")
          for i in range(a.policies)]
  conds = conditions.make(a.envs, seed=0)
  d = jax.devices()[0]
  meta = dict(device=f"{d.platform}:{getattr(d, 'device_kind', '')}", devices=jax.device_count(),
              host=platform.node(), jax=jax.__version__, mujoco=mujoco.__version__,
              date=time.strftime("%Y-%m-%d"), config=a.config, method=config.method,
              head_hw=list(pols[0].spec.head_hw), wrist_hw=list(pols[0].spec.wrist_hw or []),
              visual_mode=pols[0].spec.visual_mode, deterministic=rcfg.deterministic)
  rows = []

  def add(row):
    """Keeps a row and rewrites the JSON, so a run stopped later keeps the rows it reached."""
    rows.append(row)
    print(row, flush=True)
    meta["load_average"] = os.getloadavg()[0]
    batched = next((r for r in rows if "baseline_render" not in r), None)
    for r in rows if batched else []:
      if "baseline_render" in r:
        suffix = "" if r["baseline_render"] == "infer" else "_vs_" + r["baseline_render"]
        meta["speedup_robot_s" + suffix] = batched["robot_s_per_wall_s"] / r["robot_s_per_wall_s"]
    if a.out:
      tmp = Path(a.out + ".tmp")
      tmp.write_text(json.dumps(dict(meta=meta, rows=rows), indent=1))
      tmp.replace(a.out)

  # The baselines first: they take seconds, the batched program's compile minutes on a GPU, so a
  # run stopped during that compile still keeps them.
  for render in renders if a.cpu_episodes else []:
    try:
      add(bench_one_at_a_time(env, pols[0], conds, rcfg, a.cpu_episodes, render))
    except Exception as e:  # noqa: BLE001 (no GL: report the batched figure alone)
      print(f"one-at-a-time baseline ({render}) skipped: {type(e).__name__}: {e}", flush=True)
      break
  add(bench_batched(env, pols, conds, rcfg))
  print(f"\n{meta}\n{'engine':72s} {'E x P':>7s} {'robot-s/s':>10s} {'env-steps/s':>12s} "
        f"{'first ep s':>10s}")
  for r in rows:
    print(f"{r['engine']:72s} {r['envs'] * r['policies']:7d} {r['robot_s_per_wall_s']:10.2f} "
          f"{r['env_steps_per_s']:12.1f} {r['first_episode_s']:10.1f}")

if __name__ == "__main__":
  main()
