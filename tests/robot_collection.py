"""A tiny robot collection on disk for the dataset tests: ALOHA episodes + calibration.json.

Episode names are picked so that the default 10% validation split (data_pipelines.robot_dataset's
hash of the file name) holds exactly one of them.
"""

import json

import numpy as np

from data_pipelines import robot_dataset
from data_pipelines.aloha import hdf5_writer

T = 30  # steps per episode (0.6 s at 50 Hz)
STEP_NS = 20_000_000
HEAD_HW, WRIST_HW = (12, 16), (8, 10)
T_LEFT = np.eye(4)
T_LEFT[:3, :3], T_LEFT[:3, 3] = np.diag([1.0, -1.0, -1.0]), [-0.2, 0.1, 0.9]
T_RIGHT = T_LEFT.copy()
T_RIGHT[0, 3] = 0.2


def names(n_train: int = 2, n_val: int = 1) -> tuple[list[str], list[str]]:
  train, val = [], []
  for i in range(10_000):
    name = f"episode_{i:06d}.hdf5"
    split = robot_dataset.split_of(name)
    (val if split == "validation" else train).append(name)
    if len(train) >= n_train and len(val) >= n_val:
      return train[:n_train], val[:n_val]
  raise AssertionError("no names for the requested split sizes")


def write_episode(path, seed: int = 0, offset: float = 0.0, n: int = T, head_offsets=(0, 2, 3),
                  **attrs):
  """Joints ramp from `offset`; head frames at `head_offsets` of each 5-step block (default 30 fps
  on the 50 Hz clock, as collect.py); `attrs` are added to the file's attributes (task="bowl"
  unless given)."""
  rng = np.random.default_rng(seed)
  t_ns = np.arange(n, dtype=np.int64) * STEP_NS
  q = (offset + np.linspace(0, 0.5, n, dtype=np.float32))[:, None] * np.ones(14, np.float32)
  head_steps = np.array([s for s in range(n) if s % 5 in head_offsets])
  w = hdf5_writer.EpisodeWriter(path, head_hw=HEAD_HW, wrist_hw=WRIST_HW, compression=0)
  w.append_steps(qpos=q, qvel=np.zeros_like(q), action=q + 0.01, timestamp_ns=t_ns,
                 left_wrist=rng.integers(0, 255, (n, *WRIST_HW, 3), np.uint8),
                 right_wrist=rng.integers(0, 255, (n, *WRIST_HW, 3), np.uint8))
  w.append_head(rng.integers(0, 255, (len(head_steps), *HEAD_HW, 3), np.uint8),
                head_steps.astype(np.int64) * STEP_NS)
  w.close({**dict(sim=True, task="bowl", control_hz=50.0, head_fps=30.0), **attrs})
  return path


def write_calibration(path, **override):
  """calibration.json of the collection; `override` replaces top-level fields."""
  obj = dict(head_camera=dict(name="cam_high", model="pinhole", height=HEAD_HW[0], width=HEAD_HW[1],
                              K=[[10.0, 0, 7.5], [0, 10.0, 5.5], [0, 0, 1]], distortion=[0.0] * 5),
             T_camera_base_left=T_LEFT.tolist(), T_camera_base_right=T_RIGHT.tolist())
  obj.update(override)
  path.write_text(json.dumps(obj))
  return path


def write_collection(folder, corrupt: bool = True) -> dict:
  """-> {"train": [names], "validation": [names], "corrupt": name or None}. The validation episode
  has joints offset by 1 rad, so statistics over all episodes differ from train-only ones."""
  folder.mkdir(parents=True, exist_ok=True)
  train, val = names()
  for i, name in enumerate(train):
    write_episode(folder / name, seed=i)
  write_episode(folder / val[0], seed=9, offset=1.0)
  bad = None
  if corrupt:  # cut short, as an interrupted copy leaves it
    bad = names(3, 1)[0][2]
    path = write_episode(folder / bad, seed=5)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
  write_calibration(folder / "calibration.json")
  return {"train": train, "validation": val, "corrupt": bad}
