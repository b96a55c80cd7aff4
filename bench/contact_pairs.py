"""How many contacts of each collision function touch at once in the bowl demonstrators' episodes:
the check behind the bowl scenes' `max_geom_pairs` (sim/objects.py, BOWL_SCENE_MAX_GEOM_PAIRS).

  python bench/contact_pairs.py --embodiment robot --n 24 --seed 0 --max_geom_pairs 6
  python bench/contact_pairs.py --embodiment hand --n 24 --seed 1 --max_geom_pairs 6
  python bench/contact_pairs.py --task groceries --n 10      # its teleoperator, the scene's pairs
  python bench/contact_pairs.py --task groceries --embodiment hand --n 10   # the simulated person

Runs N seeded episodes of the teleoperator (robot) or the simulated person (hand) with the broad
phase keeping --max_geom_pairs candidate pairs per collision function, and counts at every control
step the touching contacts (distance < 0) of each function. A pair yields 1 (sphere-box), 2
(capsule-box, plane-capsule) or 4 (box-box, plane-box) contacts, so touching pairs = contacts /
that number; a function whose touching pairs never exceed K loses nothing real when K are kept
(planes are never culled). It also counts, over all functions, the contacts touching and those
within 2 mm at each step: the check behind a `max_contact_points` cap, which keeps only the deepest
contacts of each condim group (the bowl scenes have one, condim 3; Groceries two, its pads at 4),
so those counts are per condim group where a scene has several. Prints one line per function and
writes --out (JSON) if given.
"""

from __future__ import annotations

import argparse
import collections
import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from egomimic_jax.sim import groceries_env

import demonstrators  # bench/ is sys.path[0] when this script runs


NEAR_M = 0.002  # a contact this close may touch within the next few substeps


def _type_name(t: int) -> str:
  return mujoco.mjtGeom(t).name.removeprefix("mjGEOM_").lower()


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--task", default="bowl", choices=["bowl", "groceries"])
  ap.add_argument("--embodiment", default="robot", choices=["robot", "hand"])
  ap.add_argument("--n", type=int, default=24)
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--max_geom_pairs", type=int, default=None,
                  help="candidate pairs kept per collision function (default: the scene's own)")
  ap.add_argument("--max_contact_points", type=int, default=-1,
                  help="contacts kept after the narrow phase (-1: all, to see what a cap drops)")
  ap.add_argument("--out", default="")
  a = ap.parse_args()
  opts = {"max_contact_points": a.max_contact_points}
  if a.max_geom_pairs is not None:
    opts["max_geom_pairs"] = a.max_geom_pairs
  env, ex = demonstrators.make(a.task, a.embodiment, opts)
  if a.task == "groceries":
    def start(rng):  # the bag at a random one of its 10 positions
      k_env, k_expert, k_pos = jax.random.split(rng, 3)
      s = env.reset(k_env, jax.random.randint(k_pos, (), 0, len(groceries_env.BAG_POSITIONS)))
      return s, ex.init(s, k_expert)
  elif a.embodiment == "robot":
    def start(rng):
      k_env, k_expert = jax.random.split(rng)
      s = env.reset(k_env)
      return s, ex.init(s, k_expert)
  else:
    start = ex.start
  m = env.mj_model
  # Each contact slot belongs to one collision function for good (its geoms may change with the
  # culling, their types do not): read the types off a state after a collision pass.
  contact = jax.jit(lambda k: start(k)[0].data._impl.contact)(jax.random.key(0))
  geom, dims = np.asarray(contact.geom), np.asarray(contact.dim)
  types = [tuple(sorted((int(m.geom_type[g1]), int(m.geom_type[g2])))) for g1, g2 in geom]
  funcs = sorted(set(types))
  masks = jnp.asarray([[t == f for t in types] for f in funcs], jnp.float32)  # (F, ncon)
  # max_contact_points caps each condim group on its own: count the touching contacts per group.
  groups = sorted(set(dims.tolist()))
  gmasks = jnp.asarray([dims == g for g in groups], jnp.float32)  # (G, ncon)

  def rollout(rng):
    s, x = start(rng)

    def body(c, _):
      s, x = c
      x, a = ex.act(x, s)[:2]
      s = env.step(s, a)
      dist = s.data._impl.contact.dist
      touching = (dist < 0).astype(jnp.float32)
      near = (dist < NEAR_M).astype(jnp.float32)
      totals = jnp.concatenate([gmasks @ touching, gmasks @ near])
      return (s, x), jnp.concatenate([masks @ touching, totals])

    return jax.lax.scan(body, (s, x), None, length=env.cfg.episode_steps)[1]

  keys = jax.random.split(jax.random.key(a.seed), a.n)
  counts = np.asarray(jax.jit(jax.vmap(rollout))(keys)).astype(int)  # (n, T, F + 2 G)

  def hist(c):
    return {int(k): int(v) for k, v in sorted(collections.Counter(c.ravel().tolist()).items())}

  totals = {}
  names = [f"condim{g}_{kind}" if len(groups) > 1 else kind
           for kind in ("touching", f"within_{NEAR_M * 1e3:g}_mm") for g in groups]
  for j, name in enumerate(names):
    c = counts[:, :, len(funcs) + j]
    totals[name] = dict(max=int(c.max()), p99=float(np.percentile(c, 99)), histogram=hist(c))
    slots = int(np.sum(dims == groups[j % len(groups)]))
    print(f"{name} (of {slots} slots): max {c.max()}, 99th percentile {np.percentile(c, 99):g}, "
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
      json.dump(dict(task=a.task, embodiment=a.embodiment, n=a.n, seed=a.seed,
                     max_geom_pairs=int(m.numeric("max_geom_pairs").data[0]),
                     max_contact_points=a.max_contact_points,
                     steps_per_episode=env.cfg.episode_steps, device=str(jax.devices()[0]),
                     ncon=len(types), functions=rows, totals=totals), fh, indent=1)


if __name__ == "__main__":
  main()
