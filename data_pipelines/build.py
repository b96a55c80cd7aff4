"""Builds the robot dataset of a task from a collection folder.

  python -m data_pipelines.build --config=bowl.py --robot=/data/bowl_collection --out=/data/tfds

--config names the task: a config file (a path, or a bare name looked up in experiments/configs/,
as experiments.collect resolves it) whose `task` field picks the builder config, or the task name
itself (`--config=bowl`). Output, under --out (a TFDS data_dir):

  <out>/robot_dataset/<task>/1.1.0/   array_record shards, dataset_info.json, features.json
                                     norm_stats.json    train-split statistics (NormStats)
                                     calibration.json   the rig calibration the steps were made with
                                     build_report.json  episodes read / skipped (with the error),
                                                        steps per split, zlib bytes per frame
                                                        (head, wrist, head mask),
                                                        bytes on disk (and per step)

The dataset is built in a temporary folder beside its final place and renamed at the end, so a
failed or interrupted build leaves nothing under the final name (and an older build stays until a
new one is complete).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import pathlib
import shutil
import sys
import time

import tensorflow_datasets as tfds
from tqdm import tqdm

from data_pipelines import robot_dataset

# data_pipelines may not import experiments (DESIGN.md 2), so bare config names are looked up here.
CONFIG_DIR = pathlib.Path(__file__).resolve().parent.parent / "experiments" / "configs"
NORM_STATS, REPORT = "norm_stats.json", "build_report.json"


def resolve_task(value: str) -> str:
  """--config value (path[:variant], bare config file name, or task name) -> task name."""
  path = value.partition(":")[0]
  if not os.path.exists(path) and (CONFIG_DIR / path).exists():
    path = str(CONFIG_DIR / path)
  if os.path.exists(path):
    spec = importlib.util.spec_from_file_location("_build_config", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return str(module.get_config().task)
  names = [c.name for c in robot_dataset.RobotDataset.BUILDER_CONFIGS]
  task = path[:-3] if path.endswith(".py") else path
  if task not in names:
    raise SystemExit(f"--config={value}: no such config file, and not a task ({', '.join(names)})")
  return task


def dataset_dir(out, task: str) -> pathlib.Path:
  """Where build() puts a task's dataset (what the loader and tfds.builder_from_directory read)."""
  return pathlib.Path(out) / robot_dataset.NAME / task / str(robot_dataset.RobotDataset.VERSION)


def build(robot_dir, out, task: str = "bowl",
          val_fraction: float = robot_dataset.DEFAULT_VAL_FRACTION, progress: bool = True) -> dict:
  """Builds robot_dataset/<task> from `robot_dir` into data_dir `out` -> the build report."""
  robot_dir, out = pathlib.Path(robot_dir), pathlib.Path(out)
  final = dataset_dir(out, task)
  final.parent.mkdir(parents=True, exist_ok=True)
  tmp = final.parent / f".build-{final.name}-{os.getpid()}"
  shutil.rmtree(tmp, ignore_errors=True)
  n_files = len(list(robot_dir.glob("*.hdf5")))
  bar = tqdm(total=n_files, desc=f"{robot_dataset.NAME}/{task}", unit="episode",
             disable=not progress, dynamic_ncols=True)

  def step(path, ok):
    bar.update(1)
    bar.set_postfix_str(("" if ok else "skipped ") + path.name)

  t0 = time.perf_counter()
  tfds.disable_progress_bar()  # one bar over episodes instead of TFDS's per-shard ones
  try:
    builder = robot_dataset.RobotDataset(config=task, data_dir=tmp, file_format="array_record",
                                         val_fraction=val_fraction, progress=step)
    builder.download_and_prepare(download_dir=str(tmp / "downloads"),
                                 download_config=tfds.download.DownloadConfig(
                                     manual_dir=str(robot_dir)))
    built = pathlib.Path(builder.data_dir)
    stats = builder.train_stats.finalize("robot")
    stats.save(built / NORM_STATS)
    # Masking and projections need the camera and the arms' bases; the head images keep K.
    shutil.copyfile(robot_dir / robot_dataset.CALIBRATION, built / robot_dataset.CALIBRATION)
    r = builder.report
    r.update(task=task, robot_dir=str(robot_dir.resolve()), val_fraction=val_fraction,
             build_s=round(time.perf_counter() - t0, 3))
    frames = max(r["steps"], 1)
    r["head_bytes_per_frame"] = r.pop("head_frame_bytes") / frames
    r["wrist_bytes_per_frame"] = r.pop("wrist_frame_bytes") / frames / 2
    r["mask_bytes_per_frame"] = r.pop("mask_frame_bytes") / frames
    r["dataset_bytes"] = sum(p.stat().st_size for p in built.iterdir() if p.is_file())
    r["dataset_bytes_per_step"] = r["dataset_bytes"] / frames
    r["dataset_dir"] = str(final)
    (built / REPORT).write_text(json.dumps(r, indent=1))
    old = final.with_name(final.name + f".old-{os.getpid()}")
    if final.exists():
      final.rename(old)
    built.rename(final)
    shutil.rmtree(old, ignore_errors=True)
  finally:
    bar.close()
    shutil.rmtree(tmp, ignore_errors=True)
  return r


def main(argv=None) -> int:
  p = argparse.ArgumentParser(prog="python -m data_pipelines.build", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--config", required=True, help="config file (bowl.py) or task name")
  p.add_argument("--robot", required=True, help="robot collection folder (*.hdf5 + calibration)")
  p.add_argument("--out", required=True, help="TFDS data_dir to write into")
  p.add_argument("--val_fraction", type=float, default=robot_dataset.DEFAULT_VAL_FRACTION)
  a = p.parse_args(argv)
  report = build(a.robot, a.out, resolve_task(a.config), a.val_fraction)
  brief = {k: report[k] for k in ("episodes_read", "episodes_skipped", "steps", "steps_per_split",
                                  "head_bytes_per_frame", "wrist_bytes_per_frame",
                                  "mask_bytes_per_frame", "dataset_bytes", "dataset_bytes_per_step",
                                  "dataset_dir")}
  print(json.dumps(brief, indent=1))
  for s in report["skipped"]:
    print(f"skipped {s['file']}: {s['error']}", file=sys.stderr)
  return 0


if __name__ == "__main__":
  sys.exit(main())
