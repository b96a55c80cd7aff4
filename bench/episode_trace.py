"""Step-by-step trace of one batch of the Groceries teleoperator's seeded episodes, to see where a
blow-up starts: per control step and environment, the fastest degree of freedom (|qvel|, rad/s or
m/s, and its joint), the touching contacts of each condim group, the deepest penetration and the
geoms of the deepest contact. With --substeps the control step's physics substeps are run a second
time beside the episode (same state, same controls) and the most contacts touching at any substep,
the fastest dof and the deepest penetration over the substeps are recorded too: what the solver
saw between two control steps, where an impact lasts a few milliseconds.

  python bench/episode_trace.py --n 100 --batch 10 --index 52 \
      --opt cap32:max_contact_points=32 --opt all:max_contact_points=-1 --out /tmp/trace52

Episode i of `--n` uses key i of `jax.random.split(jax.random.key(seed), n)` and bag position
i mod 10, as `expert_quality.py --task groceries` does, and the batch holding `--index` is run
(`--batch` as there), once per `--opt` variant. Writes OUT.json (the traced episode's series and
every episode's blow-up step) and OUT.png (fastest dof, touching contacts and deepest penetration
of the traced episode, one line per variant).
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from egomimic_jax.sim import groceries_env  # noqa: E402

import bench_physics  # noqa: E402  (bench/ is sys.path[0] when this script runs)
import demonstrators  # noqa: E402


def trace(opts: dict, keys, pos, chunk: int = 50, substeps: bool = False) -> dict:
  """The per-step series of a batch of Groceries episodes: arrays of shape (B, T)."""
  env, ex = demonstrators.make("groceries", "robot", opts)
  steps = env.cfg.episode_steps

  def init(rng, p):
    k_env, k_expert = jax.random.split(rng)
    s = env.reset(k_env, p)
    return s, ex.init(s, k_expert)

  s0 = jax.jit(lambda: init(keys[0], pos[0])[0])()
  dims = np.asarray(s0.data._impl.contact.dim)
  groups = sorted(set(dims.tolist()))
  gmask = jnp.asarray([dims == g for g in groups], jnp.float32)  # (G, ncon)

  def stats(d):
    qv = jnp.abs(d.qvel)
    con = d._impl.contact
    return dict(qvel_max=jnp.max(qv), qvel_dof=jnp.argmax(qv),
                touching=gmask @ (con.dist < 0).astype(jnp.float32), min_dist=jnp.min(con.dist),
                deepest=con.geom[jnp.argmin(con.dist)])

  def substep_stats(s, a):  # env.step's substeps again, each one's stats; reduced over substeps
    r = jax.vmap(stats)(env.substep_data(s, a))
    k = jnp.argmax(r["qvel_max"])
    return dict(sub_qvel_max=r["qvel_max"][k], sub_qvel_dof=r["qvel_dof"][k],
                sub_touching=jnp.max(r["touching"], 0), sub_min_dist=jnp.min(r["min_dist"]))

  def advance(c):
    def body(c, _):
      s, x = c
      x, a = ex.act(x, s)[:2]
      sub = substep_stats(s, a) if substeps else {}
      s = env.step(s, a)
      rec = dict(stats(s.data), **sub, blowup=s.blowup, points=s.task.points)
      return (s, x), rec
    return jax.lax.scan(body, c, None, length=chunk)

  f_init, f_adv = jax.jit(jax.vmap(init)), jax.jit(jax.vmap(advance))
  c = f_init(keys, pos)
  recs = []
  for _ in range(steps // chunk):
    c, r = f_adv(c)
    recs.append(jax.tree.map(np.asarray, r))
  out = {k: np.concatenate([r[k] for r in recs], axis=1) for k in recs[0]}
  m = env.mj_model
  out["dof_names"] = [m.joint(int(m.dof_jntid[d])).name or f"dof{d}" for d in range(m.nv)]
  out["geom_names"] = [m.geom(g).name or f"geom{g}" for g in range(m.ngeom)]
  out["groups"] = groups
  out["control_hz"] = env.cfg.control_hz
  return out


def _window(r: dict, j: int, w: slice) -> dict:
  """Episode j's series over control steps w, in readable units."""
  names, geoms = r["dof_names"], r["geom_names"]
  out = dict(step=list(range(w.start, w.stop)), qvel_max=r["qvel_max"][j, w].round(2).tolist(),
             dof=[names[int(d)] for d in r["qvel_dof"][j, w]],
             touching=r["touching"][j, w].astype(int).tolist(),
             min_dist_mm=(r["min_dist"][j, w] * 1e3).round(2).tolist(),
             deepest=[f"{geoms[int(g1)]}/{geoms[int(g2)]}" for g1, g2 in r["deepest"][j, w]])
  if "sub_qvel_max" in r:
    out.update(substeps_qvel_max=r["sub_qvel_max"][j, w].round(2).tolist(),
               substeps_dof=[names[int(d)] for d in r["sub_qvel_dof"][j, w]],
               substeps_touching=r["sub_touching"][j, w].astype(int).tolist(),
               substeps_min_dist_mm=(r["sub_min_dist"][j, w] * 1e3).round(2).tolist())
  return out


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--n", type=int, default=100)
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--batch", type=int, default=10)
  ap.add_argument("--index", type=int, required=True, help="the episode to trace")
  ap.add_argument("--opt", action="append", default=[],
                  help="NAME:KEY=VALUE,... as bench_physics.py --opt (repeatable)")
  ap.add_argument("--substeps", action="store_true",
                  help="also record each control step's substeps (runs the physics twice)")
  ap.add_argument("--out", required=True, help="path stem: writes OUT.json and OUT.png")
  a = ap.parse_args()
  variants = [bench_physics.parse_variant(o) for o in a.opt] or [("scene", {})]
  keys = jax.random.split(jax.random.key(a.seed), a.n)
  pos = jnp.arange(a.n, dtype=jnp.int32) % len(groceries_env.BAG_POSITIONS)
  lo = a.index // a.batch * a.batch
  sl = slice(lo, min(lo + a.batch, a.n))
  j = a.index - lo
  runs = {}
  for name, opts in variants:
    runs[name] = r = trace(opts, keys[sl], pos[sl], substeps=a.substeps)
    blow = [int(np.argmax(b)) if b.any() else -1 for b in r["blowup"]]
    worst = int(np.argmax(r["qvel_max"][j]))
    r["summary"] = dict(
        opts=opts, blowup_step_by_episode=dict(zip(range(sl.start, sl.stop), blow)),
        final_points=r["points"][:, -1].tolist(), blowup_step=blow[j],
        fastest_step=worst, fastest_qvel=float(r["qvel_max"][j, worst]),
        fastest_dof=r["dof_names"][int(r["qvel_dof"][j, worst])],
        max_touching={f"condim{g}": int(r["touching"][j, :, k].max())
                      for k, g in enumerate(r["groups"])},
        min_dist_m=float(r["min_dist"][j].min()))
    print(name, {k: r["summary"][k] for k in ("blowup_step", "fastest_step", "fastest_qvel",
                                              "fastest_dof", "max_touching", "min_dist_m",
                                              "final_points")}, flush=True)
  # The 10 control steps up to the traced episode's first blow-up in any variant, in every variant.
  first = [r["summary"]["blowup_step"] for r in runs.values() if r["summary"]["blowup_step"] >= 0]
  w = slice(max(min(first) - 10, 0), min(first) + 2) if first else None
  report = dict(n=a.n, seed=a.seed, batch=a.batch, index=a.index, variants={})
  fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
  for c, (name, r) in enumerate(runs.items()):
    v = report["variants"][name] = r["summary"]
    if w is not None:
      v["window"] = _window(r, j, w)
    color = f"C{c}"
    # Plotted up to the blow-up: after it the guard holds the state and the series mean nothing.
    n = v["blowup_step"] + 1 if v["blowup_step"] >= 0 else r["qvel_max"].shape[1]
    t = np.arange(n) / r["control_hz"]
    ax[0].semilogy(t, r["qvel_max"][j, :n], color=color, label=name, lw=0.8)
    if "sub_qvel_max" in r:
      ax[0].semilogy(t, r["sub_qvel_max"][j, :n], color=color, ls=":", lw=0.8,
                     label=f"{name}, fastest substep")
    for k, g in enumerate(r["groups"]):
      ax[1].plot(t, r["touching"][j, :n, k], color=color, ls=("-", "--", ":")[k % 3], lw=0.8,
                 label=f"{name} condim {g}")
    ax[2].plot(t, r["min_dist"][j, :n] * 1e3, color=color, label=name, lw=0.8)
    if v["blowup_step"] >= 0:  # the guard freezes the state from here on
      for x in ax:
        x.axvline(v["blowup_step"] / r["control_hz"], color=color, lw=0.6, alpha=0.6)
      ax[0].annotate(f"{name}: blow-up guard", (v["blowup_step"] / r["control_hz"], 1e2),
                     color=color, fontsize=7, xytext=(4, 0), textcoords="offset points")
  ax[0].set_ylabel("fastest dof |qvel|")
  ax[1].set_ylabel("touching contacts")
  ax[2].set_ylabel("deepest contact (mm)")
  ax[2].set_xlabel("episode time (s)")
  for x in ax:
    x.legend(fontsize=7)
  fig.suptitle(f"Groceries teleoperator, episode {a.index} of seed {a.seed} "
               f"(batch {sl.start}-{sl.stop - 1}), at each control step")
  fig.tight_layout()
  fig.savefig(a.out + ".png", dpi=110)
  with open(a.out + ".json", "w") as fh:
    json.dump(report, fh, indent=1)


if __name__ == "__main__":
  main()
