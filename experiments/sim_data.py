"""The simulated datasets a config trains on, collected and built first when they are missing.

With data.source="sim" (the smoke variants' default) training reads the simulated lab's own
recordings, so a first run needs nothing else:

  <data.sim.root>/<task>/robot/   data.sim.robot_episodes teleoperator episodes
                                  (experiments.collect)
  <data.sim.root>/<task>/aria/    data.sim.hand_episodes human recordings, only for a method that
                                  trains on human data
  <data.sim.root>/<task>/tfds/    both built (data_pipelines.build), what the loader reads
  <data.sim.root>/<task>/aria_new/, tfds_new/   human recordings made in the new scene
                                  (collect.hand.scene_variant="new") and their build, beside the
                                  default scene's: one robot collection serves both

`resolve(config)` returns the config with data.source="tfds" and the two dataset folders filled in.
What already exists is reused: collection resumes where it stopped and a built dataset is not
rebuilt (delete the folder to start over). The collections are made at data.sim.seed, whatever the
run's training seed, so the runs of a sweep's seeds share them. A collection folder keeps the
settings its episodes were made with (experiments/collection_settings.py); a config that asks for
others (another robot scene, episode length, image size, collection seed...) is refused with the
fields that differ, rather than served episodes it did not ask for, and so is a built dataset of
fewer episodes than asked for. On several hosts (JAX_COORDINATOR_ADDRESS set) the datasets must
already exist: one process builds them first, as a hand launch cannot let every host write the same
folders.

When both datasets are missing and data.sim.background is on ("auto": on hosts of 2 or more
cores), the human side (recordings, then the hand build) runs in a thread of this process beside
the robot collection, so that the two collections' compiles overlap and share one device, and the
robot dataset is then built in a second process. On this project's 2-core CPU (2026-12-24,
bowl.py:smoke with 4 + 4 episodes, two pairs of runs in either order) that took 187 and 209 s
against 226 and 271 s one after the other, with the same episodes (actions and joint positions
equal, the human recordings' CSV and JSON files equal byte for byte, both built datasets of the
same size). On one H100 (16 host cores, 2026-12-24) the sides ran one after the other: robot
collection 219 s, human collection 211 s (151 s of it compiling), hand build about 200 s, the
robot build (256 s) beside the last two. On one H200 with the overlap (2026-12-24, 64 + 64
bowl.py:quick episodes) both collections took 203 s side by side, then the hand build 143 s
beside the robot build's 196 s: the data were ready about 400 s after the start, against 615 s
for the same stages one after the other there (docs/PERFORMANCE.md, "A fourth quick sitting"). The
build's console goes to <data.sim.root>/<task>/robot_build.log. A failure of the robot collection
is raised at once (the human thread ends with the process); one of the human side or of the
child's build once the robot side is done, and the child ends with this process.
"""

from __future__ import annotations

import os
import pathlib
import threading

import ml_collections

from experiments import collection_settings

BACKGROUND_MIN_CORES = 2
BUILD_LOG = "robot_build.log"


def folders(config) -> dict[str, pathlib.Path]:
  """{'robot', 'aria', 'tfds', 'hand_tfds'}: where data.source=sim keeps the config's task's data
  (the TFDS roots the robot and the hand dataset are built under). Human recordings made in
  another scene than the default (collect.hand.scene_variant, the paper's new-scene test) are kept
  and built beside the default ones, in aria_<variant>/ and tfds_<variant>/, so that both share
  one robot collection."""
  root = pathlib.Path(config.data.sim.root) / config.task
  variant = str(config.collect.hand.get("scene_variant", "default"))
  suffix = "" if variant == "default" else f"_{variant}"
  return {"robot": root / "robot", "aria": root / f"aria{suffix}", "tfds": root / "tfds",
          "hand_tfds": root / f"tfds{suffix}"}


