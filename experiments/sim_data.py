"""The simulated datasets a config trains on, collected and built first when they are missing.

With data.source="sim" (the smoke variants' default) training reads the simulated lab's own
recordings, so a first run needs nothing else:

  <data.sim.root>/<task>/robot/   data.sim.robot_episodes teleoperator episodes
                                  (experiments.collect)
  <data.sim.root>/<task>/aria/    data.sim.hand_episodes human recordings, only for a method that
                                  trains on human data
  <data.sim.root>/<task>/tfds/    both built (data_pipelines.build), what the loader reads

`resolve(config)` returns the config with data.source="tfds" and the two dataset folders filled
in. What already exists is reused as it is: collection resumes where it stopped and a built
dataset is not rebuilt (delete the folder to start over). The datasets take the config's
collect.* and data.head_hw sizes; a folder collected at other sizes is refused by the loader with
the sizes it has. On several hosts (JAX_COORDINATOR_ADDRESS set) the datasets must already exist:
one process builds them first, as a hand launch cannot let every host write the same folders.
"""

from __future__ import annotations

import os
import pathlib

import ml_collections


def folders(config) -> dict[str, pathlib.Path]:
  """{'robot', 'aria', 'tfds'}: where data.source=sim keeps the config's task's data."""
  root = pathlib.Path(config.data.sim.root) / config.task
  return {"robot": root / "robot", "aria": root / "aria", "tfds": root / "tfds"}


def resolve(config, collect_robot=None, collect_hand=None, build=None):
  """A copy of `config` reading the simulated datasets (collected and built when missing);
  `config` itself when data.source is not "sim". The three callables replace
  experiments.collect.collect_robot / collect_hand and data_pipelines.build.build (tests)."""
  if config.data.source != "sim":
    return config
  from data_pipelines import build as build_lib  # noqa: PLC0415 (TFDS: only when building)
  from egomimic_jax.train import methods  # noqa: PLC0415

  uses_hand = bool(methods.resolve(config).data.hand)
  where, s = folders(config), config.data.sim
  robot_ds = build_lib.dataset_dir(where["tfds"], config.task, "robot")
  hand_ds = build_lib.dataset_dir(where["tfds"], config.task, "hand")
  need_robot, need_hand = not robot_ds.is_dir(), uses_hand and not hand_ds.is_dir()
  if (need_robot or need_hand) and os.environ.get("JAX_COORDINATOR_ADDRESS"):
    missing = [str(p) for p, need in ((robot_ds, need_robot), (hand_ds, need_hand)) if need]
    raise FileNotFoundError(
        f"data.source=sim on several hosts: {', '.join(missing)} missing; build them once first "
        "(the same command on one host, without JAX_COORDINATOR_ADDRESS)")
  if need_robot or need_hand:
    from experiments import collect  # noqa: PLC0415
    build = build or build_lib.build
  if need_robot:
    print(f"data.source=sim: collecting {s.robot_episodes} robot episodes into {where['robot']}, "
          f"then building {robot_ds}", flush=True)
    (collect_robot or collect.collect_robot)(config, where["robot"], int(s.robot_episodes))
    build(where["robot"], where["tfds"], config.task, embodiment="robot")
  if need_hand:
    print(f"data.source=sim: recording {s.hand_episodes} human episodes into {where['aria']}, "
          f"then building {hand_ds}", flush=True)
    (collect_hand or collect.collect_hand)(config, where["aria"], int(s.hand_episodes))
    build(where["aria"], where["tfds"], config.task, embodiment="hand",
          image_hw=tuple(config.data.head_hw), point="palm")
  out = ml_collections.ConfigDict(config.to_dict())
  out.data.source = "tfds"
  out.data.robot_dataset = str(robot_ds)
  out.data.hand_dataset = str(hand_ds) if uses_hand else config.data.hand_dataset
  return out
