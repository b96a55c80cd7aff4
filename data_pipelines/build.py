"""Builds the robot and/or the hand dataset of a task from raw episode folders.

  python -m data_pipelines.build --config=bowl.py --robot=/data/bowl_collection --out=/data/tfds
  python -m data_pipelines.build --config=bowl.py --hand=/data/bowl_aria --out=/data/tfds
  python -m data_pipelines.build --config=bowl.py --robot=... --hand=... --out=/data/tfds
  python -m data_pipelines.build --config=laundry.py --robot=/data/laundry_collection --out=/data/tfds
  python -m data_pipelines.build --config=groceries.py --robot=... --out=/data/tfds

--config names the task (bowl, laundry, groceries): a config file (a path[:variant], or a bare
name looked up in experiments/configs/, as experiments.collect resolves it) whose `task` field
picks the builder config, or the task name itself (`--config=bowl`); episodes whose `task`
attribute (robot) or metadata (hand) names another task are skipped and listed in the report.
The hand images are rectified to the config's `data.head_hw` (what training reads; the loader does
not resize), or to --hand_hw, default (240, 320) for a bare task name. Output, under --out (a TFDS data_dir):

  <out>/robot_dataset/<task>/1.1.0/   array_record shards, dataset_info.json, features.json
                                     norm_stats.json    train-split statistics (NormStats)
                                     calibration.json   the rig calibration the steps were made with
                                     build_report.json  episodes read / skipped (with the error),
                                                        steps per split, zlib bytes per frame
                                                        (head, wrist, head mask),
                                                        bytes on disk (and per step)
  <out>/hand_dataset/<task>/1.0.0/    the same, with camera.json (the rectified pinhole) instead of
                                     calibration.json, and the frames each drop rule left out

Each dataset is built in a temporary folder beside its final place and renamed at the end, so a
failed or interrupted build leaves nothing under the final name (and an older build stays until a
new one is complete). An interrupted build resumes: the records of each episode read are kept in
.episodes-<version>/ beside the final place (episode_dataset.py, "resume"), a build of the same
folder with the same options reads them back instead of the episodes, and the folder is removed
once a build is complete (the temporary folders of builds whose process is gone too); while a
build runs the kept records take about the dataset's size again on disk. With both
--robot and --hand the robot dataset is built first; each is complete or absent on its own. One
JSON summary per built dataset is printed. On hosts of 8 cores or more the episodes are read in
worker processes (--readers, default from the cores), the records written in order by this one.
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

from data_pipelines import hand_dataset, robot_dataset
from data_pipelines.episode_dataset import DEFAULT_VAL_FRACTION

# data_pipelines may not import experiments (DESIGN.md 2), so bare config names are looked up here.
CONFIG_DIR = pathlib.Path(__file__).resolve().parent.parent / "experiments" / "configs"
NORM_STATS, REPORT = "norm_stats.json", "build_report.json"
BUILDERS = {"robot": robot_dataset.RobotDataset, "hand": hand_dataset.HandDataset}
NAMES = {"robot": robot_dataset.NAME, "hand": hand_dataset.NAME}


def load_config(value: str):
  """--config value (path[:variant] or bare config file name) -> its ConfigDict, or None when it
  names no config file."""
  path, _, variant = value.partition(":")
  if not os.path.exists(path) and (CONFIG_DIR / path).exists():
    path = str(CONFIG_DIR / path)
  if not os.path.exists(path):
    return None
  spec = importlib.util.spec_from_file_location("_build_config", path)
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module.get_config(variant or None)


def resolve_task(value: str) -> str:
  """--config value (path[:variant], bare config file name, or task name) -> task name."""
  config = load_config(value)
  if config is not None:
    return str(config.task)
  path = value.partition(":")[0]
  names = sorted({c.name for b in BUILDERS.values() for c in b.BUILDER_CONFIGS})
  task = path[:-3] if path.endswith(".py") else path
  if task not in names:
    raise SystemExit(f"--config={value}: no such config file, and not a task ({', '.join(names)})")
  return task


def dataset_dir(out, task: str, embodiment: str = "robot") -> pathlib.Path:
  """Where build() puts a task's dataset (what the loader and tfds.builder_from_directory read)."""
  return pathlib.Path(out) / NAMES[embodiment] / task / str(BUILDERS[embodiment].VERSION)


def episode_cache_dir(final: pathlib.Path) -> pathlib.Path:
  """Where a build of `final` keeps its episodes' records until it is complete."""
  return final.parent / f".episodes-{final.name}"


def _alive(pid: int) -> bool:
  try:
    os.kill(pid, 0)
  except ProcessLookupError:
    return False
  except PermissionError:
    return True
  return True


def _remove_orphans(final: pathlib.Path) -> None:
  """Removes the temporary folders (.build-<version>-<pid>) of builds of `final` whose process
  is gone (a killed build leaves its folder, as big as the dataset)."""
  prefix = f".build-{final.name}-"
  for d in final.parent.glob(prefix + "*"):
    pid = d.name[len(prefix):]
    if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
      shutil.rmtree(d, ignore_errors=True)


def _finish_report(r: dict, built: pathlib.Path) -> None:
  """Per-frame and on-disk bytes: zlib bytes of each image kind / records, files / records."""
  frames = max(r["steps"], 1)
  for k, v in r.pop("image_bytes").items():
    r[f"{k}_bytes_per_frame"] = v / frames
  r["dataset_bytes"] = sum(p.stat().st_size for p in built.iterdir() if p.is_file())
  r["dataset_bytes_per_step"] = r["dataset_bytes"] / frames
  if "frames" in r:  # a dataset of frames (hand): those the drop rules left out
    r["frames_dropped"] = r["frames"] - r["steps"]


