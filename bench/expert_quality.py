"""Quality of the scripted bowl-task demonstrators: N seeded episodes, batched in MJX.

--embodiment robot: the teleoperator (sim/robot_expert.py, 40 s episodes at 50 Hz);
--embodiment hand: the simulated human (sim/human_expert.py, 20 s recordings at 120 Hz).
--task laundry: the bimanual shirt-folding teleoperator (sim/laundry_expert.py, 30 s at 50 Hz);
  adds per-stage times, the success rate with its Wilson interval, and the shirt layouts. With
  --batch, the JSON is rewritten after every batch (a long CPU run leaves its partial result).
--task groceries: the bimanual Groceries teleoperator (sim/groceries_expert.py, 30 s episodes at
  50 Hz, the bag at one of its 10 positions in turn); reports SR (all three packs in) with a Wilson
  interval, the Open Bag rate, the points histogram (0..4) and the time to success; also
  rewritten after every batch.
--task laundry|groceries --embodiment hand: the simulated human of that task
  (sim/human_laundry_expert.py, 7.5 s; sim/human_groceries_expert.py, 10 s; both at 120 Hz), with
  the same task metrics and stage (success) times, to compare with the teleoperator's.
Writes a JSON with per-seed points, blow-ups, IK misses and completed cycles, and prints the points
histogram. On a CPU keep N small (each 40 s episode is 2000 control steps of 5 physics substeps);
on a GPU, N=100 runs in one batch.

  python bench/expert_quality.py --n 100 --out expert_quality.json
  python bench/expert_quality.py --layout grid --n 18 --batch 9 --out expert_grid.json
  python bench/expert_quality.py --task laundry --n 100 --batch 25 --out laundry_quality.json
  python bench/expert_quality.py --task groceries --n 100 --batch 25 --out groceries_quality.json
  python bench/expert_quality.py --task laundry --embodiment hand --n 64 --batch 16 \
    --out human_laundry.json
"""

from __future__ import annotations

import argparse
import collections
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from egomimic_jax.eval import conditions, intervals
from egomimic_jax.sim import (groceries_env, human_expert, human_laundry_expert, laundry_expert,
                              robot_expert)

import bench_physics  # bench/ is sys.path[0] when this script runs
import demonstrators


def run(n: int, seed: int = 0, steps: int | None = None, batch: int | None = None,
        embodiment: str = "robot", opts: dict | None = None, layout: str = "random") -> dict:
  """N seeded bowl episodes of the teleoperator or the simulated human. layout "random": placements
  drawn as in collection; "grid" (teleoperator): episode i on the evaluation grid's cell i mod 9
  (eval/conditions.BOWL_GRID), its key still drawing everything else, with points per cell.
  opts: a physics speed probe (bench_physics.py --opt): does the demonstrator still work?"""
  if layout not in ("random", "grid"):
    raise ValueError(f"layout {layout!r}: expected 'random' or 'grid'")
  if layout == "grid" and embodiment != "robot":
    raise ValueError("layout 'grid' is the teleoperator's (the evaluation's placements): expected "
                     "--embodiment robot")
  env, ex = demonstrators.make("bowl", embodiment, opts)
  episode = robot_expert.episode if embodiment == "robot" else human_expert.episode
  steps = steps or env.cfg.episode_steps
  batch = batch or n
  cells = conditions.BOWL_GRID.cells
  cell = np.arange(n) % len(cells)
  layouts = (cells[cell] if layout == "grid" else np.full((n, 2, 2), np.nan, np.float32))

  def rollout(rng, placed):
    s, x = (episode(env, ex, rng, steps, placed) if embodiment == "robot"
            else episode(env, ex, rng, steps))
    return dict(points=s.task.points, filled=s.task.n_filled, emptied=s.task.n_emptied,
                blowup=s.blowup, ik_fail=getattr(x, "ik_fail", jnp.int32(0)), cycles=x.cycles,
                toy=s.toy, bowl=s.bowl)

  f = jax.jit(jax.vmap(rollout))
  keys = jax.random.split(jax.random.key(seed), n)
  t0 = time.time()
  outs = []
  for i in range(0, n, batch):
    outs.append(jax.tree.map(np.asarray, f(keys[i:i + batch], jnp.asarray(layouts[i:i + batch]))))
  wall = time.time() - t0
  res = {k: np.concatenate([o[k] for o in outs]).tolist() for k in outs[0]}
  pts = np.asarray(res["points"])
  extra = {}
  if layout == "grid":
    extra["points_by_cell"] = {conditions.BOWL_GRID.label(c): pts[cell == c].tolist()
                               for c in range(len(cells)) if np.any(cell == c)}
  return dict(embodiment=embodiment, n=n, seed=seed, steps=steps, opt=opts or {}, layout=layout,
              **extra,
              episode_s=steps / env.cfg.control_hz, wall_s=wall,
              device=str(jax.devices()[0]), mean_points=float(pts.mean()),
              histogram={int(k): int(v) for k, v in sorted(collections.Counter(pts.tolist()).items())},
              blowup_frac=float(np.mean(res["blowup"])),
              mean_ik_fail=float(np.mean(res["ik_fail"])), per_seed=res)


