"""Physics throughput of the task scenes: MJX batched env steps vs MuJoCo's C engine on one core.

  python bench/bench_physics.py --batches=1,64,1024,4096 --steps=50 --out=physics.json
  python bench/bench_physics.py --scenes=bowl,laundry,groceries --batches=1,16 --out=physics.json

--scenes: bowl (toy and bowl, sim/env.py), laundry (the articulated shirt, sim/laundry_env.py) and/or
groceries (bag, flap and three packs, sim/groceries_env.py), side by side in one table.

--opt NAME:KEY=VALUE,...: also time the scene with MuJoCo's solver options changed (fields of
mjModel.opt: iterations, ls_iterations, solver 0/1/2 = PGS/CG/Newton, cone 0/1 = pyramidal/elliptic,
tolerance, noslip_iterations, ...), one row per variant at every batch; the timestep stays, so a
control step keeps its substeps. Keys that are not options: max_condim=N caps every geom's
contact dimensionality at N, condim@PART=N sets it for the geoms whose names contain PART, and
angdamp@PART=D gives the rotational dofs of the free joints whose names contain PART a damping of
D N m s/rad; max_geom_pairs=N keeps the N nearest candidate pairs of each collision function
(the scene's custom numeric), max_contact_points=N keeps the N deepest contacts of each condim
group after the narrow phase (-1: all), nocollide@PART=1 takes the geoms whose names contain PART out of
collisions. The bowl scenes have every contact at condim 3, the toy's rotation damped and 4 pairs
per collision function (sim/objects.py); `prev:condim@toy=6,condim@pad=4,angdamp@toy=0,
max_geom_pairs=6,max_contact_points=-1` (one argument) gives the contacts and constraint rows of the bowl scene as it was
before (rolling friction on the toy, torsional on the pads). A variant is a speed probe: the
experts are tuned on the default.

A control step is `BowlEnv.step` (5 physics substeps of 4 ms at 50 Hz); physics steps/s counts
substeps x environments. Actions hold the arms near their home pose with a small random walk, so
the contact set is that of a resting scene (toy and bowl, or the flat shirt, on the table).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import os
import platform
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mujoco import mjx

from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import groceries_env, laundry_env

SCENES = {"bowl": env_lib.make, "laundry": laundry_env.make, "groceries": groceries_env.make}


def _device_name():
  d = jax.devices()[0]
  return f"{d.platform}:{getattr(d, 'device_kind', '')}"


def bench_mjx(env, batch: int, steps: int, profile: str = "") -> dict:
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
  trace = (jax.profiler.trace(profile, create_perfetto_trace=True) if profile
           else contextlib.nullcontext())
  with trace:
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


def parse_variant(spec: str) -> tuple[str, dict]:
  """'it4:iterations=4,ls_iterations=4' -> ('it4', {'iterations': 4, 'ls_iterations': 4})."""
  name, sep, body = spec.partition(":")
  if not sep or not body:
    raise SystemExit(f"--opt {spec!r}: expected NAME:KEY=VALUE[,KEY=VALUE...]")
  opts = {}
  probe = mujoco.MjModel.from_xml_string("<mujoco/>").opt
  for item in body.split(","):
    key, eq, val = item.partition("=")
    if eq and (key == "max_condim" or key.startswith("condim@") and len(key) > 7) \
        and val in ("1", "3", "4", "6"):
      opts[key] = int(val)
      continue
    if eq and key.startswith("angdamp@") and len(key) > 8:
      opts[key] = float(val)
      continue
    if eq and key in ("max_geom_pairs", "max_contact_points") and val.lstrip("-").isdigit():
      opts[key] = int(val)
      continue
    if eq and key.startswith("nocollide@") and len(key) > 10 and val == "1":
      opts[key] = 1
      continue
    if not eq or not hasattr(probe, key) or key == "timestep":
      raise SystemExit(f"--opt {spec!r}: {item!r} is not KEY=VALUE with KEY a field of "
                       "mjModel.opt other than timestep, or max_condim=1|3|4|6, condim@PART=1|3|4|6, "
                       "angdamp@PART=D, max_geom_pairs=N, max_contact_points=N, nocollide@PART=1")
    opts[key] = type(getattr(probe, key))(float(val))
  return name, opts


def _named_geoms(m, key: str, val) -> list[int]:
  """Ids of the geoms whose names contain the PART of a `KEY@PART` option."""
  part = key.partition("@")[2]
  ids = [i for i in range(m.ngeom) if part in (m.geom(i).name or "")]
  if not ids:
    raise SystemExit(f"--opt {key}={val}: no geom name contains {part!r}")
  return ids


def with_options(env, opts: dict):
  """A shallow copy of `env` whose MuJoCo and MJX models have `opts` applied; `env` if none."""
  if not opts:
    return env
  m = copy.copy(env.mj_model)
  for key, val in opts.items():
    if key == "max_condim":
      m.geom_condim[:] = np.minimum(m.geom_condim, val)
      m.pair_dim[:] = np.minimum(m.pair_dim, val)
    elif key.startswith("condim@"):
      m.geom_condim[_named_geoms(m, key, val)] = val
    elif key.startswith("angdamp@"):
      part = key[len("angdamp@"):]
      free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
              and part in (m.joint(j).name or "")]
      if not free:
        raise SystemExit(f"--opt {key}={val}: no free joint's name contains {part!r}")
      for j in free:
        m.dof_damping[m.jnt_dofadr[j] + 3:m.jnt_dofadr[j] + 6] = val
    elif key in ("max_geom_pairs", "max_contact_points"):
      i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, key)
      if i < 0:
        raise SystemExit(f"--opt {key}={val}: the scene has no numeric {key!r}")
      m.numeric_data[m.numeric_adr[i]] = val
    elif key.startswith("nocollide@"):
      ids = _named_geoms(m, key, val)
      m.geom_contype[ids] = 0
      m.geom_conaffinity[ids] = 0
    else:
      setattr(m.opt, key, val)
  out = copy.copy(env)
  out.mj_model, out.model = m, mjx.put_model(m)
  return out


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
  p.add_argument("--opt", action="append", default=[], help="NAME:KEY=VALUE,... (repeatable)")
  p.add_argument("--profile", default="", help="folder for a jax.profiler trace of each timed "
                 "batch (DIR/SCENE_VARIANT_BATCH; 3 calls of --steps control steps each)")
  p.add_argument("--out", default="")
  args = p.parse_args()
  variants = [("default", {})] + [parse_variant(v) for v in args.opt]
  rows, ncon = [], {}
  meta = dict(device=_device_name(), host=platform.node(), jax=jax.__version__,
              mujoco=mujoco.__version__, date=time.strftime("%Y-%m-%d"), ncon=ncon)

  def save():  # after every row: a run cut short by its time box keeps what it measured
    if args.out:
      with open(args.out + ".tmp", "w") as f:
        json.dump(dict(meta=meta, rows=rows), f, indent=1)
      os.replace(args.out + ".tmp", args.out)

  for name in args.scenes.split(","):
    if name not in SCENES:
      raise SystemExit(f"--scenes: unknown scene {name!r}; expected some of {sorted(SCENES)}")
    env = SCENES[name]()
    ncon[name] = int(env_lib.mjx.make_data(env.model)._impl.contact.dist.shape[0])
    rows.append(dict(scene=name, variant="default", **bench_c(env)))
    save()
    for vname, opts in variants:
      e = with_options(env, opts)
      for b in [int(x) for x in args.batches.split(",")]:
        prof = f"{args.profile}/{name}_{vname}_{b}" if args.profile else ""
        rows.append(dict(scene=name, variant=vname, opt=opts, **bench_mjx(e, b, args.steps, prof)))
        print(rows[-1], flush=True)
        save()
  print(f"\n{meta}\n{'scene':8s} {'variant':10s} {'engine':22s} {'batch':>6s} "
        f"{'physics steps/s':>16s} {'control steps/s':>16s}")
  for r in rows:
    print(f"{r['scene']:8s} {r['variant']:10s} {r['engine']:22s} {r['batch']:6d} "
          f"{r['physics_steps_per_s']:16,.0f} "
          f"{r['control_steps_per_s']:16,.0f}")


if __name__ == "__main__":
  main()
