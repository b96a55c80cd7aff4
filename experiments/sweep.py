"""Train a grid of policies (methods x seeds x data amounts), then evaluate all of them at once.

  python -m experiments.sweep --config=bowl.py --methods=act,mimicplay,egomimic_no_human,egomimic \
    --seeds=0,1 --data=all:data/tfds/robot_dataset/bowl/1.1.0:data/tfds/hand_dataset/bowl/1.0.0 \
    --scenes=default,new --episodes=45 --out=sweeps/table1
  python -m experiments.sweep --config=bowl.py:smoke --methods=act,egomimic --seeds=0 \
    --episodes=3 --episode_s=2 --out=/tmp/sweep_smoke    # CPU-sized, simulated data built first
  python -m experiments.sweep --config=laundry.py --data=all:ROBOT_DATASET:HAND_DATASET \
    --shirt_colors=train,heldout --out=sweeps/laundry    # and the unseen shirt colors

The config's task is what is trained and evaluated (bowl, laundry, groceries), with its env
settings (episode length, laundry's shirt colors); --episodes defaults to the paper's 5 per
placement of the task (eval/conditions.py), --episode_s to the config's.
--shirt_colors=train,heldout evaluates laundry's runs with both palettes, a column each (the
unseen-color test), while they train on the config's palette (--config.env.shirt_colors=heldout
would collect and train on the held-out colors too). The paper's Table I has all three tasks as
columns: --columns=LABEL:EVAL_DIR (repeatable) adds other sweeps' evaluation folders to this
sweep's tables, e.g. after the laundry and groceries sweeps
  python -m experiments.sweep --config=bowl.py ... --out=sweeps/bowl \
    --columns="laundry (default):sweeps/laundry/eval_default" \
    --columns="groceries (default):sweeps/groceries/eval_default"

With simulated data still to collect (data.source="sim") and JAX's persistent compilation cache
on (JAX_COMPILATION_CACHE_DIR), the runs' train steps are compiled in child processes while the
data are collected, so that each run later loads its step from the cache (--nocompile_ahead:
not; egomimic_jax/train/precompile.py). Likewise, while the runs train, a child compiles the
evaluation's programs from untrained policies of the runs' specs (evaluate.compile_programs).

--data=LABEL:ROBOT_DATASET[:HAND_DATASET] (repeatable) names the data amounts: built dataset
folders (data_pipelines.build; experiments/scaling.py makes them by collection hours). Without it
the config's own data settings are used (label "config"). Config overrides (--config.train.steps=..)
apply to every run.

Layout under --out, and what a rerun skips:
  runs/<method>_<data>_s<seed>/   a cotrain workdir; skipped when its last stage's final
                                  checkpoint exists (a partial run resumes from its checkpoint)
  eval_<scene>[_<colors>_colors]/ experiments.evaluate's reports of every run; skipped when its
                                  summary.json is of the task and lists exactly the sweep's runs,
                                  each at the newest checkpoint it has
  table_i.*, table_ii.*           methods x scenes over all seeds (Markdown, CSV, JSON), with the
                                  task's cells (laundry: points, SR; groceries: + Open Bag)
"""

from __future__ import annotations

import json
import os
import pathlib
import shlex
import sys
import time

from absl import app, flags
from ml_collections import config_flags

from egomimic_jax.atomic_file import write_text_atomic
from experiments import config_loading



