"""The paper's scaling experiment: is an hour of human data worth more than an hour of robot data?

  python -m experiments.scaling --config=bowl.py --robot_raw=data/bowl/robot \
    --hand_raw=data/bowl/aria --robot_hours=2 --extra_hours=1 --human_hours=0,0.5,1 --seeds=0 \
    --episodes=45 --out=sweeps/scaling

Hours are collection time, summed from each raw episode's collection_time_s (the robot HDF5
attribute, the human recording's <name>_episode.json; data_pipelines/collection_time.py): episodes
are taken in name order until the hours are reached. Runs:
  ACT on robot_hours + extra_hours of robot data                        (3 h robot)
  EgoMimic on robot_hours of robot data + h of human data, each h in human_hours
                                                                         (h = 0: EgoMimic w/o human)
so "EgoMimic 2 h robot + 1 h human vs ACT 3 h robot" is the paper's comparison and the EgoMimic
runs give points as a function of human hours at fixed robot hours. The config's task (bowl,
laundry, groceries) names the datasets built and the evaluation run (its env settings, the paper's
5 episodes per placement unless --episodes, the config's episode length unless --episode_s).

--layouts names the evaluations, each one batched program over every run: grid (the task's
placements, the paper's protocol), random (placements drawn like the collection's) and collected
(the collection's own scenes), each LAYOUT or LAYOUT:SEED (seed 0 unless given). On data this
small a policy can sit at the floor on the grid and score on placements like its data's (README,
"Results"), so `--layouts=grid,random:1` gives the comparison a second measure. --parallel trains
that many runs at once in child processes, --build_parallel builds that many datasets at once
beside them: each run starts training as soon as its own datasets are built.
With JAX's persistent compilation cache on (JAX_COMPILATION_CACHE_DIR), the runs' train steps
compile in child processes while the datasets build and the evaluation's programs while the runs
train, as in experiments/sweep.py (--nocompile_ahead: not); --compile_only compiles the train
steps and exits, before the raw folders exist (beside the collections: bench/gpu_suite.sh part 29).

One experiment can be made in several sittings: --only=act,egomimic_no_human trains and evaluates
those methods' runs here (building only the datasets they read), another sitting --only=egomimic
from the same collection (the collections repeat on a GPU: collect.deterministic), and

  python -m experiments.scaling --config=bowl.py --merge=SITTING_A,SITTING_B --layouts=... \
    --out=sweeps/scaling

writes the table and curves of every run of those experiment folders (each run evaluated on the
same episodes: the layout's seed), and scaling_sources.json: each dataset's digest (its
normalization statistics and shard sizes) in each folder that read it, so that a dataset two
sittings built is shown to hold the same data, or not.

Layout under --out, each step skipped on a rerun when its output is complete:
  raw/robot_<h>h, raw/human_<h>h   symlinked subsets of the raw folders
  data/robot_<h>h, data/human_<h>h TFDS datasets (data_pipelines.build)
  runs/<run>/                      cotrain workdirs (experiments/sweep.py decides what is finished)
  eval_default/                    the grid's evaluation of every run (experiments.evaluate);
  eval_default_<layout>_s<seed>/   another layout's (eval_new... with --scene=new)
  runs.json                        the runs trained here, their hours and their datasets' digests
  scaling.{md,csv,json}            the table, a row per configuration and layout
  scaling.png, scaling_<layout>_s<seed>.png  the curve on the first layout, on each other one
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pathlib
import shlex
import sys

from absl import app, flags
from ml_collections import config_flags

from egomimic_jax.atomic_file import write_text_atomic
from experiments import config_loading



def define_flags() -> None:
  """The command line's flags (only when run as a script)."""
  config_flags.DEFINE_config_file("config", None,
                                  "Task config (bowl.py, laundry.py, groceries.py[:smoke]).")
  flags.DEFINE_string("robot_raw", None, "Robot collection folder (experiments.collect).")
  flags.DEFINE_string("hand_raw", None, "Human recordings folder (collect --embodiment=hand).")
  flags.DEFINE_float("robot_hours", 2.0, "Robot hours of every EgoMimic run.")
  flags.DEFINE_float("extra_hours", 1.0, "Robot hours ACT gets on top.")
  flags.DEFINE_list("human_hours", ["0", "0.5", "1"], "Human hours of the curve.")
  flags.DEFINE_list("seeds", ["0"], "Training seeds.")
  flags.DEFINE_enum("scene", "default", ["default", "new"], "Evaluation scene.")
  flags.DEFINE_integer("episodes", None, "Evaluation episodes per policy (default: 5 per "
                       "placement of the task).")
  flags.DEFINE_float("episode_s", None, "Evaluation episode length (s; default: the config's).")
  flags.DEFINE_list("layouts", ["grid"], "Evaluations, each LAYOUT[:SEED] of grid, random, "
                    "collected (seed 0 unless given).")
  flags.DEFINE_integer("parallel", 1, "Runs trained at once in child processes.")
  flags.DEFINE_integer("build_parallel", 1, "Datasets built at once in child processes.")
  flags.DEFINE_integer("videos", 1, "Episodes per policy recorded as MP4.")
  flags.DEFINE_bool("compile_ahead", True, "With the persistent compilation cache on "
                    "(JAX_COMPILATION_CACHE_DIR): compile the runs' train steps while the "
                    "datasets build (--parallel at a time), and the evaluation's programs while "
                    "the runs train.")
  flags.DEFINE_bool("compile_only", False, "Only compile the runs' train steps into the "
                    "persistent cache (--parallel at a time) and exit: needs no raw episode, so "
                    "it can run while the collections are made.")
  flags.DEFINE_list("only", [], f"Methods whose runs are trained and evaluated here, of "
                    f"{', '.join(METHODS)} (default: all).")
  flags.DEFINE_list("merge", [], "Experiment folders (each with runs.json and its evaluations) "
                    "whose runs make one table: nothing is built, trained or evaluated.")
  flags.DEFINE_string("out", None, "Experiment folder.")


