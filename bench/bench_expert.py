"""Where a scripted teleoperator's control step goes: the expert's `act` against the physics.

  python bench/bench_expert.py --tasks bowl,laundry,groceries --batch 10 --out expert.json

For each task, B seeded episodes are reset and three compiled programs of `--steps` control steps
(default: a whole episode; a scan, vmapped over the batch) are timed: the expert's `act` alone
(the scene held still while its clock runs, so phases end on schedule), the environment's `step`
alone (a fixed action per environment), and both (a demonstration's rollout). Each row gives the
first call (mostly compilation) and ms per episode-step, i.e. wall time / (batch x steps). The
experts plan a phase's waypoints (grasp candidates and their IK) only on the steps where some
environment's phase ends (sim/batch_switch.py), so short runs from a reset, where no phase ends,
leave that cost out: keep --steps near an episode.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import jax

from egomimic_jax.sim import robot_expert

import demonstrators  # bench/ is sys.path[0] when this script runs


def _task(name: str):
  """(env, expert, init(rng) -> (env state, expert state)) of a task's teleoperator."""
  if name not in demonstrators.TASKS:
    raise SystemExit(f"--tasks: {name!r} is not one of {', '.join(demonstrators.TASKS)}")
  env, ex = demonstrators.make(name, "robot")

  def init(rng):
    k_env, k_expert = jax.random.split(rng)
    s = env.reset(k_env)
    return s, ex.init(s, k_expert)
  return env, ex, init


def _time(f, args, repeats: int) -> tuple[float, float]:
  t = time.perf_counter()
  jax.block_until_ready(f(*args))
  first = time.perf_counter() - t
  t = time.perf_counter()
  for _ in range(repeats):
    jax.block_until_ready(f(*args))
  return first, (time.perf_counter() - t) / repeats


def bench(name: str, batch: int, steps: int | None, repeats: int = 3,
          parts=("act", "physics", "both"), on_row=lambda rows: None) -> list[dict]:
  """Rows of one task; on_row(rows so far) after each (a time-boxed run keeps what it reached)."""
  env, ex, init = _task(name)
  steps = steps or env.cfg.episode_steps

  def both(c):
    return robot_expert.rollout(env, ex, c, steps)

  def act_only(c):
    def body(c, _):
      s, x = c
      x, a = ex.act(x, s)[:2]
      return (s.replace(t=s.t + 1), x), a
    return jax.lax.scan(body, c, None, length=steps)

  def physics_only(s, a):
    return jax.lax.scan(lambda s, _: (env.step(s, a), None), s, None, length=steps)[0]

  c = jax.jit(jax.vmap(init))(jax.random.split(jax.random.key(0), batch))
  f_act, f_phys, f_both = (jax.jit(jax.vmap(f)) for f in (act_only, physics_only, both))
  rows = []
  programs = dict(act=f_act, physics=f_phys, both=f_both)
  for part in parts:
    f = programs[part]
    args = (c,)
    if part == "physics":  # physics holds each environment's first action of the expert
      args = (c[0], jax.jit(jax.vmap(lambda c: ex.act(c[1], c[0])[1]))(c))
    first, dt = _time(f, args, repeats)
    rows.append(dict(task=name, part=part, batch=batch, steps=steps, first_call_s=first,
                     ms_per_episode_step=1e3 * dt / (batch * steps)))
    print(f"{name:10s} {part:8s} batch {batch:5d}  first call {first:6.1f} s  "
          f"{rows[-1]['ms_per_episode_step']:8.3f} ms per episode-step", flush=True)
    on_row(rows)
  return rows


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--tasks", default="bowl,laundry,groceries")
  ap.add_argument("--batch", type=int, default=10)
  ap.add_argument("--steps", type=int, default=None, help="control steps (default: an episode)")
  ap.add_argument("--repeats", type=int, default=2)
  ap.add_argument("--parts", default="act,physics,both", help="which of act, physics, both")
  ap.add_argument("--out", default="")
  a = ap.parse_args()
  meta = dict(device=str(jax.devices()[0].device_kind), host=platform.node(), jax=jax.__version__,
              date=time.strftime("%Y-%m-%d"))
  done: list[dict] = []

  def write(rows):
    if a.out:
      with open(a.out + ".tmp", "w") as fh:
        json.dump(dict(meta=meta, rows=done + rows), fh, indent=1)
      os.replace(a.out + ".tmp", a.out)

  for name in a.tasks.split(","):
    done += bench(name, a.batch, a.steps, a.repeats, a.parts.split(","), write)


if __name__ == "__main__":
  main()