def define_flags() -> None:
  """The command line's flags (only when run as a script: scaling.py imports this module)."""
  config_flags.DEFINE_config_file("config", None,
                                  "Task config (bowl.py, laundry.py, groceries.py[:smoke]).")
  flags.DEFINE_list("methods", ["act", "egomimic_no_human", "egomimic"], "Methods.")
  flags.DEFINE_list("seeds", ["0"], "Training seeds.")
  flags.DEFINE_multi_string("data", [], "LABEL:ROBOT_DATASET[:HAND_DATASET] (repeatable).")
  flags.DEFINE_list("scenes", ["default"], "Scenes to evaluate in (default, new).")
  flags.DEFINE_list("shirt_colors", [], "Laundry: the shirt palettes to evaluate with (train, "
                    "heldout: the paper's unseen-color test), each scene's column once per "
                    "palette; the runs train on the config's env.shirt_colors (default: that "
                    "palette alone).")
  flags.DEFINE_integer("episodes", None, "Evaluation episodes per policy and scene (default: 5 "
                       "per placement of the task).")
  flags.DEFINE_float("episode_s", None, "Evaluation episode length (s; default: the config's).")
  flags.DEFINE_integer("videos", 1, "Episodes per policy recorded as MP4.")
  flags.DEFINE_integer("parallel", 1, "Runs trained at once, each in its own process sharing the "
                       "devices (experiments/train_processes.py); 1: one after the other here.")
  flags.DEFINE_multi_string("columns", [], "LABEL:EVAL_DIR (repeatable): more table columns; "
                            "a label of the sweep's own (bowl (default), ...) pools that folder "
                            "into its column.")
  flags.DEFINE_bool("compile_ahead", True, "With the persistent compilation cache on "
                    "(JAX_COMPILATION_CACHE_DIR): compile the runs' train steps while simulated "
                    "data are collected (--parallel at a time), and the evaluation's programs "
                    "while the runs train.")
  flags.DEFINE_string("out", None, "Sweep folder.")


def parse_data(entries) -> dict:
  """['LABEL:ROBOT[:HAND]'] -> {label: (robot_dataset, hand_dataset or '')}; [] -> config's own."""
  out = {}
  for e in entries:
    parts = e.split(":")
    if len(parts) not in (2, 3) or not parts[0] or not parts[1]:
      raise ValueError(f"--data={e!r}: expected LABEL:ROBOT_DATASET[:HAND_DATASET]")
    if parts[0] in out:
      raise ValueError(f"--data: label {parts[0]!r} given twice")
    out[parts[0]] = (parts[1], parts[2] if len(parts) == 3 else "")
  return out or {"config": None}


def parse_columns(entries) -> dict:
  """['LABEL:EVAL_DIR'] -> {label: [eval folder, ...]}; the label is everything before the last
  ':'. A label given twice pools its folders into one column (eval/pooling.py: evaluations of
  the same episodes, e.g. methods evaluated in two sittings)."""
  out: dict = {}
  for e in entries:
    label, sep, folder = e.rpartition(":")
    if not sep or not label or not folder:
      raise ValueError(f"--columns={e!r}: expected LABEL:EVAL_DIR")
    if not (pathlib.Path(folder) / "summary.json").is_file():
      raise ValueError(f"--columns={e!r}: {folder} has no summary.json (an evaluation folder)")
    out.setdefault(label, []).append(pathlib.Path(folder))
  return out


def run_config(base, method: str, seed: int, data):
  """A copy of the config for one run: method, seed and (data=(robot, hand)) its datasets."""
  from egomimic_jax.train import methods  # noqa: PLC0415

  c = _with_method(base, method, seed)
  if data is not None:
    robot, hand = data
    c.data.source = "tfds"
    c.data.robot_dataset = robot
    c.data.hand_dataset = hand
    if methods.get(method).hand and c.data.get("hand") is not False and not hand:
      raise ValueError(f"method {method!r} trains on human data: data amount {data} has no hand "
                       "dataset (LABEL:ROBOT:HAND)")
  else:
    from experiments import sim_data  # noqa: PLC0415
    c = sim_data.resolve(c)  # data.source=sim: the simulated datasets, built once, shared
  return c


def run_configs(base, plan: dict) -> dict:
  """{workdir: run_config(base, *plan[workdir])} in plan's order. Runs on human data resolve
  first: when the simulated data are to be collected, the first resolve then collects both
  datasets, so the robot dataset can build while the human recordings are collected
  (experiments.sim_data); a robot-only run first would build it alone, before them."""
  from egomimic_jax.train import methods  # noqa: PLC0415

  def on_hand(workdir) -> bool:
    method, seed, _ = plan[workdir]
    return bool(methods.resolve(_with_method(base, method, seed)).data.hand)

  order = sorted(plan, key=lambda w: not on_hand(w))  # stable: plan's order otherwise
  resolved = {w: run_config(base, *plan[w]) for w in order}
  return {w: resolved[w] for w in plan}


def _with_method(base, method: str, seed: int):
  import ml_collections  # noqa: PLC0415

  c = ml_collections.ConfigDict(base.to_dict())
  c.method, c.seed = method, int(seed)
  return c