METHODS = ("act", "egomimic_no_human", "egomimic")


def parse_only(entries) -> tuple[str, ...]:
  """--only entries -> the methods trained here (all of METHODS when none); ValueError names a
  bad entry."""
  bad = [e for e in entries if e not in METHODS]
  if bad:
    raise ValueError(f"--only={','.join(entries)}: {bad} not among {', '.join(METHODS)}")
  return tuple(m for m in METHODS if m in entries) or METHODS


def hours_label(h: float) -> str:
  return f"{h:g}h".replace(".", "p")


LAYOUTS = ("grid", "random", "collected")


def parse_layouts(entries) -> list[tuple[str, int]]:
  """['grid', 'random:1'] -> [('grid', 0), ('random', 1)]; ValueError names a bad entry."""
  out = []
  for e in entries:
    layout, _, seed = str(e).partition(":")
    if layout not in LAYOUTS or (seed and not seed.lstrip("-").isdigit()):
      raise ValueError(f"--layouts entry {e!r}: expected LAYOUT[:SEED], LAYOUT one of "
                       f"{', '.join(LAYOUTS)}")
    out.append((layout, int(seed or 0)))
  if not out or len(set(out)) != len(out):
    raise ValueError(f"--layouts={','.join(map(str, entries))}: expected one or more distinct "
                     "entries")
  return out


def layout_label(layout: str, seed: int) -> str:
  """The grid at seed 0 is the paper's protocol ('grid'); others carry their seed."""
  return "grid" if (layout, seed) == ("grid", 0) else f"{layout}_s{seed}"


def eval_dir_name(scene: str, options: dict, layout: str, seed: int) -> str:
  from experiments import sweep  # noqa: PLC0415

  base = sweep.eval_dir_name(scene, options)
  label = layout_label(layout, seed)
  return base if label == "grid" else f"{base}_{label}"


def _build(subset: str, data_dir: str, task: str, embodiment: str, options: dict) -> None:
  """One dataset's build (a child's target: module level, plain arguments)."""
  from data_pipelines import build  # noqa: PLC0415

  build.build(subset, data_dir, task, embodiment=embodiment, **options)


def dataset(raw, kind: str, h: float, out: pathlib.Path, config,
            jobs: list | None = None) -> tuple[str, float]:
  """The TFDS dataset of the first `h` hours of a raw folder -> (its folder, hours it holds).
  Built here unless `jobs` is a list: then its build is appended to it as a job (label, log,
  target, args: building(), train_processes.Background), unless already listed."""
  from data_pipelines import build, collection_time  # noqa: PLC0415

  eps = (collection_time.robot_episodes(raw) if kind == "robot"
         else collection_time.hand_episodes(raw))
  take = collection_time.take_hours(eps, h, where=str(raw))
  label = f"{kind}_{hours_label(h)}"
  embodiment = "robot" if kind == "robot" else "hand"
  final = build.dataset_dir(out / "data" / label, config.task, embodiment)
  if not final.is_dir():
    subset = collection_time.link_subset(take, out / "raw" / label, raw,
                                         collection_time.ROBOT_SHARED if kind == "robot" else ())
    options = {} if kind == "robot" else {"image_hw": tuple(config.data.head_hw)}
    args = (str(subset), str(out / "data" / label), config.task, embodiment, options)
    if jobs is None:
      _build(*args)
    elif all(j[0] != label for j in jobs):
      jobs.append((label, out / "data" / f"{label}_build.log", _build, args))
  return str(final), collection_time.hours(take)


