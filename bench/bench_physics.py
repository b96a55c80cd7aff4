"""Physics throughput of the task scenes: MJX batched env steps vs MuJoCo's C engine on one core.

  python bench/bench_physics.py --batches=1,64,1024,4096 --steps=50 --out=physics.json
  python bench/bench_physics.py --scenes=bowl,laundry,groceries --batches=1,16 --out=physics.json

--scenes: bowl (toy and bowl, sim/env.py), laundry (the articulated shirt, sim/laundry_env.py) and/or
groceries (bag, flap and three packs, sim/groceries_env.py), side by side in one table.

A control step is `BowlEnv.step` (5 physics substeps of 4 ms at 50 Hz); physics steps/s counts
substeps x environments. Actions hold the arms near their home pose with a small random walk, so
the contact set is that of a resting scene (toy and bowl, or the flat shirt, on the table).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import groceries_env, laundry_env

SCENES = {"bowl": env_lib.make, "laundry": laundry_env.make, "groceries": groceries_env.make}


def _device_name():
  d = jax.devices()[0]
  return f"{d.platform}:{getattr(d, 'device_kind', '')}"


def bench_mjx(env, batch: int, steps: int) -> dict:
  reset = jax.jit(jax.vmap(env.reset))
  states = reset(jax.random.split(jax.random.key(0), batch))

  def rollout(states, rng):
    def body(s, k):
      a = env.home_q14 + 0.02 * jax.random.normal(k, (batch, 14))
      return jax.vmap(env.step)(s, a), None
    s, _ = jax.lax.scan(body, states, jax.random.split(rng, steps))
    return s

  run = jax.jit(rollout, donate_argnums=0)
  t0 = time.perf_counter()
  states = run(states, jax.random.key(1))
  jax.block_until_ready(states)
  compile_s = time.perf_counter() - t0
  times = []
  for i in range(3):
    t0 = time.perf_counter()
    states = run(states, jax.random.key(2 + i))
    jax.block_until_ready(states)
    times.append(time.perf_counter() - t0)
  dt = float(np.median(times))
  ctrl_sps = batch * steps / dt
  return dict(engine="mjx", batch=batch, control_steps_per_s=ctrl_sps,
              physics_steps_per_s=ctrl_sps * env.substeps, compile_s=compile_s,
              blowups=int(jnp.sum(states.blowup)))


def bench_c(env, seconds: float = 3.0) -> dict:
  m = env.mj_model
  d = mujoco.MjData(m)
  mujoco.mj_resetData(m, d)
  d.qpos[env.qadr14] = np.asarray(env.home_q14)
  d.ctrl[:] = np.asarray(env.action_to_ctrl(env.home_q14))
  n, t0 = 0, time.perf_counter()
  while time.perf_counter() - t0 < seconds:
    for _ in range(100):
      mujoco.mj_step(m, d)
    n += 100
  sps = n / (time.perf_counter() - t0)
  return dict(engine="mujoco-c (1 thread)", batch=1, physics_steps_per_s=sps,
              control_steps_per_s=sps / env.substeps)


def main():
  p = argparse.ArgumentParser()
  p.add_argument("--batches", default="1,64,1024,4096")
  p.add_argument("--steps", type=int, default=50, help="control steps per timed call")
  p.add_argument("--scenes", default="bowl", help="comma-separated: bowl, laundry, groceries")
  p.add_argument("--out", default="")
  args = p.parse_args()
  rows, ncon = [], {}
  for name in args.scenes.split(","):
    if name not in SCENES:
      raise SystemExit(f"--scenes: unknown scene {name!r}; expected some of {sorted(SCENES)}")
    env = SCENES[name]()
    ncon[name] = int(env_lib.mjx.make_data(env.model)._impl.contact.dist.shape[0])
    rows.append(dict(scene=name, **bench_c(env)))
    for b in [int(x) for x in args.batches.split(",")]:
      rows.append(dict(scene=name, **bench_mjx(env, b, args.steps)))
      print(rows[-1], flush=True)
  meta = dict(device=_device_name(), host=platform.node(), jax=jax.__version__,
              mujoco=mujoco.__version__, date=time.strftime("%Y-%m-%d"), ncon=ncon)
  print(f"\n{meta}\n{'scene':8s} {'engine':22s} {'batch':>6s} {'physics steps/s':>16s} "
        f"{'control steps/s':>16s}")
  for r in rows:
    print(f"{r['scene']:8s} {r['engine']:22s} {r['batch']:6d} {r['physics_steps_per_s']:16,.0f} "
          f"{r['control_steps_per_s']:16,.0f}")
  if args.out:
    with open(args.out, "w") as f:
      json.dump(dict(meta=meta, rows=rows), f, indent=1)


if __name__ == "__main__":
  main()