def cache_on() -> bool:
  """Whether JAX's persistent compilation cache is set (where compiling ahead leaves programs)."""
  import jax  # noqa: PLC0415 (its config only: no device is used here)

  return bool(os.environ.get("JAX_COMPILATION_CACHE_DIR") or jax.config.jax_compilation_cache_dir)


def compile_eval_job(config_dicts: list, kwargs: dict) -> None:
  """evaluate.compile_programs of the runs' configs (a background job's target)."""
  import ml_collections  # noqa: PLC0415

  from experiments import evaluate  # noqa: PLC0415

  info = evaluate.compile_programs([ml_collections.ConfigDict(d) for d in config_dicts], **kwargs)
  print(f"compiled {len(info.get('groups', []))} evaluation program(s) in "
        f"{info.get('wall_s', 0):.0f} s", flush=True)


def compile_eval_ahead(runs: dict, out_dir, kwargs: dict):
  """train_processes.Background compiling the evaluation into out_dir (evaluate_all's kwargs) while
  unfinished runs train, when the persistent cache is on; else None. A run left to train ends at a
  checkpoint no earlier evaluation saw, so the evaluation runs again after training (evaluated)."""
  from experiments import train_processes  # noqa: PLC0415

  if not cache_on() or all(is_finished(c, w) for w, c in runs.items()):
    return None
  job = (str(out_dir), pathlib.Path(out_dir).parent / "compile_eval.log", compile_eval_job,
         ([c.to_dict() for c in runs.values()], kwargs))
  return train_processes.Background([job], 1, verb="compiling the evaluation ahead",
                                    niceness=train_processes.AHEAD_NICENESS)


def program_key(config) -> str:
  """What a run's train steps are a function of: its config but the seed (a step input) and the
  dataset folders (read by the loader alone: the shapes are the config's, loop.make_sources
  checks them), so runs that differ only in those compile one program."""
  d = config.to_dict()
  d["seed"] = None
  d["data"] = {k: v for k, v in d.get("data", {}).items()
               if k not in ("robot_dataset", "hand_dataset", "sim")}
  return json.dumps(d, sort_keys=True, default=str)


def compile_steps_ahead(runs: dict, processes: int):
  """train_processes.precompiling over the distinct programs (program_key) of the unfinished runs
  of {workdir: config} when the persistent compilation cache is on; else None (nowhere to keep
  what is compiled, or nothing left to compile)."""
  from experiments import train_processes  # noqa: PLC0415

  if not cache_on():
    return None
  todo, programs = {}, set()
  for workdir, c in runs.items():
    if is_finished(c, workdir):
      continue
    key = program_key(c)
    if key not in programs:
      todo[workdir] = c
      programs.add(key)
  return train_processes.precompiling(todo, processes) if todo else None


def compile_ahead(base, plan: dict, processes: int):
  """compile_steps_ahead over the runs of `plan` ({workdir: (method, seed, data)}) whose
  simulated data are still to be collected (with given datasets there is no collection to
  overlap with); None when there are none."""
  from experiments import sim_data  # noqa: PLC0415

  todo = {}
  for workdir, (method, seed, d) in plan.items():
    c = _with_method(base, method, seed)
    if d is None and sim_data.needs_collection(c):
      todo[workdir] = c
  return compile_steps_ahead(todo, processes) if todo else None


def is_finished(config, workdir) -> bool:
  """Whether a cotrain workdir holds its last stage's final checkpoint (and its summary)."""
  from egomimic_jax.train import methods  # noqa: PLC0415

  workdir = pathlib.Path(workdir)
  last = methods.stages(methods.resolve(config))[-1]
  return ((workdir / "summary.md").is_file()
          and (workdir / "checkpoints" / last.name / str(last.steps)).is_dir())


def train_all(runs: dict, parallel: int = 1, ready=None, poll_s: float = 1.0) -> None:
  """{workdir: config}: trains every unfinished run (resuming partial ones), `parallel` at once
  in child processes when more than 1. ready: optional callable(workdir) -> bool; a run starts
  once it says True (train_processes.train_in_processes; here, the runs in order)."""
  todo = {}
  for workdir, config in runs.items():
    if is_finished(config, workdir):
      print(f"{workdir}: finished, skipped", flush=True)
    else:
      todo[workdir] = config
  if parallel > 1 and len(todo) > 1:
    from experiments import train_processes  # noqa: PLC0415

    train_processes.train_in_processes(todo, min(parallel, len(todo)), ready=ready)
    return
  from egomimic_jax.train import loop  # noqa: PLC0415

  for workdir, config in todo.items():
    while ready is not None and not ready(workdir):
      time.sleep(poll_s)
    print(f"{workdir}: training {config.method} (seed {config.seed})", flush=True)
    loop.train(config, workdir)


