"""Evaluate trained policies in the simulated lab: all of them in one batched program per spec.

  python -m experiments.evaluate --checkpoints=runs/act,runs/egomimic --out=results/bowl_default
  python -m experiments.evaluate --checkpoints=runs/egomimic --scene=new --out=...
  python -m experiments.evaluate --config=laundry.py --checkpoints=... --out=results/laundry
  python -m experiments.evaluate --config=laundry.py --config.env.shirt_colors=heldout \
    --checkpoints=... --out=results/laundry_heldout_colors        # the unseen shirt colors
  python -m experiments.evaluate --config=groceries.py --checkpoints=... --out=results/groceries

--config (default bowl.py) names the task and its env settings (env.episode_s, env.scene_variant,
laundry's env.shirt_colors); --scene and --episode_s override the config's. --checkpoints are
cotrain run folders (or one stage's checkpoints/ folder); each policy runs with its own
normalization statistics and visual mode from its checkpoint. Episodes follow the paper's protocol
by default: 5 on each of the task's placements (bowl: the 9-cell grid of bowl/toy spots, 45
episodes of 40 s; laundry: 8 shirt poses, 40 of 30 s; groceries: the 10 bag positions, 50 of 30 s;
eval/conditions.py; --layout=random draws placements like the collection, --layout=collected with
--seed=S replays the scenes of robot collection S: the training scenes), inference at 1 Hz
executing the first 1 s of every chunk. Every policy sees the same episodes. Metrics per task
(eval/tasks.py): points and success (SR) everywhere, the bowl's filled/emptied, laundry's three
stages, groceries' Open Bag and packs in the bag.

Writes into --out: report.md (tables and per-condition breakdown), summary.json, episodes.csv,
policies.{md,csv}, conditions.csv, table_i/table_ii.{md,csv,json} when their methods are present,
paired.csv (every two policies' difference on the same episodes, eval/paired.py), points.png (with
matplotlib), videos/<policy>_ep<i>.mp4 of the first --videos episodes.
"""

from __future__ import annotations

import pathlib
import shlex
import sys
import time

from absl import app, flags
from ml_collections import config_flags

from experiments import config_loading

# The env config fields a task config's `env` sets; the rest of `env` goes to the task's own
# env config (laundry's shirt_colors) and must be one of its fields.
_ENV_COMMON = ("episode_s", "scene_variant")


def define_flags() -> None:
  """The command line's flags (defined only when run as a script: sweep.py and scaling.py import
  `run` and have flags of their own)."""
  config_flags.DEFINE_config_file("config", str(config_loading.CONFIG_DIR / "bowl.py"),
                                  "Task config (bowl.py, laundry.py, groceries.py[:smoke]).")
  flags.DEFINE_list("checkpoints", None, "Run folders (or stage checkpoint folders).")
  flags.DEFINE_list("names", None, "Report names of the policies (default: folder names).")
  flags.DEFINE_integer("episodes", None, "Episodes per policy (default: 5 per placement).")
  flags.DEFINE_enum("scene", None, ["default", "new"], "Scene variant (default: the config's).")
  flags.DEFINE_enum("layout", "grid", ["grid", "random", "collected"],
                    "Object placements (collected: the scenes of robot collection --seed).")
  flags.DEFINE_integer("seed", 0, "Seed of the episodes' conditions.")
  flags.DEFINE_float("episode_s", None, "Episode length (s; default: the config's).")
  flags.DEFINE_float("infer_every_s", 1.0, "Seconds between inferences.")
  flags.DEFINE_float("execute_s", 1.0, "Seconds of each chunk executed.")
  flags.DEFINE_bool("ensemble", False, "Temporal ensembling of overlapping chunks.")
  flags.DEFINE_integer("batch_envs", 0, "Environments per policy per dispatch (0: all).")
  flags.DEFINE_integer("render_chunk", 8, "Environments rendered at once per device (0: all).")
  flags.DEFINE_enum("policy_batching", "map", ["map", "vmap"],
                    "The policies' networks one after another (map) or all at once (vmap).")
  flags.DEFINE_enum("programs", "split", ["split", "fused"],
                    "Each inference period as two programs (cameras and networks, then control) "
                    "or a whole segment as one.")
  flags.DEFINE_bool("deterministic", True, "XLA's deterministic ops in the evaluation's "
                    "programs, so that every run on one GPU gives the same episodes "
                    "(egomimic_jax/repeatable.py); --nodeterministic: XLA's default kernels.")
  flags.DEFINE_integer("videos", 2, "Episodes per policy recorded as MP4.")
  flags.DEFINE_list("video_hw", ["240", "320"], "Video camera HEIGHT,WIDTH.")
  flags.DEFINE_string("out", None, "Output folder.")


