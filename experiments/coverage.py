"""How close an evaluation's object placements lie to the demonstrations' (bowl task).

  python -m experiments.coverage --collected=64 --layout=grid --out=coverage_grid.json
  python -m experiments.coverage --collected=64 --layout=random --seed=1 --episodes=45 \
      --scores=results/random/episodes.csv --out=coverage_random.json

A policy trained on N robot demonstrations saw N placements of the bowl and the toy: those of
robot collection --collection_seed, episodes 0..N-1 (experiments/collect.py draws them from the
reset half of each episode's key, eval/conditions.collection_keys). For every evaluated episode
(the grid, random placements of --seed, or collected scenes) this prints the distance to the
nearest demonstration: the larger of the bowl's and the toy's distances in the table plane (m),
so "within 5 cm" means both objects are. With --scores (an evaluation's episodes.csv of the same
conditions) it also gives each policy's distances where it scored and where it did not.
Placements only: no physics is stepped, so this runs in seconds on a CPU.

Writes --out (JSON): per episode its label, placement and nearest demonstration (index and
distance); per grid cell the same; how many demonstrations lie within 5, 8 and 10 cm of each
evaluated placement; the policies' split when --scores is given.
"""

from __future__ import annotations

import csv
import json
import pathlib
import sys

from absl import app, flags

RADII_M = (0.05, 0.08, 0.10)


def define_flags() -> None:
  flags.DEFINE_integer("collected", 64, "Robot demonstrations the policies were trained on.")
  flags.DEFINE_integer("collection_seed", 0, "Seed of that robot collection.")
  flags.DEFINE_enum("layout", "grid", ["grid", "random", "collected"],
                    "The evaluation's placements (as experiments.evaluate --layout).")
  flags.DEFINE_integer("seed", 0, "The evaluation's seed (as experiments.evaluate --seed).")
  flags.DEFINE_integer("episodes", 45, "The evaluation's episodes.")
  flags.DEFINE_string("scores", None, "An evaluation's episodes.csv of the same conditions.")
  flags.DEFINE_string("out", None, "JSON output (default: print only).")


def placements(keys, layouts=None):
  """Bowl-task reset keys (N,) (and optional (N, 2, 2) layouts, NaN: drawn) -> (N, 2, 2) float64
  table-plane (x, y) of the bowl [:, 0] and the toy [:, 1], world m, as env.reset places them."""
  import jax  # noqa: PLC0415 (flags and --help without jax)
  import numpy as np  # noqa: PLC0415

  from egomimic_jax.sim import env as env_lib  # noqa: PLC0415

  env = env_lib.make()

  def one(key, layout):
    qpos = env._reset_scene(jax.random.split(key, 10), layout)[-1]
    return jax.numpy.stack([qpos[env.bowl_qadr:env.bowl_qadr + 2],
                            qpos[env.toy_qadr:env.toy_qadr + 2]])

  n = len(keys)
  layouts = np.full((n, 2, 2), np.nan, np.float32) if layouts is None else layouts
  return np.asarray(jax.jit(jax.vmap(one))(keys, jax.numpy.asarray(layouts)), np.float64)


def distances(points, reference):
  """points (N, 2, 2), reference (M, 2, 2) -> (N, M) m: per pair the larger of the two objects'
  distances in the table plane."""
  import numpy as np  # noqa: PLC0415

  return np.linalg.norm(points[:, None] - reference[None], axis=-1).max(-1)


def nearest(points, reference, d=None):
  """-> (index (N,), distance (N,) m): each point's nearest reference (d: their `distances`,
  when already computed)."""
  d = distances(points, reference) if d is None else d
  return d.argmin(1), d.min(1)


def within(points, reference, radius: float, d=None):
  """(N,) how many references lie within `radius` (both objects) of each point (d: as in
  `nearest`)."""
  d = distances(points, reference) if d is None else d
  return (d < radius).sum(1)


def read_scores(path, episodes: int) -> dict:
  """episodes.csv -> {policy: (episodes,) points}; every policy must have episodes 0..N-1."""
  import numpy as np  # noqa: PLC0415

  path = pathlib.Path(path)
  rows: dict = {}
  with open(path, newline="") as f:
    for r in csv.DictReader(f):
      if "policy" not in r or "episode" not in r or "points" not in r:
        raise ValueError(f"{path}: expected the columns policy, episode and points of an "
                         f"evaluation's episodes.csv, got {list(r)}")
      rows.setdefault(r["policy"], {})[int(r["episode"])] = float(r["points"])
  out = {}
  for name, eps in rows.items():
    if sorted(eps) != list(range(episodes)):
      raise ValueError(f"{path}: policy {name} has episodes {sorted(eps)[:5]}... ({len(eps)}); "
                       f"expected 0..{episodes - 1} (--episodes)")
    out[name] = np.array([eps[i] for i in range(episodes)])
  return out