def dataset_dirs(config) -> dict[str, pathlib.Path]:
  """{'robot', 'hand'}: the built datasets' folders under folders(config)."""
  from data_pipelines import build as build_lib  # noqa: PLC0415

  where = folders(config)
  return {"robot": build_lib.dataset_dir(where["tfds"], config.task, "robot"),
          "hand": build_lib.dataset_dir(where["hand_tfds"], config.task, "hand")}


def _build_in_background(robot_dir: pathlib.Path, tfds_dir: pathlib.Path, task: str,
                         log: pathlib.Path):
  """data_pipelines.build's command line for the robot collection in a spawned child, console to
  `log`; wait() raises a failure with its log."""
  from data_pipelines import build as build_lib  # noqa: PLC0415
  from experiments import train_processes  # noqa: PLC0415

  argv = [f"--config={task}", f"--robot={robot_dir}", f"--out={tfds_dir}"]
  return train_processes.Background([("the robot dataset", log, build_lib.main, (argv,))],
                                    verb="building", required=True)


def collection_config(config):
  """A copy of `config` at the collections' seed (data.sim.seed; absent: config.seed), what the
  collectors are given."""
  out = ml_collections.ConfigDict(config.to_dict())
  out.seed = int(config.data.sim.get("seed", config.seed))
  return out


def _check_built(dataset: pathlib.Path, episodes: int, field: str, source: pathlib.Path) -> None:
  """Raises ValueError when a built dataset's build_report.json counts fewer than `episodes`
  episodes (read and skipped): the config asks for more than were built. (A build reads every
  episode of its folder, so one of more episodes than asked for is what the folder holds.)"""
  import json  # noqa: PLC0415

  from data_pipelines import build as build_lib  # noqa: PLC0415

  path = dataset / build_lib.REPORT
  if not path.is_file():
    return
  report = json.loads(path.read_text())
  built = int(report.get("episodes_read", 0)) + int(report.get("episodes_skipped", 0))
  if built < episodes:
    raise ValueError(f"{path}: episodes_read + episodes_skipped = {built}, but data.sim.{field} "
                     f"asks for {episodes}; delete {dataset} to build it again from {source} "
                     "(the missing episodes are collected first)")


def _background_setting(value) -> bool:
  """data.sim.background: "auto" (on with BACKGROUND_MIN_CORES cores or more), "on" or "off"."""
  value = {True: "on", False: "off"}.get(value, value)
  if value not in ("auto", "on", "off"):
    raise ValueError(f"data.sim.background={value!r}: expected 'auto', 'on' or 'off'")
  return value == "on" or (value == "auto" and (os.cpu_count() or 1) >= BACKGROUND_MIN_CORES)


class _Side:
  """`fn()` in a daemon thread of this process, begun at once; wait() waits for it and
  raise_failure() raises what it raised. The two collections share this process's devices and
  compilation cache; their work is mostly compiling, device time and compression, outside the
  GIL."""

  def __init__(self, fn, label: str):
    self.label, self.error = label, None

    def body():
      try:
        fn()
      except BaseException as e:  # noqa: BLE001 (raise_failure raises it in the caller's thread)
        self.error = e

    self.thread = threading.Thread(target=body, name=label, daemon=True)
    self.thread.start()

  def wait(self) -> None:
    self.thread.join()

  def raise_failure(self) -> None:
    """Raises what fn raised, named by the label; nothing when it returned."""
    if self.error is not None:
      raise RuntimeError(f"{self.label} failed: {self.error!r}") from self.error

  def abandon(self) -> None:
    """This process failed or was stopped first: the thread cannot be stopped from here; it ends
    with the process (what it wrote is resumed by the next run)."""
    if self.thread.is_alive():
      print(f"{self.label}: left to end with this process", flush=True)


def needs_collection(config) -> bool:
  """Whether resolve(config) would collect: data.source="sim" with a dataset missing that the
  config's method trains on."""
  if config.data.source != "sim":
    return False
  from egomimic_jax.train import methods  # noqa: PLC0415

  built = dataset_dirs(config)
  need = ["robot"] + (["hand"] if methods.resolve(config).data.hand else [])
  return any(not built[e].is_dir() for e in need)