_BAR = "{l_bar}{bar}| {n:.1f}/{total} episodes [{elapsed}<{remaining}{postfix}]"


def unique_names(paths, names=None) -> list[str]:
  names = list(names) if names else [pathlib.Path(p).name for p in paths]
  if len(names) != len(paths):
    raise ValueError(f"--names has {len(names)} entries for {len(paths)} checkpoints")
  seen: dict[str, int] = {}
  out = []
  for n in names:
    seen[n] = seen.get(n, 0) + 1
    out.append(n if seen[n] == 1 else f"{n}_{seen[n]}")
  return out


def env_options(config) -> dict:
  """A task config's env settings beyond episode_s and scene_variant (laundry: shirt_colors), as
  keyword arguments of the task's env config (sim/worlds.env_config checks the names)."""
  env = config.get("env")
  return {k: v for k, v in (env.to_dict() if env is not None else {}).items()
          if k not in _ENV_COMMON}


def task_settings(config, scene: str | None = None, episode_s: float | None = None) -> dict:
  """`run`'s task, scene, episode_s and options from a task config (its `task` and `env`); scene
  and episode_s given (flags) win over the config's."""
  env = config.get("env")
  env = {} if env is None else env.to_dict()
  return dict(task=str(config.task), scene=scene or env.get("scene_variant", "default"),
              episode_s=episode_s or env.get("episode_s"), options=env_options(config))


def column_label(task: str, scene: str, options: dict | None = None) -> str:
  """An evaluation's column in the tables: "laundry (default)", "laundry (default, heldout
  colors)"."""
  colors = (options or {}).get("shirt_colors", "train")
  return f"{task} ({scene})" if colors == "train" else f"{task} ({scene}, {colors} colors)"


def setup(task: str, episodes, scene: str, layout: str, seed: int, episode_s, options: dict):
  """(env config, conditions) of an evaluation (run's arguments)."""
  from egomimic_jax.eval import conditions  # noqa: PLC0415
  from egomimic_jax.sim import worlds  # noqa: PLC0415

  fields = dict(scene_variant=scene, **options)
  if episode_s is not None:
    fields["episode_s"] = float(episode_s)
  return worlds.env_config(task, **fields), conditions.for_task(task, episodes, seed, layout)


def compile_programs(configs, *, task: str = "bowl", episodes: int | None = None,
                     scene: str = "default", layout: str = "grid", seed: int = 0,
                     episode_s: float | None = None, options: dict | None = None,
                     rollout_config=None, batch_envs: int = 0, **unused) -> dict:
  """Compiles the rollout programs `run` would compile for the checkpoints of these cotrain
  configs, from untrained policies of their specs (policies.untrained;
  rollout.evaluate(compile_only=True)), into the persistent compilation cache -> the timing dict.
  Arguments as run's; `unused` takes the ones that change no program (command)."""
  from egomimic_jax.eval import policies, rollout  # noqa: PLC0415

  del unused
  pols = [policies.untrained(c, f"ahead_{i}") for i, c in enumerate(configs)]
  env_cfg, conds = setup(task, episodes, scene, layout, seed, episode_s, dict(options or {}))
  _, info = rollout.evaluate(env_cfg, pols, conds, rollout_config or rollout.RolloutConfig(),
                             batch_envs=batch_envs or None, compile_only=True)
  return info