def report(collected: int, collection_seed: int, layout: str, seed: int, episodes: int,
           scores: dict | None = None) -> dict:
  """The coverage of one evaluation's conditions by the demonstrations (module docstring)."""
  import numpy as np  # noqa: PLC0415

  from egomimic_jax.eval import conditions  # noqa: PLC0415

  demos = placements(conditions.collection_keys(collection_seed, np.arange(collected))[0])
  cond = conditions.make(episodes, seed=seed, layout=layout)
  evals = placements(cond.keys, cond.layouts)
  d = distances(evals, demos)
  idx, dist = nearest(evals, demos, d)
  out = dict(collected=collected, collection_seed=collection_seed, layout=layout, seed=seed,
             episodes=episodes, nearest_m=dict(median=float(np.median(dist)),
                                               min=float(dist.min()), max=float(dist.max())))
  counts = {r: within(evals, demos, r, d) for r in RADII_M}
  out["within"] = {f"{100 * r:.0f}cm": dict(mean_demos=float(n.mean()),
                                            episodes_with_none=int((n == 0).sum()))
                   for r, n in counts.items()}
  if layout == "grid":
    cells = conditions.BOWL_GRID.cells.astype(np.float64)
    dc = distances(cells, demos)
    ci, cd = nearest(cells, demos, dc)
    near = {f"{100 * r:.0f}cm": within(cells, demos, r, dc) for r in RADII_M}
    out["cells"] = [dict(label=conditions.BOWL_GRID.label(c), nearest_demo=int(ci[c]),
                         nearest_m=float(cd[c]),
                         demos_within={k: int(n[c]) for k, n in near.items()})
                    for c in range(len(cells))]
  out["per_episode"] = [dict(episode=i, label=cond.labels[i], bowl=evals[i, 0].tolist(),
                             toy=evals[i, 1].tolist(), nearest_demo=int(idx[i]),
                             nearest_m=float(dist[i])) for i in range(episodes)]
  if scores:
    out["policies"] = {}
    for name, pts in scores.items():
      hit = pts > 0
      out["policies"][name] = dict(
          scored=int(hit.sum()),
          nearest_m_scored=sorted(float(x) for x in dist[hit]),
          median_nearest_m_scored=float(np.median(dist[hit])) if hit.any() else None,
          median_nearest_m_not=float(np.median(dist[~hit])) if (~hit).any() else None)
  return out


def summary_lines(r: dict) -> list[str]:
  cm = lambda m: f"{100 * m:.1f} cm"
  n = r["nearest_m"]
  lines = [f"{r['episodes']} {r['layout']} episodes (seed {r['seed']}) against {r['collected']} "
           f"demonstrations (collection seed {r['collection_seed']}): nearest demonstration "
           f"{cm(n['min'])} to {cm(n['max'])}, median {cm(n['median'])}"]
  for k, v in r["within"].items():
    lines.append(f"  within {k}: {v['mean_demos']:.1f} demonstrations per episode, "
                 f"{v['episodes_with_none']} episodes with none")
  for c in r.get("cells", []):
    lines.append(f"  {c['label']}: nearest {cm(c['nearest_m'])} (demonstration "
                 f"{c['nearest_demo']}), within 8 cm: {c['demos_within']['8cm']}")
  for name, p in r.get("policies", {}).items():
    med = p["median_nearest_m_scored"]
    lines.append(f"  {name}: scored in {p['scored']} episodes, median nearest "
                 f"{'-' if med is None else cm(med)} there, "
                 f"{'-' if p['median_nearest_m_not'] is None else cm(p['median_nearest_m_not'])}"
                 " elsewhere")
  return lines


def main(argv) -> None:
  del argv
  F = flags.FLAGS
  scores = read_scores(F.scores, F.episodes) if F.scores else None
  r = report(F.collected, F.collection_seed, F.layout, F.seed, F.episodes, scores)
  print("\n".join(summary_lines(r)))
  if F.out:
    from egomimic_jax.atomic_file import write_text_atomic  # noqa: PLC0415

    write_text_atomic(F.out, json.dumps(r, indent=1))
    print(f"wrote {F.out}", file=sys.stderr)


if __name__ == "__main__":
  define_flags()
  app.run(main)