def _with_readers(jobs: list, at_once: int) -> list:
  """dataset()'s jobs, each build reading its episodes in its share of the host's cores when
  `at_once` builds run together (episode_dataset.auto_readers)."""
  from data_pipelines.episode_dataset import auto_readers  # noqa: PLC0415

  readers = auto_readers(max(1, min(at_once, len(jobs))))
  return [(label, log, target, (*args[:-1], dict(args[-1], readers=readers)))
          for label, log, target, args in jobs]


def runs_of(config, out: pathlib.Path, robot_h: float, extra_h: float, human_hs, seeds, robot,
            more, hands: dict) -> list[dict]:
  """[{name, method, robot_h, human_h, config, workdir}]: ACT on `more`, EgoMimic on `robot` and
  each of `hands` ({human hours: dataset}) or none; each dataset a (folder, hours it holds)."""
  from experiments import sweep  # noqa: PLC0415

  runs = []
  for seed in seeds:
    name = f"act_robot{hours_label(robot_h + extra_h)}_s{seed}"
    runs.append(dict(name=name, method="act", robot_h=more[1], human_h=0.0,
                     config=sweep.run_config(config, "act", seed, (more[0], ""))))
    for h in human_hs:
      if h > 0:
        hand, hand_have = hands[h]
        method, data = "egomimic", (robot[0], hand)
      else:
        hand_have, method, data = 0.0, "egomimic_no_human", (robot[0], "")
      name = f"{method}_robot{hours_label(robot_h)}_human{hours_label(h)}_s{seed}"
      runs.append(dict(name=name, method=method, robot_h=robot[1], human_h=hand_have,
                       config=sweep.run_config(config, method, seed, data)))
  for r in runs:
    r["workdir"] = out / "runs" / r["name"]
  return runs


def compile_only(config, out: pathlib.Path, robot_h: float, extra_h: float, human_hs, seeds,
                 processes: int, only=METHODS) -> int:
  """Compiles the runs' train steps into the persistent cache (`processes` at a time) and
  returns how many distinct programs it compiled, before any raw episode exists: the steps'
  shapes are the config's, no dataset is read (train/precompile.py), so this can run beside the
  collections. Raises ValueError without the persistent cache (nowhere to keep them)."""
  from experiments import sweep, train_processes  # noqa: PLC0415

  if not sweep.cache_on():
    raise ValueError("--compile_only: JAX's persistent compilation cache is off (set "
                     "JAX_COMPILATION_CACHE_DIR): the compiled steps would be lost")
  unbuilt = (str(out / "data" / "unbuilt"), 0.0)  # never read: program_key leaves data out
  runs = [r for r in runs_of(config, out, robot_h, extra_h, human_hs, seeds, unbuilt, unbuilt,
                             {h: unbuilt for h in human_hs if h > 0}) if r["method"] in only]
  job = sweep.compile_steps_ahead({r["workdir"]: r["config"] for r in runs}, processes)
  with train_processes.beside(job):
    pass
  return 0 if job is None else len(job.started)


def planned(config, out: pathlib.Path, robot_raw, hand_raw, robot_h: float, extra_h: float,
            human_hs, seeds, only=METHODS) -> tuple[list[dict], list]:
  """The runs of the experiment ([{name, method, robot_h, human_h, config, workdir}]) of the
  methods in `only` and the builds of the datasets they read that are not built yet (dataset()'s
  jobs), none started: a raw folder no run of `only` reads is not opened."""
  jobs: list = []
  unread = (str(out / "data" / "unread"), 0.0)
  ego = ("egomimic" in only and any(h > 0 for h in human_hs)) or (
      "egomimic_no_human" in only and 0.0 in human_hs)
  robot = dataset(robot_raw, "robot", robot_h, out, config, jobs) if ego else unread
  more = (dataset(robot_raw, "robot", robot_h + extra_h, out, config, jobs) if "act" in only
          else unread)
  hands = {h: dataset(hand_raw, "human", h, out, config, jobs) if "egomimic" in only else unread
           for h in human_hs if h > 0}
  runs = runs_of(config, out, robot_h, extra_h, human_hs, seeds, robot, more, hands)
  return [r for r in runs if r["method"] in only], jobs