def run(checkpoints, out, *, task: str = "bowl", names=None, episodes: int | None = None,
        scene: str = "default", layout: str = "grid", seed: int = 0,
        episode_s: float | None = None, options: dict | None = None, rollout_config=None,
        batch_envs: int = 0, policies_list=None, command: str = "") -> dict:
  """Loads the checkpoints (plus any ready `policies_list`), evaluates them on `task`, writes the
  reports -> {'results', 'summaries', 'info', 'paths'}. episodes None: the paper's protocol (5 per
  placement); episode_s None: the task's default; options: more fields of the task's env config
  (shirt_colors="heldout": laundry's unseen colors)."""
  from tqdm import tqdm  # noqa: PLC0415

  from egomimic_jax.eval import observation, plots, policies, report, rollout, video
  from egomimic_jax.eval import tasks
  from egomimic_jax.sim import worlds

  rcfg = rollout_config or rollout.RolloutConfig()
  names = unique_names(checkpoints, names) if checkpoints else []
  pols = [policies.from_checkpoint(p, n) for p, n in zip(checkpoints or [], names)]
  pols += list(policies_list or [])
  if not pols:
    raise ValueError("evaluate: no policies (give --checkpoints)")
  other = [f"{p.name} ({p.meta['task']})" for p in pols
           if p.meta.get("task") not in (None, "", task)]
  if other:
    raise ValueError(f"evaluate: the task is {task!r} but these policies were trained on another "
                     f"task (their checkpoints' config.task): {', '.join(other)}")
  options = dict(options or {})
  env_cfg, conds = setup(task, episodes, scene, layout, seed, episode_s, options)
  episode_s = env_cfg.episode_s
  episodes = len(conds)
  groups = policies.group(pols)
  label = column_label(task, scene, options)
  print(f"{len(pols)} policies in {len(groups)} program(s), {episodes} episodes each "
        f"({label}, {layout} layout, {episode_s:g} s)", flush=True)
  t0 = time.perf_counter()
  with tqdm(total=len(pols) * episodes, unit="ep", dynamic_ncols=True, bar_format=_BAR) as bar:
    def progress(k):
      bar.n = min(bar.total, round(bar.n + k, 6))
      el = time.perf_counter() - t0
      bar.set_postfix(robot_s_per_s=f"{bar.n * episode_s / max(el, 1e-9):.1f}")
    results, info = rollout.evaluate(env_cfg, pols, conds, rcfg, batch_envs=batch_envs or None,
                                     progress=progress)
  info.update(task=task, scene=scene, **options, layout=layout, episodes=episodes, seed=seed,
              episode_s=episode_s, infer_every_s=rcfg.infer_every_s, execute_s=rcfg.execute_s,
              ensemble=rcfg.ensemble, devices=info["groups"][0]["devices"],
              robot_s_per_wall_s=info["robot_s"] / max(info["wall_s"], 1e-9), command=command,
              checkpoints={p.name: dict(checkpoint=p.meta["checkpoint"], step=p.meta["step"])
                           for p in pols if "checkpoint" in p.meta})
  out = pathlib.Path(out)
  title = f"{tasks.get(task).title}, {scene} scene"
  if options.get("shirt_colors", "train") != "train":
    title += f", {options['shirt_colors']} shirt colors"
  paths = report.write(out, results, info, column=label, title=title)
  summaries = [report.summarize(r) for r in results]
  png = plots.points_bars(summaries, out / "points.png")
  if png is not None:
    paths["points_png"] = png
  env = worlds.make(env_cfg)
  T, K = observation.calibration(env, rcfg.video_hw)
  fps = env_cfg.control_hz / rcfg.video_every
  for r in results:
    tm = rollout.timing(rcfg, env_cfg, r.spec.chunk)
    for v in r.videos:
      p = video.write_rollout(out / "videos" / f"{r.name}_ep{v['episode']}.mp4", v, T, K,
                              policies.chunk_offsets(r.spec.chunk), tm.execute_steps, fps,
                              title=r.name, control_hz=env_cfg.control_hz)
      paths.setdefault("videos", []).append(p)
  print(report.markdown(report.policy_rows(summaries)))
  print(f"wall {info['wall_s']:.0f} s, {info['robot_s_per_wall_s']:.1f} robot-s per s; "
        f"reports in {out}")
  return dict(results=results, summaries=summaries, info=info, paths=paths)


def main(argv):
  del argv
  from egomimic_jax.eval import rollout  # noqa: PLC0415 (after flag parsing: JAX may touch devices)

  F = flags.FLAGS
  rcfg = rollout.RolloutConfig(infer_every_s=F.infer_every_s, execute_s=F.execute_s,
                               ensemble=F.ensemble, video_episodes=F.videos,
                               render_chunk=F.render_chunk, policy_batching=F.policy_batching,
                               programs=F.programs, deterministic=F.deterministic,
                               video_hw=tuple(int(x) for x in F.video_hw))
  run(F.checkpoints, F.out, **task_settings(F.config, F.scene, F.episode_s), names=F.names,
      episodes=F.episodes, layout=F.layout, seed=F.seed, rollout_config=rcfg,
      batch_envs=F.batch_envs, command="python -m experiments.evaluate " + shlex.join(sys.argv[1:]))


if __name__ == "__main__":
  define_flags()
  flags.mark_flags_as_required(["checkpoints", "out"])
  app.run(main, argv=config_loading.resolve_argv(sys.argv))