def resolve(config, collect_robot=None, collect_hand=None, build=None, background=None):
  """A copy of `config` reading the simulated datasets (collected and built when missing);
  `config` itself when data.source is not "sim". The three callables replace
  experiments.collect.collect_robot / collect_hand and data_pipelines.build.build (tests);
  `background` (None: data.sim.background; module docstring) collects and builds the human data in a
  thread beside the robot collection, then builds the robot dataset in a child process with
  data_pipelines.build's command line."""
  if config.data.source != "sim":
    return config
  from data_pipelines import build as build_lib  # noqa: PLC0415 (TFDS: only when building)
  from egomimic_jax.train import methods  # noqa: PLC0415

  uses_hand = bool(methods.resolve(config).data.hand)
  where, s = folders(config), config.data.sim
  collecting, built = collection_config(config), dataset_dirs(config)
  robot_ds, hand_ds = built["robot"], built["hand"]
  for embodiment, folder in [("robot", where["robot"])] + [("hand", where["aria"])] * uses_hand:
    collection_settings.check(folder, collecting, embodiment)
    _check_built(built[embodiment], int(s[f"{embodiment}_episodes"]), f"{embodiment}_episodes",
                 folder)
  need_robot, need_hand = not robot_ds.is_dir(), uses_hand and not hand_ds.is_dir()
  if (need_robot or need_hand) and os.environ.get("JAX_COORDINATOR_ADDRESS"):
    missing = [str(p) for p, need in ((robot_ds, need_robot), (hand_ds, need_hand)) if need]
    raise FileNotFoundError(
        f"data.source=sim on several hosts: {', '.join(missing)} missing; build them once first "
        "(the same command on one host, without JAX_COORDINATOR_ADDRESS)")
  if need_robot or need_hand:
    from experiments import collect  # noqa: PLC0415
    build = build or build_lib.build
  if background is None:
    background = _background_setting(s.get("background", "auto"))

  def say(line):  # one write, so that the two sides' lines do not interleave
    print(line + "\n", end="", flush=True)

  def robot_side():
    say(f"data.source=sim: collecting {s.robot_episodes} robot episodes into {where['robot']}, "
        f"then building {robot_ds}")
    (collect_robot or collect.collect_robot)(collecting, where["robot"], int(s.robot_episodes))
    if need_hand and background:
      return _build_in_background(where["robot"], where["tfds"], config.task,
                                  where["robot"].parent / BUILD_LOG)
    build(where["robot"], where["tfds"], config.task, embodiment="robot")
    return None

  def hand_side():
    say(f"data.source=sim: recording {s.hand_episodes} human episodes into {where['aria']}, "
        f"then building {hand_ds}")
    (collect_hand or collect.collect_hand)(collecting, where["aria"], int(s.hand_episodes))
    build(where["aria"], where["hand_tfds"], config.task, embodiment="hand",
          image_hw=tuple(config.data.head_hw), point="palm")

  pending = hand = None
  try:
    if need_robot and need_hand and background:
      hand = _Side(hand_side, "the human recordings and their build")  # beside the robot's
    if need_robot:
      pending = robot_side()
    if need_hand and hand is None:
      hand_side()
    if hand is not None:
      hand.wait()
    if pending is not None:  # the robot build ends even when the human side failed
      pending.wait()
      pending = None
    if hand is not None:
      hand.raise_failure()
  finally:
    if pending is not None:  # this process failed or was stopped first
      pending.stop()
    if hand is not None:
      hand.abandon()  # when it still runs
  out = ml_collections.ConfigDict(config.to_dict())
  out.data.source = "tfds"
  out.data.robot_dataset = str(robot_ds)
  out.data.hand_dataset = str(hand_ds) if uses_hand else config.data.hand_dataset
  return out