def _datasets(config) -> list[str]:
  d = config.data
  return [d.robot_dataset] + ([d.hand_dataset] if d.get("hand_dataset") else [])


@contextlib.contextmanager
def building(runs: list[dict], jobs: list, build_parallel: int = 1, compile_parallel: int = 0):
  """Builds `jobs` (planned()'s) around the block -> yields ready(workdir): whether that run's
  datasets are built and the train steps compiled ahead are done (it raises a failed build), for
  sweep.train_all, so each run starts training once its own data are there.

  build_parallel > 1: the builds run that many at once in child processes beside the block;
  else one after the other before it. compile_parallel > 0, with builds to do and JAX's
  persistent compilation cache on: the runs' train steps (each distinct program once,
  sweep.compile_steps_ahead) compile that many at a time in child processes at a lower CPU
  priority beside the builds, so that the trainings load them from the cache (on one H200,
  2026-12-25, three runs compiling at once took about 250 s before their first steps, after
  builds of 220 to 320 s). Whatever is left is waited for when the block ends, stopped if it
  raises."""
  from experiments import sweep, train_processes  # noqa: PLC0415

  ahead = (sweep.compile_steps_ahead({r["workdir"]: r["config"] for r in runs}, compile_parallel)
           if compile_parallel > 0 and jobs else None)
  builds = None
  configs = {pathlib.Path(r["workdir"]): r["config"] for r in runs}
  try:
    if build_parallel > 1 and len(jobs) > 1:
      builds = train_processes.Background(_with_readers(jobs, build_parallel),
                                          processes=build_parallel, verb="building",
                                          required=True)
    else:  # one after the other, here
      for _, _, target, args in _with_readers(jobs, 1):
        target(*args)

    def ready(workdir) -> bool:
      built = builds is None or builds.poll()
      if ahead is not None and not ahead.poll():
        return False
      missing = [d for d in _datasets(configs[pathlib.Path(workdir)])
                 if not pathlib.Path(d).is_dir()]
      if missing and built:  # every build has ended: waiting would never end
        raise RuntimeError(f"{workdir}: its datasets {missing} are not there after the builds")
      return not missing

    yield ready
    if builds is not None:
      builds.wait()
    if ahead is not None:
      ahead.wait()
  finally:
    for job in (builds, ahead):
      if job is not None:
        job.stop()


def plan(config, out: pathlib.Path, robot_raw, hand_raw, robot_h: float, extra_h: float,
         human_hs, seeds, build_parallel: int = 1, compile_parallel: int = 0,
         only=METHODS) -> list[dict]:
  """The runs of the experiment: [{name, method, robot_h, human_h, config, workdir}], once the
  datasets they read are built (planned(), then building() around nothing)."""
  runs, jobs = planned(config, out, robot_raw, hand_raw, robot_h, extra_h, human_hs, seeds, only)
  with building(runs, jobs, build_parallel, compile_parallel):
    pass
  return runs


def dataset_digest(folder) -> str | None:
  """A built dataset's content in one sha256 (hex): its normalization statistics and its splits'
  byte and shard sizes (zlib'd frames: any changed pixel changes a size), not its paths; None when
  it is not built."""
  folder = pathlib.Path(folder)
  try:
    stats = (folder / "norm_stats.json").read_bytes()
    info = json.loads((folder / "dataset_info.json").read_text())
  except FileNotFoundError:
    return None
  splits = sorted((x["name"], x.get("numBytes"), x.get("shardLengths")) for x in info["splits"])
  return hashlib.sha256(stats + json.dumps(splits).encode()).hexdigest()


def write_runs(out: pathlib.Path, runs: list[dict]) -> pathlib.Path:
  """runs.json: the runs trained here (name, method, hours) and each dataset they read, as a path
  under `out` with its digest, for --merge."""
  from egomimic_jax.eval import report  # noqa: PLC0415

  rows = [dict(name=r["name"], method=r["method"], robot_h=r["robot_h"], human_h=r["human_h"],
               datasets={os.path.relpath(d, out): dataset_digest(d)
                         for d in _datasets(r["config"])}) for r in runs]
  report.write_json(out / "runs.json", rows)
  return out / "runs.json"