def run_laundry(n: int, seed: int = 0, steps: int | None = None, batch: int | None = None,
                out: str | None = None, embodiment: str = "robot", opts: dict | None = None) -> dict:
  """Laundry quality of the teleoperator (embodiment "robot") or the simulated human ("hand")
  over seeds 0..n-1 of `seed` (writes `out` after each batch); opts: a physics variant."""
  env, ex = demonstrators.make("laundry", embodiment, opts)
  episode = laundry_expert.episode if embodiment == "robot" else human_laundry_expert.episode
  steps = steps or env.cfg.episode_steps
  batch = batch or n

  def rollout(rng):
    s, x = episode(env, ex, rng, steps)
    return dict(points=s.task.points, stage_t=s.task.stage_t, blowup=s.blowup,
                ik_fail=getattr(x, "ik_fail", jnp.int32(0)), tries=x.tries, color=s.color,
                layout=s.layout)

  f = jax.jit(jax.vmap(rollout))
  keys = jax.random.split(jax.random.key(seed), n)
  t0 = time.time()
  outs, r = [], None
  for i in range(0, n, batch):
    outs.append(jax.tree.map(np.asarray, f(keys[i:i + batch])))
    res = {k: np.concatenate([o[k] for o in outs]).tolist() for k in outs[0]}
    pts = np.asarray(res["points"])
    done = len(pts)
    rate, lo, hi = intervals.wilson(int(np.sum(pts == 3)), done)
    st = np.asarray(res["stage_t"], np.float64)
    r = dict(task="laundry", embodiment=embodiment, n=done, n_planned=n, seed=seed, steps=steps,
             episode_s=steps / env.cfg.control_hz, wall_s=time.time() - t0,
             device=str(jax.devices()[0]), success_rate=rate, success_wilson95=[lo, hi],
             mean_points=float(pts.mean()),
             mean_points_ci95=list(intervals.bootstrap_mean(pts)[1:]),
             histogram={int(k): int(v) for k, v in sorted(collections.Counter(pts.tolist()).items())},
             stage_time_s={f"stage{j + 1}": _quantiles(st[:, j][st[:, j] >= 0] / env.cfg.control_hz)
                           for j in range(st.shape[1])},
             blowup_frac=float(np.mean(res["blowup"])), mean_ik_fail=float(np.mean(res["ik_fail"])),
             opt=opts or {}, per_seed=res)
    if out:
      with open(out, "w") as fh:
        json.dump(r, fh, indent=1)
    print(f"{done}/{n} episodes, {r['wall_s']:.0f} s: success {rate:.0%} [{lo:.0%}, {hi:.0%}]",
          flush=True)
  return r