def build(source_dir, out, task: str = "bowl", val_fraction: float = DEFAULT_VAL_FRACTION,
          progress: bool = True, embodiment: str = "robot", readers: int = 0,
          **options) -> dict:
  """Builds <embodiment>_dataset/<task> from `source_dir` into data_dir `out` -> the build report.

  readers: worker processes reading the episodes (episode_dataset.py; 0: auto_readers() for one
  build on the host; the records are the same for any number).
  options: the builder's own (hand: image_hw, point, min_chunk_valid).
  """
  source_dir, out = pathlib.Path(source_dir), pathlib.Path(out)
  final = dataset_dir(out, task, embodiment)
  final.parent.mkdir(parents=True, exist_ok=True)
  tmp = final.parent / f".build-{final.name}-{os.getpid()}"
  shutil.rmtree(tmp, ignore_errors=True)
  _remove_orphans(final)
  kept = episode_cache_dir(final)
  t0 = time.perf_counter()
  tfds.disable_progress_bar()  # one bar over episodes instead of TFDS's per-shard ones
  bar = builder = None
  try:
    builder = BUILDERS[embodiment](config=task, data_dir=tmp, file_format="array_record",
                                   val_fraction=val_fraction, episode_cache=kept,
                                   cache_settings=dict(options), readers=readers, **options)
    bar = tqdm(total=len(builder.episode_paths(source_dir)), desc=f"{NAMES[embodiment]}/{task}",
               unit=builder.UNIT, disable=not progress, dynamic_ncols=True)

    def step(path, ok):
      bar.update(1)
      bar.set_postfix_str(("" if ok else "skipped ") + path.name)

    builder.progress = step
    builder.download_and_prepare(download_dir=str(tmp / "downloads"),
                                 download_config=tfds.download.DownloadConfig(
                                     manual_dir=str(source_dir)))
    built = pathlib.Path(builder.data_dir)
    builder.train_stats.finalize(builder.EMBODIMENT).save(built / NORM_STATS)
    builder.write_beside(built, source_dir)
    r = builder.report
    r.update(task=task, embodiment=embodiment, source_dir=str(source_dir.resolve()),
             val_fraction=val_fraction, options=dict(options),
             build_s=round(time.perf_counter() - t0, 3), episodes_resumed=builder.cache_hits,
             readers=builder.readers)
    _finish_report(r, built)
    r["dataset_dir"] = str(final)
    (built / REPORT).write_text(json.dumps(r, indent=1))
    old = final.with_name(final.name + f".old-{os.getpid()}")
    if final.exists():
      final.rename(old)
    built.rename(final)
    shutil.rmtree(old, ignore_errors=True)
    shutil.rmtree(kept, ignore_errors=True)  # complete: nothing left to resume
  finally:
    if builder is not None:
      builder.close()
    if bar is not None:
      bar.close()
    shutil.rmtree(tmp, ignore_errors=True)
  return r


def _hw(value: str) -> tuple[int, int]:
  try:
    h, w = (int(x) for x in value.split(","))
  except ValueError:
    raise argparse.ArgumentTypeError(f"{value!r}: expected HEIGHT,WIDTH, e.g. 240,320") from None
  return h, w


def main(argv=None) -> int:
  p = argparse.ArgumentParser(prog="python -m data_pipelines.build", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--config", required=True, help="config file (bowl.py[:variant]) or task name")
  p.add_argument("--robot", help="robot collection folder (*.hdf5 + calibration.json)")
  p.add_argument("--hand", help="folder of Aria recordings (mps_<name>_vrs/ + video, calibration)")
  p.add_argument("--out", required=True, help="TFDS data_dir to write into")
  p.add_argument("--val_fraction", type=float, default=DEFAULT_VAL_FRACTION)
  p.add_argument("--hand_hw", type=_hw, help="HEIGHT,WIDTH of the hand images (default: the "
                 "config's data.head_hw, else 240,320)")
  p.add_argument("--hand_point", default="palm", choices=("palm", "wrist"),
                 help="the hand point of proprio and pose_actions")
  p.add_argument("--readers", type=int, default=0, help="worker processes reading episodes "
                 "(0: from the host's cores, one under 8 cores)")
  a = p.parse_args(argv)
  if not (a.robot or a.hand):
    p.error("give --robot=DIR and/or --hand=DIR")
  task = resolve_task(a.config)
  jobs = []
  if a.robot:
    jobs.append(("robot", a.robot, {}))
  if a.hand:
    config = load_config(a.config)
    hw = a.hand_hw or (tuple(config.data.head_hw) if config is not None
                       else hand_dataset.DEFAULT_IMAGE_HW)
    jobs.append(("hand", a.hand, {"image_hw": tuple(hw), "point": a.hand_point}))
  for embodiment, source, options in jobs:
    report = build(source, a.out, task, a.val_fraction, embodiment=embodiment,
                   readers=a.readers, **options)
    print(json.dumps({k: v for k, v in report.items() if k not in ("skipped", "episodes")},
                     indent=1))
    for s in report["skipped"]:
      print(f"skipped {s['file']}: {s['error']}", file=sys.stderr)
  return 0


if __name__ == "__main__":
  sys.exit(main())