def merge_inputs(dirs, eval_names: dict) -> tuple[list[dict], dict, dict]:
  """Several experiment folders -> (their runs, {layout label: [their evaluation folders]},
  {dataset: {folder: digest}} for every dataset and folder that read it). eval_names: {layout
  label: evaluation folder name}. ValueError naming the folder and file when one is missing."""
  runs, datasets, eval_dirs = [], {}, {label: [] for label in eval_names}
  for d in map(pathlib.Path, dirs):
    path = d / "runs.json"
    if not path.is_file():
      raise ValueError(f"--merge: {path} not found (expected an experiments.scaling folder whose "
                       "runs trained)")
    for r in json.loads(path.read_text()):
      runs.append(r)
      for name, digest in r.get("datasets", {}).items():
        datasets.setdefault(name, {})[str(d)] = digest
    for label, name in eval_names.items():
      if not (d / name / "summary.json").is_file():
        raise ValueError(f"--merge: {d / name / 'summary.json'} not found (layout {label})")
      eval_dirs[label].append(d / name)
  return runs, eval_dirs, datasets


def _layout_rows(runs: list[dict], eval_dir, layout: str) -> tuple[list[dict], list[dict]]:
  """One layout's evaluation -> (rows: one per configuration, seeds pooled; table cells).
  eval_dir: one evaluation folder or several (--merge: each run in exactly one of them)."""
  from egomimic_jax.eval import report, tasks  # noqa: PLC0415

  folders = [eval_dir] if isinstance(eval_dir, (str, pathlib.Path)) else list(eval_dir)
  results, where = {}, {}
  for folder in folders:
    for r in report.load_results(folder):
      if r.name in results:
        raise ValueError(f"run {r.name} is evaluated in both {where[r.name]} and {folder}: "
                         "expected each run in one of the merged folders")
      results[r.name], where[r.name] = r, folder
  groups: dict = {}
  for r in runs:
    if r["name"] not in results:
      raise ValueError(f"run {r['name']}: no evaluation of it in {', '.join(map(str, folders))}")
    key = (r["method"], round(r["robot_h"], 3), round(r["human_h"], 3))
    groups.setdefault(key, []).append(results[r["name"]])
  rows, cells = [], []
  for (method, rh, hh), rs in groups.items():
    s = report.summarize(rs, name=method)
    stats = {k: v for k, v in s.items() if k not in ("per_condition", "name", "method")}
    rows.append(dict(method=method, robot_hours=rh, human_hours=hh, total_hours=rh + hh,
                     seeds=len(rs), layout=layout, **stats))
    cell = {"method": method, "robot h": f"{rh:.2f}", "human h": f"{hh:.2f}",
            "points (95% CI)": report.points_cell(s), "success (95% CI)": report.rate_cell(s)}
    # The task's other Table I cells (Groceries' Open Bag).
    cell.update({f"{label} (95% CI)": report.rate_cell(s, key)
                 for key, label in tasks.get(s["task"]).table if key not in ("points", "success")})
    cells.append({**cell, "episodes": s["n"], "layout": layout})
  return rows, cells


def write_outputs(out: pathlib.Path, runs: list[dict], eval_dirs) -> dict:
  """scaling.{md,csv,json} (one row per configuration and layout, seeds pooled) and the curves.
  eval_dirs: {layout label: evaluation folder, or a list of them} (one folder: the grid's)."""
  from egomimic_jax.eval import plots, report  # noqa: PLC0415

  if isinstance(eval_dirs, (str, pathlib.Path)):
    eval_dirs = {"grid": eval_dirs}
  rows, cells, pngs = [], [], {}
  for i, (layout, eval_dir) in enumerate(eval_dirs.items()):
    mine, my_cells = _layout_rows(runs, eval_dir, layout)
    rows += mine
    cells += my_cells
    curve = [(r["human_hours"], r) for r in mine
             if r["method"] in ("egomimic", "egomimic_no_human")]
    ref = next(((f"ACT, {r['robot_hours']:.2f} h robot", r) for r in mine
                if r["method"] == "act"), None)
    name = "scaling.png" if i == 0 else f"scaling_{layout}.png"
    pngs[layout] = plots.scaling_curve(
        curve, out / name, reference=ref,
        title=f"Points vs human data at fixed robot data ({layout})",
        label=f"EgoMimic, {curve[0][1]['robot_hours']:.2f} h robot" if curve else None)
  write_text_atomic(out / "scaling.md", report.markdown(cells))
  report.write_csv(out / "scaling.csv", rows)
  report.write_json(out / "scaling.json", rows)
  print(report.markdown(cells))
  return dict(table=out / "scaling.md", png=next(iter(pngs.values())), pngs=pngs)


