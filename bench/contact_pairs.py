"""How many contacts of each collision function touch at once in the bowl demonstrators' episodes:
the check behind the bowl scenes' `max_geom_pairs` (sim/objects.py, BOWL_SCENE_MAX_GEOM_PAIRS).

  python bench/contact_pairs.py --embodiment robot --n 24 --seed 0 --max_geom_pairs 6
  python bench/contact_pairs.py --embodiment hand --n 24 --seed 1 --max_geom_pairs 6

Runs N seeded episodes of the teleoperator (robot) or the simulated person (hand) with the broad
phase keeping --max_geom_pairs candidate pairs per collision function, and counts at every control
step the touching contacts (distance < 0) of each function. A pair yields 1 (sphere-box), 2
(capsule-box, plane-capsule) or 4 (box-box, plane-box) contacts, so touching pairs = contacts /
that number; a function whose touching pairs never exceed K loses nothing real when K are kept
(planes are never culled). It also counts, over all functions, the contacts touching and those
within 2 mm at each step: the check behind a `max_contact_points` cap, which keeps only the deepest
contacts of each condim group (the bowl scenes have one, condim 3). Prints one line per function and writes --out (JSON) if given.
"""

from __future__ import annotations

import argparse
import collections
import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import human_env, human_expert, robot_expert

import bench_physics  # bench/ is sys.path[0] when this script runs


NEAR_M = 0.002  # a contact this close may touch within the next few substeps


def _type_name(t: int) -> str:
  return mujoco.mjtGeom(t).name.removeprefix("mjGEOM_").lower()


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--embodiment", default="robot", choices=["robot", "hand"])
  ap.add_argument("--n", type=int, default=24)
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--max_geom_pairs", type=int, default=6)
  ap.add_argument("--max_contact_points", type=int, default=-1,
                  help="contacts kept after the narrow phase (-1: all, to see what a cap drops)")
  ap.add_argument("--out", default="")
  a = ap.parse_args()
  opts = {"max_geom_pairs": a.max_geom_pairs, "max_contact_points": a.max_contact_points}
  if a.embodiment == "robot":
    env = bench_physics.with_options(env_lib.make(), opts)
    ex = robot_expert.BowlExpert(env)

    def start(rng):
      k_env, k_expert = jax.random.split(rng)
      s = env.reset(k_env)
      return s, ex.init(s, k_expert)
  else:
    env = bench_physics.with_options(human_env.make(), opts)
    ex = human_expert.HumanExpert(env)
    start = ex.start
  m = env.mj_model
  # Each contact slot belongs to one collision function for good (its geoms may change with the
  # culling, their types do not): read the types off a state after a collision pass.
  geom = np.asarray(jax.jit(lambda k: start(k)[0])(jax.random.key(0)).data._impl.contact.geom)
  types = [tuple(sorted((int(m.geom_type[g1]), int(m.geom_type[g2])))) for g1, g2 in geom]
  funcs = sorted(set(types))
  masks = jnp.asarray([[t == f for t in types] for f in funcs], jnp.float32)  # (F, ncon)

  def rollout(rng):
    s, x = start(rng)

    def body(c, _):
      s, x = c
      x, a = ex.act(x, s)[:2]
      s = env.step(s, a)
      dist = s.data._impl.contact.dist
      touching = (dist < 0).astype(jnp.float32)
      totals = jnp.stack([touching.sum(), (dist < NEAR_M).sum().astype(jnp.float32)])
      return (s, x), jnp.concatenate([masks @ touching, totals])

    return jax.lax.scan(body, (s, x), None, length=env.cfg.episode_steps)[1]

  keys = jax.random.split(jax.random.key(a.seed), a.n)
  counts = np.asarray(jax.jit(jax.vmap(rollout))(keys)).astype(int)  # (n, T, F + 2)
  hist = lambda c: {int(k): int(v) for k, v in sorted(collections.Counter(c.ravel().tolist()).items())}
  totals = {}
  for j, name in enumerate(("touching", f"within_{NEAR_M * 1e3:g}_mm")):
    c = counts[:, :, len(funcs) + j]
    totals[name] = dict(max=int(c.max()), p99=float(np.percentile(c, 99)), histogram=hist(c))
    print(f"all functions, {name}: max {c.max()}, 99th percentile {np.percentile(c, 99):g}, "
          f"histogram {totals[name]['histogram']}")
  rows = []
  for i, f in enumerate(funcs):
    c = counts[:, :, i]
    rows.append(dict(function="-".join(_type_name(t) for t in f), slots=int(masks[i].sum()),
                     max_touching_contacts=int(c.max()), histogram=hist(c)))
    print(f"{rows[-1]['function']:16s} slots {rows[-1]['slots']:3d}  max touching contacts "
          f"{rows[-1]['max_touching_contacts']:3d}  histogram {rows[-1]['histogram']}")
  if a.out:
    with open(a.out, "w") as fh:
      json.dump(dict(embodiment=a.embodiment, n=a.n, seed=a.seed, max_geom_pairs=a.max_geom_pairs,
                     max_contact_points=a.max_contact_points,
                     steps_per_episode=env.cfg.episode_steps, device=str(jax.devices()[0]),
                     ncon=len(types), functions=rows, totals=totals), fh, indent=1)


if __name__ == "__main__":
  main()
