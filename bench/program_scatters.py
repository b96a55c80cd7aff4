"""The scatters of the evaluation's programs: where XLA's deterministic ops cost time on a GPU.

  python bench/program_scatters.py --config=bowl.py:smoke --out scatters.json

On a GPU, XLA runs a scatter whose indices may repeat with atomics (in no fixed order) unless
deterministic ops are on, and then sorts or serializes it; on one H200 the evaluation's batched
`advance` program (the period's control steps) took 1.74x as long with them (docs/PERFORMANCE.md,
"A tenth sitting"). This lowers a rollout program's `infer` and `advance` (smoke sizes, 2
environments, 1 policy: the same operations as any size, batched) on whatever device there is and
counts each program's scatters by combiner (add or set), by whether the indices are declared
unique, and by the innermost source line JAX records for them (this project's frames; library
frames are not recorded). Lowering only: nothing is compiled or run.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

_LOC_DEF = re.compile(r"^(#loc\d+) = loc\((.*)\)$", re.M)


def _frames(locs: dict, ref: str, depth: int = 0) -> list[str]:
  """A location alias -> its 'file:line' frames, innermost first."""
  s = locs.get(ref, ref)
  if depth > 200:
    return []
  m = re.match(r"callsite\((#loc\d+) at (#loc\d+)\)", s)
  if m:
    return _frames(locs, m.group(1), depth + 1) + _frames(locs, m.group(2), depth + 1)
  m = re.match(r'"[^"]*"\((#loc\d+)\)', s)
  if m:
    return _frames(locs, m.group(1), depth + 1)
  m = re.match(r'"([^"]+)":(\d+)', s)
  return [f"{m.group(1)}:{m.group(2)}"] if m else []


def scatters(text: str, root: str = str(ROOT)) -> list[dict]:
  """StableHLO text with debug locations -> one row per scatter: combiner ('add' when its update
  region adds, else 'set'), unique (the unique_indices attribute), where (innermost frame, relative
  to `root` when under it; '?' without locations)."""
  locs = dict(_LOC_DEF.findall(text))
  lines = text.split("\n")
  out = []
  for i, line in enumerate(lines):
    if '"stablehlo.scatter"' not in line:
      continue
    j, body = i, []
    while j + 1 < len(lines):
      j += 1
      if lines[j].strip().startswith("})"):
        break
      body.append(lines[j])
    m = re.search(r"loc\((#loc\d+)\)\s*$", lines[j])
    frames = _frames(locs, m.group(1)) if m else []
    where = frames[0] if frames else "?"
    if where.startswith(root + os.sep):
      where = where[len(root) + 1:]
    out.append(dict(combiner="add" if any("stablehlo.add" in b for b in body) else "set",
                    unique="unique_indices = true" in line, where=where))
  return out


def summary(rows: list[dict]) -> list[dict]:
  """Rows -> counts per (combiner, unique, where), most first."""
  c = collections.Counter((r["combiner"], r["unique"], r["where"]) for r in rows)
  return [dict(combiner=k[0], unique=k[1], where=k[2], count=n) for k, n in c.most_common()]


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--config", default="bowl.py:smoke")
  p.add_argument("--out", default="", help="JSON {program: [{combiner, unique, where, count}]}")
  a = p.parse_args(argv)
  import jax  # noqa: PLC0415
  import jax.numpy as jnp  # noqa: PLC0415
  import numpy as np  # noqa: PLC0415

  jax.config.update("jax_include_full_tracebacks_in_locations", True)
  from egomimic_jax.eval import conditions, policies, rollout  # noqa: PLC0415
  from egomimic_jax.sim import env as env_lib  # noqa: PLC0415
  from experiments import config_loading  # noqa: PLC0415

  config = config_loading.load(a.config)
  env = env_lib.make(env_lib.EnvConfig(episode_s=2.0))
  rcfg = rollout.RolloutConfig(segment_s=2.0, render_chunk=2, programs="split")
  pol = policies.from_config(config, jax.random.key(0), name="p0")
  conds = conditions.make(2, seed=0)
  prog = rollout.program(env, pol.spec, rcfg, None)
  params = jax.device_put(policies.stack([pol.params]))
  states = prog.reset(conds.keys, jnp.asarray(conds.layouts))
  carry = prog.init(params, states, np.arange(2, dtype=np.int32), conds.keys)
  result = {}
  for name in ("infer", "advance"):
    text = getattr(prog, name).lower(params, carry).as_text(debug_info=True)
    rows = scatters(text)
    result[name] = summary(rows)
    print(f"{name}: {len(rows)} scatters")
    for r in result[name]:
      print(f"  {r['count']:4d}  {r['combiner']:3s}  unique={r['unique']!s:5s}  {r['where']}")
  if a.out:
    tmp = Path(a.out + ".tmp")
    tmp.write_text(json.dumps(dict(config=a.config, jax=jax.__version__, programs=result),
                              indent=1))
    os.replace(tmp, a.out)
  return 0


if __name__ == "__main__":
  sys.exit(main())