def evaluated(out_dir, names, task: str, workdirs=None, settings: dict | None = None) -> bool:
  """Whether out_dir's summary (of `task`) lists exactly these run names and, given the runs'
  `workdirs` (in the order of `names`), evaluated each at the newest checkpoint it has now: a run
  trained further since (more steps, a resumed stage) is evaluated again, not reported from its
  older checkpoint. settings: {summary info field: value} the evaluation is asked with (scene,
  layout, seed, episodes, ...; a None value is not checked): a summary of other episodes is
  stale too."""
  from egomimic_jax.eval import policies  # noqa: PLC0415

  summary = pathlib.Path(out_dir) / "summary.json"
  if not summary.is_file():
    return False
  prev = json.loads(summary.read_text())
  if (sorted(p["name"] for p in prev["policies"]) != sorted(names)
          or prev.get("task", "bowl") != task):
    return False
  info = prev.get("info", {})
  for key, want in (settings or {}).items():
    if want is not None and info.get(key) != want:
      print(f"{summary}: info.{key} is {info.get(key)!r}, asked {want!r}: evaluating again",
            flush=True)
      return False
  if workdirs is None:
    return True
  steps = {n: c.get("step") for n, c in info.get("checkpoints", {}).items()}
  return all(steps.get(n) == policies.latest_step(w) for n, w in zip(names, workdirs))


def evaluate_all(workdirs, out_dir, scene: str, task: str = "bowl", **kwargs) -> pathlib.Path:
  """experiments.evaluate of every run on `task` into out_dir, unless its summary (of that task)
  already lists them all at their newest checkpoints."""
  from experiments import evaluate  # noqa: PLC0415

  out_dir = pathlib.Path(out_dir)
  names = [pathlib.Path(w).name for w in workdirs]
  asked = dict(scene=scene, layout=kwargs.get("layout", "grid"), seed=kwargs.get("seed", 0),
               episodes=kwargs.get("episodes"), episode_s=kwargs.get("episode_s"),
               **{k: v for k, v in (kwargs.get("options") or {}).items()})
  rcfg = kwargs.get("rollout_config")
  if rcfg is not None:
    asked.update(infer_every_s=rcfg.infer_every_s, execute_s=rcfg.execute_s,
                 ensemble=rcfg.ensemble)
  if evaluated(out_dir, names, task, workdirs, settings=asked):
    print(f"{out_dir}: evaluated at every run's newest checkpoint, skipped", flush=True)
    return out_dir
  evaluate.run([str(w) for w in workdirs], out_dir, task=task, names=names, scene=scene, **kwargs)
  return out_dir


def eval_dir_name(scene: str, options: dict) -> str:
  """eval_<scene>, and laundry's non-training shirt colors: eval_default_heldout_colors."""
  colors = options.get("shirt_colors", "train")
  return f"eval_{scene}" if colors == "train" else f"eval_{scene}_{colors}_colors"


def evaluations(settings: dict, scenes, shirt_colors=()) -> list[tuple[str, str, str, dict]]:
  """(column label, folder name, scene, env options) of every evaluation of a sweep: each scene,
  and for laundry each shirt palette of `shirt_colors` (empty: the config's, in `settings`)."""
  from experiments import evaluate  # noqa: PLC0415

  task, options = settings["task"], dict(settings["options"])
  if shirt_colors and task != "laundry":
    raise ValueError(f"--shirt_colors={','.join(shirt_colors)}: the task is {task!r}; only "
                     "laundry has shirt palettes")
  palettes = list(shirt_colors) or [options.get("shirt_colors", "train")]
  if shirt_colors:  # before any training, not at the evaluation's env
    from egomimic_jax.sim import laundry_env  # noqa: PLC0415

    unknown = [p for p in palettes if p not in laundry_env.SHIRT_PALETTES]
    if unknown:
      raise ValueError(f"--shirt_colors={','.join(shirt_colors)}: {', '.join(unknown)} unknown; "
                       f"expected some of {', '.join(laundry_env.SHIRT_PALETTES)}")
  out = []
  for scene in scenes:
    for colors in palettes:
      opts = dict(options, shirt_colors=colors) if task == "laundry" else options
      out.append((evaluate.column_label(task, scene, opts), eval_dir_name(scene, opts), scene,
                  opts))
  return out


