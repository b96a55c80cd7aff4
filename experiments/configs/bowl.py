"""Continuous Object-in-Bowl, the simulated lab's first task.

Collect robot demonstrations (scripted teleoperator, ALOHA HDF5):
  python -m experiments.collect --config=bowl.py --embodiment=robot --episodes=100 --out=data/bowl/robot
A CPU-sized run (2 short episodes at small images, about 5 minutes on 2 cores, mostly compilation):
  python -m experiments.collect --config=bowl.py:smoke --embodiment=robot --episodes=2 --out=data/smoke

Expected: the teleoperator scores about 4+ points per 40 s episode (see docs/PERFORMANCE.md for the
measured distribution); on one H100 collection runs a batch of 64 episodes at a time.
"""

from __future__ import annotations

import ml_collections


def get_config(arg: str | None = None) -> ml_collections.ConfigDict:
  c = ml_collections.ConfigDict()
  c.task = "bowl"
  c.seed = 0

  c.env = ml_collections.ConfigDict()
  c.env.episode_s = 40.0
  c.env.scene_variant = "default"

  c.collect = ml_collections.ConfigDict()
  c.collect.batch = 32  # episodes simulated at once
  c.collect.chunk_steps = 250  # control steps per device->host transfer (5 s)
  c.collect.head_hw = (240, 320)  # cam_high, rendered at 30 fps
  c.collect.wrist_hw = (120, 160)  # wrist cameras, rendered at 50 Hz
  c.collect.compression = 4  # gzip level of the image datasets (0: none)
  c.collect.reset_overhead_s = 10.0  # teleoperator's time to reset a robot episode

  if arg == "smoke":
    c.env.episode_s = 6.0
    c.collect.batch = 2
    c.collect.chunk_steps = 100
    c.collect.head_hw = (48, 64)
    c.collect.wrist_hw = (32, 40)
  elif arg not in (None, ""):
    raise ValueError(f"bowl.py: unknown variant {arg!r}; expected '' or 'smoke'")
  return c