def main(argv):
  del argv
  from egomimic_jax.eval import rollout  # noqa: PLC0415
  from experiments import evaluate, sweep, train_processes  # noqa: PLC0415

  F = flags.FLAGS
  out = pathlib.Path(F.out)
  layouts = parse_layouts(F.layouts)
  only = parse_only(F.only)
  if F.merge:
    return merge(F, out, layouts)
  if not F.compile_only:
    need = ["robot_raw"] + (["hand_raw"] if "egomimic" in only else [])
    missing = [f"--{n}" for n in need if not getattr(F, n)]
    if missing:
      raise app.UsageError(f"{', '.join(missing)} needed for the runs of {', '.join(only)}")
  if F.parallel > 1:  # before this process's first device use
    os.environ.update(train_processes.child_environment(F.parallel))
  human_hs = sorted(float(h) for h in F.human_hours)
  seeds = [int(s) for s in F.seeds]
  if F.compile_only:
    n = compile_only(F.config, out, F.robot_hours, F.extra_hours, human_hs, seeds, F.parallel,
                     only)
    print(f"compiled the train steps of {n} distinct programs", flush=True)
    return
  runs, jobs = planned(F.config, out, F.robot_raw, F.hand_raw, F.robot_hours, F.extra_hours,
                       human_hs, seeds, only)
  settings = evaluate.task_settings(F.config, episode_s=F.episode_s)
  del settings["scene"]  # --scene
  rcfg = rollout.RolloutConfig(video_episodes=F.videos)
  configs = {r["workdir"]: r["config"] for r in runs}
  first, first_seed = layouts[0]  # every layout runs the same programs
  ahead = (sweep.compile_eval_ahead(
      configs, out / eval_dir_name(F.scene, settings["options"], first, first_seed),
      dict(settings, scene=F.scene, episodes=F.episodes, layout=first, seed=first_seed,
           rollout_config=rcfg)) if F.compile_ahead else None)
  # Each run starts once its own datasets are built (the others still building beside it).
  with building(runs, jobs, F.build_parallel, F.parallel if F.compile_ahead else 0) as ready:
    with train_processes.beside(ahead):
      sweep.train_all(configs, F.parallel, ready=ready)
  write_runs(out, runs)
  command = "python -m experiments.scaling " + shlex.join(sys.argv[1:])
  eval_dirs = {}
  for layout, seed in layouts:
    folder = out / eval_dir_name(F.scene, settings["options"], layout, seed)
    eval_dirs[layout_label(layout, seed)] = sweep.evaluate_all(
        [r["workdir"] for r in runs], folder, F.scene, **settings, episodes=F.episodes,
        layout=layout, seed=seed, rollout_config=rcfg, command=command)
  write_outputs(out, runs, eval_dirs)


def merge(F, out: pathlib.Path, layouts) -> None:
  """--merge: the table and curves of the runs of several experiment folders (merge_inputs),
  and scaling_sources.json."""
  from egomimic_jax.eval import report  # noqa: PLC0415
  from experiments import evaluate  # noqa: PLC0415

  options = evaluate.task_settings(F.config, episode_s=F.episode_s)["options"]
  names = {layout_label(l, s): eval_dir_name(F.scene, options, l, s) for l, s in layouts}
  runs, eval_dirs, datasets = merge_inputs(F.merge, names)
  out.mkdir(parents=True, exist_ok=True)
  write_outputs(out, runs, eval_dirs)
  shared = {name: dict(digests=d, same=len(set(d.values())) == 1)
            for name, d in sorted(datasets.items())}
  report.write_json(out / "scaling_sources.json", dict(sources=list(F.merge), datasets=shared))
  for name, row in shared.items():
    if len(row["digests"]) > 1:
      print(f"{name}: read in {len(row['digests'])} folders, "
            f"{'the same data' if row['same'] else 'DIFFERENT data'}", flush=True)


if __name__ == "__main__":
  define_flags()
  flags.mark_flags_as_required(["config", "out"])
  app.run(main, argv=config_loading.resolve_argv(sys.argv))