def write_tables(out, eval_dirs: dict) -> dict:
  """Table I and II over every evaluation ({column label: eval folder or [folders of the same
  episodes]}) into `out`, and paired.{md,csv,json}: in each column, every two policies of the
  tables' methods on the same episodes (eval/paired.py; later rows minus earlier ones, e.g.
  EgoMimic - ACT)."""
  from egomimic_jax.eval import pooling, report  # noqa: PLC0415

  columns = {label: pooling.load_column([d] if isinstance(d, (str, pathlib.Path)) else d)
             for label, d in eval_dirs.items()}
  out = pathlib.Path(out)
  paths = {}
  for key, rows in (("table_i", report.TABLE_I), ("table_ii", report.TABLE_II)):
    cells, records = report.method_table(columns, rows)
    if not cells:
      continue
    write_text_atomic(out / f"{key}.md", report.markdown(cells))
    report.write_csv(out / f"{key}.csv", records)
    report.write_json(out / f"{key}.json", records)
    paths[key] = out / f"{key}.md"
    print(f"{key}:\n{report.markdown(cells)}")
  records, lines = report.paired_by_column(columns)
  if records:
    write_text_atomic(out / "paired.md", "\n".join(lines))
    report.write_csv(out / "paired.csv", records)
    report.write_json(out / "paired.json", records)
    paths["paired"] = out / "paired.md"
    print("paired:\n" + "\n".join(lines))
  else:  # an earlier call's, of other folders
    for ext in ("md", "csv", "json"):
      (out / f"paired.{ext}").unlink(missing_ok=True)
  return paths


def main(argv):
  del argv
  from egomimic_jax.eval import rollout  # noqa: PLC0415
  from experiments import evaluate  # noqa: PLC0415

  from experiments import train_processes  # noqa: PLC0415

  F = flags.FLAGS
  if F.parallel > 1:  # before this process's first device use (the simulated data's collection)
    os.environ.update(train_processes.child_environment(F.parallel))
  out = pathlib.Path(F.out)
  data = parse_data(F.data)
  more = parse_columns(F.columns)
  plan = {out / "runs" / f"{method}_{label}_s{seed}": (method, int(seed), d)
          for label, d in data.items() for method in F.methods for seed in F.seeds}
  with train_processes.beside(compile_ahead(F.config, plan, F.parallel)
                             if F.compile_ahead else None):
    runs = run_configs(F.config, plan)  # collects the simulated data
  rcfg = rollout.RolloutConfig(video_episodes=F.videos)
  command = "python -m experiments.sweep " + shlex.join(sys.argv[1:])
  settings = evaluate.task_settings(F.config, episode_s=F.episode_s)
  del settings["scene"]  # the sweep's --scenes
  columns = evaluations(settings, F.scenes, F.shirt_colors)
  _, first_dir, first, first_options = columns[0]  # every scene runs the same programs
  ahead = (compile_eval_ahead(runs, out / first_dir,
                              dict(settings, scene=first, options=first_options,
                                   episodes=F.episodes, rollout_config=rcfg))
           if F.compile_ahead else None)
  with train_processes.beside(ahead):
    train_all(runs, F.parallel)
  evals = {}
  for label, folder, scene, options in columns:
    evals[label] = evaluate_all(list(runs), out / folder, scene, **dict(settings, options=options),
                                episodes=F.episodes, rollout_config=rcfg, command=command)
  tables = {label: [folder] for label, folder in evals.items()}
  for label, folders in more.items():  # a label of the sweep's own pools with its column
    tables.setdefault(label, []).extend(folders)
  write_tables(out, tables)


if __name__ == "__main__":
  define_flags()
  flags.mark_flags_as_required(["config", "out"])
  app.run(main, argv=config_loading.resolve_argv(sys.argv))