def _quantiles(v) -> dict:
  if len(v) == 0:
    return {}
  q = np.quantile(v, [0.1, 0.5, 0.9])
  return dict(n=int(len(v)), p10=float(q[0]), median=float(q[1]), p90=float(q[2]))


def run_groceries(n: int, seed: int = 0, steps: int | None = None, batch: int | None = None,
                  chunk: int = 50, partial_out: str | None = None,
                  embodiment: str = "robot", opts: dict | None = None) -> dict:
  """N seeded Groceries episodes of the teleoperator (embodiment "robot") or the simulated human
  ("hand"); episode i stands the bag at position i mod 10.

  Each batch is stepped in compiled chunks of `chunk` control steps (the host loops over chunks),
  which keeps the compiled program small; the time of success (all packs in) is known to the
  chunk. With `partial_out` the summary of the batches done so far is written after each batch."""
  env, ex = demonstrators.make("groceries", embodiment, opts)
  steps = steps or env.cfg.episode_steps
  batch = batch or n
  if steps % chunk:
    raise ValueError(f"--steps {steps}: expected a multiple of the chunk ({chunk})")

  def init(rng, pos):
    if embodiment == "hand":
      return ex.start(rng, pos)
    k_env, k_expert = jax.random.split(rng)
    s = env.reset(k_env, pos)
    return s, ex.init(s, k_expert)

  def advance(c):
    return robot_expert.rollout(env, ex, c, chunk)

  def summary(c, pos, success_t):
    s, x = c
    ik_fail = jnp.sum(x.ik_fail, -1) if hasattr(x, "ik_fail") else jnp.zeros_like(s.t)
    return dict(points=s.task.points, opened=s.task.opened, packed=s.task.n_packed,
                success=s.task.success, blowup=s.blowup, ik_fail=ik_fail,
                regrasps=x.regrasps, repicks=x.repicks, bag_position=pos, success_t=success_t)

  f_init, f_advance = jax.jit(jax.vmap(init)), jax.jit(jax.vmap(advance))
  keys = jax.random.split(jax.random.key(seed), n)
  pos = jnp.arange(n, dtype=jnp.int32) % len(groceries_env.BAG_POSITIONS)
  t0 = time.time()
  outs = []
  r = None
  for i in range(0, n, batch):
    c = f_init(keys[i:i + batch], pos[i:i + batch])
    success_t = np.full(len(pos[i:i + batch]), -1)
    for k in range(steps // chunk):
      c = f_advance(c)
      now = np.asarray(c[0].task.success)
      success_t = np.where(now & (success_t < 0), (k + 1) * chunk, success_t)
    outs.append(jax.tree.map(np.asarray, summary(c, pos[i:i + batch], success_t)))
    done = i + len(outs[-1]["points"])
    print(f"  {done}/{n} episodes, {time.time() - t0:.0f} s", flush=True)
    r = _groceries_report(outs, seed, steps, env, time.time() - t0, embodiment, chunk)
    r["opt"] = opts or {}
    if partial_out:
      with open(partial_out, "w") as fh:
        json.dump(r, fh, indent=1)
  return r


def _groceries_report(outs, seed, steps, env, wall, embodiment, chunk) -> dict:
  res = {k: np.concatenate([o[k] for o in outs]).tolist() for k in outs[0]}
  pts = np.asarray(res["points"])
  n = len(pts)
  succ = int(np.sum(res["success"]))
  sr, lo, hi = intervals.wilson(succ, n)
  opened = int(np.sum(res["opened"]))
  ob, ob_lo, ob_hi = intervals.wilson(opened, n)
  mean, m_lo, m_hi = intervals.bootstrap_mean(pts)
  where = np.asarray(res["bag_position"])
  by_pos = {int(p): [int(np.sum(np.asarray(res["success"])[where == p])), int(np.sum(where == p))]
            for p in sorted(set(where.tolist()))}
  st = np.asarray(res["success_t"], np.float64)
  return dict(task="groceries", embodiment=embodiment, n=n, seed=seed, steps=steps,
              episode_s=steps / env.cfg.control_hz, wall_s=wall, device=str(jax.devices()[0]),
              success_rate=sr, success_ci95=[lo, hi], successes=succ,
              open_bag_rate=ob, open_bag_ci95=[ob_lo, ob_hi],
              mean_points=mean, mean_points_ci95=[m_lo, m_hi],
              histogram={int(k): int(v) for k, v in sorted(collections.Counter(pts.tolist()).items())},
              packs_histogram={int(k): int(v) for k, v in
                               sorted(collections.Counter(res["packed"]).items())},
              successes_by_bag_position=by_pos,
              success_time_s=dict(_quantiles(st[st >= 0] / env.cfg.control_hz),
                                  resolution_s=chunk / env.cfg.control_hz), blowup_frac=float(np.mean(res["blowup"])),
              mean_ik_fail=float(np.mean(res["ik_fail"])), per_seed=res)


def main():
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--embodiment", default="robot", choices=["robot", "hand"])
  ap.add_argument("--n", type=int, default=20)
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--steps", type=int, default=None, help="control steps (default: a full episode)")
  ap.add_argument("--batch", type=int, default=None, help="episodes per compiled batch")
  ap.add_argument("--task", default="bowl", choices=["bowl", "laundry", "groceries"])
  ap.add_argument("--opt", default="", help="NAME:KEY=VALUE,... a physics variant as "
                  "bench_physics.py --opt")
  ap.add_argument("--layout", default="random", choices=["random", "grid"],
                  help="bowl placements: drawn as in collection, or the evaluation's 9-cell grid "
                  "(episode i on cell i mod 9; teleoperator only)")
  ap.add_argument("--out", default="expert_quality.json")
  a = ap.parse_args()
  opts = bench_physics.parse_variant(a.opt)[1] if a.opt else None
  if a.task == "groceries":
    r = run_groceries(a.n, a.seed, a.steps, a.batch, partial_out=a.out, embodiment=a.embodiment,
                      opts=opts)
    with open(a.out, "w") as fh:
      json.dump(r, fh, indent=1)
    print(f"groceries, {r['embodiment']}: {r['n']} episodes of {r['episode_s']:.0f} s on {r['device']} ({r['wall_s']:.0f} s wall)")
    print(f"SR {r['success_rate']:.0%} [{r['success_ci95'][0]:.0%}, {r['success_ci95'][1]:.0%}]  "
          f"Open Bag {r['open_bag_rate']:.0%}  mean points {r['mean_points']:.2f}  "
          f"blow-ups {r['blowup_frac']:.0%}")
    for k, v in r["histogram"].items():
      print(f"  {k} points: {'#' * v} {v}")
    return
  if a.task == "laundry":
    r = run_laundry(a.n, a.seed, a.steps, a.batch, a.out, a.embodiment, opts)
    print(f"mean points {r['mean_points']:.2f}  blow-ups {r['blowup_frac']:.0%}  "
          f"IK misses/episode {r['mean_ik_fail']:.1f}  stage times {r['stage_time_s']}")
    for k, v in r["histogram"].items():
      print(f"  {k} points: {'#' * v} {v}")
    return
  r = run(a.n, a.seed, a.steps, a.batch, a.embodiment, opts, a.layout)
  with open(a.out, "w") as fh:
    json.dump(r, fh, indent=1)
  print(f"{r['embodiment']}: {r['n']} episodes of {r['episode_s']:.0f} s on {r['device']} ({r['wall_s']:.0f} s wall)")
  print(f"mean points {r['mean_points']:.2f} ({r['mean_points'] / r['episode_s'] * 60:.1f}/min)  blow-ups {r['blowup_frac']:.0%}  "
        f"IK misses/episode {r['mean_ik_fail']:.1f}")
  for k, v in r["histogram"].items():
    print(f"  {k:2d} points: {'#' * v} {v}")
  for k, v in r.get("points_by_cell", {}).items():
    print(f"  {k}: {v}")


if __name__ == "__main__":
  main()
