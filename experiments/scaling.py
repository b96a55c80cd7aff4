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

Layout under --out, each step skipped on a rerun when its output is complete:
  raw/robot_<h>h, raw/human_<h>h   symlinked subsets of the raw folders
  data/robot_<h>h, data/human_<h>h TFDS datasets (data_pipelines.build)
  runs/<run>/                      cotrain workdirs (experiments/sweep.py decides what is finished)
  eval_default/                    one batched evaluation of every run (experiments.evaluate)
  scaling.{md,csv,json}, scaling.png  the table and the curve
"""

from __future__ import annotations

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
  flags.DEFINE_integer("videos", 1, "Episodes per policy recorded as MP4.")
  flags.DEFINE_string("out", None, "Experiment folder.")


def hours_label(h: float) -> str:
  return f"{h:g}h".replace(".", "p")


def dataset(raw, kind: str, h: float, out: pathlib.Path, config) -> tuple[str, float]:
  """The TFDS dataset of the first `h` hours of a raw folder -> (its folder, hours it holds)."""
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
    build.build(subset, out / "data" / label, config.task, embodiment=embodiment, **options)
  return str(final), collection_time.hours(take)


def plan(config, out: pathlib.Path, robot_raw, hand_raw, robot_h: float, extra_h: float,
         human_hs, seeds) -> list[dict]:
  """The runs of the experiment: [{name, method, robot_h, human_h, config, workdir}], building the
  datasets they read."""
  from experiments import sweep  # noqa: PLC0415

  robot, robot_have = dataset(robot_raw, "robot", robot_h, out, config)
  more, more_have = dataset(robot_raw, "robot", robot_h + extra_h, out, config)
  runs = []
  for seed in seeds:
    name = f"act_robot{hours_label(robot_h + extra_h)}_s{seed}"
    runs.append(dict(name=name, method="act", robot_h=more_have, human_h=0.0,
                     config=sweep.run_config(config, "act", seed, (more, ""))))
    for h in human_hs:
      if h > 0:
        hand, hand_have = dataset(hand_raw, "human", h, out, config)
        method, data = "egomimic", (robot, hand)
      else:
        hand_have, method, data = 0.0, "egomimic_no_human", (robot, "")
      name = f"{method}_robot{hours_label(robot_h)}_human{hours_label(h)}_s{seed}"
      runs.append(dict(name=name, method=method, robot_h=robot_have, human_h=hand_have,
                       config=sweep.run_config(config, method, seed, data)))
  for r in runs:
    r["workdir"] = out / "runs" / r["name"]
  return runs


def write_outputs(out: pathlib.Path, runs: list[dict], eval_dir) -> dict:
  """scaling.{md,csv,json} (one row per configuration, seeds pooled) and scaling.png."""
  from egomimic_jax.eval import plots, report, tasks  # noqa: PLC0415

  results = {r.name: r for r in report.load_results(eval_dir)}
  groups: dict = {}
  for r in runs:
    key = (r["method"], round(r["robot_h"], 3), round(r["human_h"], 3))
    groups.setdefault(key, []).append(results[r["name"]])
  rows, cells = [], []
  for (method, rh, hh), rs in groups.items():
    s = report.summarize(rs, name=method)
    stats = {k: v for k, v in s.items() if k not in ("per_condition", "name", "method")}
    rows.append(dict(method=method, robot_hours=rh, human_hours=hh, total_hours=rh + hh,
                     seeds=len(rs), **stats))
    cell = {"method": method, "robot h": f"{rh:.2f}", "human h": f"{hh:.2f}",
            "points (95% CI)": report.points_cell(s), "success (95% CI)": report.rate_cell(s)}
    # The task's other Table I cells (Groceries' Open Bag).
    cell.update({f"{label} (95% CI)": report.rate_cell(s, key)
                 for key, label in tasks.get(s["task"]).table if key not in ("points", "success")})
    cells.append({**cell, "episodes": s["n"]})
  write_text_atomic(out / "scaling.md", report.markdown(cells))
  report.write_csv(out / "scaling.csv", rows)
  report.write_json(out / "scaling.json", rows)
  curve = [(r["human_hours"], r) for r in rows if r["method"] in ("egomimic", "egomimic_no_human")]
  ref = next(((f"ACT, {r['robot_hours']:.2f} h robot", r) for r in rows if r["method"] == "act"),
             None)
  png = plots.scaling_curve(curve, out / "scaling.png", reference=ref,
                            label=f"EgoMimic, {curve[0][1]['robot_hours']:.2f} h robot" if curve
                            else None)
  print(report.markdown(cells))
  return dict(table=out / "scaling.md", png=png)


def main(argv):
  del argv
  from egomimic_jax.eval import rollout  # noqa: PLC0415
  from experiments import evaluate, sweep  # noqa: PLC0415

  F = flags.FLAGS
  out = pathlib.Path(F.out)
  human_hs = sorted(float(h) for h in F.human_hours)
  runs = plan(F.config, out, F.robot_raw, F.hand_raw, F.robot_hours, F.extra_hours, human_hs,
              [int(s) for s in F.seeds])
  sweep.train_all({r["workdir"]: r["config"] for r in runs})
  settings = evaluate.task_settings(F.config, episode_s=F.episode_s)
  del settings["scene"]  # --scene
  eval_dir = sweep.evaluate_all([r["workdir"] for r in runs],
                                out / sweep.eval_dir_name(F.scene, settings["options"]), F.scene,
                                **settings, episodes=F.episodes,
                                rollout_config=rollout.RolloutConfig(video_episodes=F.videos),
                                command="python -m experiments.scaling " + shlex.join(sys.argv[1:]))
  write_outputs(out, runs, eval_dir)


if __name__ == "__main__":
  define_flags()
  flags.mark_flags_as_required(["config", "robot_raw", "hand_raw", "out"])
  app.run(main, argv=config_loading.resolve_argv(sys.argv))
