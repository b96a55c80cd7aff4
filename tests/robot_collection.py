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


# Synthetic joint trajectories: each of the 14 columns (ALOHA layout: per arm 6 joints, then the
# gripper) has its own center, amplitude, frequency and phase, so a builder that reads the wrong
# column, swaps the arms or takes qpos for the action gives other values. The arm joints stay well
# inside viperx.JOINT_LOWER..JOINT_UPPER (also with the validation episode's offset), the grippers
# inside viperx.FINGER_RANGE.
ARM_CENTER = np.array([0.1, -0.3, 0.35, -0.2, 0.45, 0.15])  # rad
GRIPPER_CENTER, GRIPPER_AMPLITUDE = (0.035, 0.043), 0.008  # m
LAG_S = 0.06  # qpos trails the commanded /action by 3 control steps (position-control tracking lag)


def command(t_s, offset: float = 0.0) -> np.ndarray:
  """(n,) times (s) -> (n, 14) float32 commanded joints; `offset` (rad) shifts every arm joint."""
  j = np.arange(14)
  left, right = ARM_CENTER + offset, ARM_CENTER[::-1] - 0.05 + offset
  center = np.concatenate([left, GRIPPER_CENTER[:1], right, GRIPPER_CENTER[1:]])
  amplitude = np.where(j % 7 == 6, GRIPPER_AMPLITUDE, 0.12 + 0.015 * j)
  freq_hz, phase = 0.4 + 0.11 * j, 0.83 * j
  return (center + amplitude * np.sin(2 * np.pi * freq_hz * np.asarray(t_s)[:, None] + phase)
          ).astype(np.float32)


def write_episode(path, seed: int = 0, offset: float = 0.0, n: int = T, head_offsets=(0, 2, 3),
                  **attrs):
  """/action is `command(t, offset)`, /observations/qpos the same trajectory LAG_S late (a distinct
  value at every step, never a constant offset); head frames at `head_offsets` of each 5-step block
  (default 30 fps on the 50 Hz clock, as collect.py); `attrs` are added to the file's attributes
  (task="bowl" unless given)."""
  rng = np.random.default_rng(seed)
  t_ns = np.arange(n, dtype=np.int64) * STEP_NS
  t_s = t_ns / 1e9
  action, q = command(t_s, offset), command(t_s - LAG_S, offset)
  qvel = np.gradient(q, STEP_NS / 1e9, axis=0).astype(np.float32) if n > 1 else np.zeros_like(q)
  head_steps = np.array([s for s in range(n) if s % 5 in head_offsets])
  w = hdf5_writer.EpisodeWriter(path, head_hw=HEAD_HW, wrist_hw=WRIST_HW, compression=0)
  w.append_steps(qpos=q, qvel=qvel, action=action, timestamp_ns=t_ns,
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
  has its arm joints offset by 0.3 rad, so statistics over all episodes differ from train-only
  ones."""
  folder.mkdir(parents=True, exist_ok=True)
  train, val = names()
  for i, name in enumerate(train):
    write_episode(folder / name, seed=i)
  write_episode(folder / val[0], seed=9, offset=0.3)
  bad = None
  if corrupt:  # cut short, as an interrupted copy leaves it
    bad = names(3, 1)[0][2]
    path = write_episode(folder / bad, seed=5)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
  write_calibration(folder / "calibration.json")
  return {"train": train, "validation": val, "corrupt": bad}


def built_dataset(root):
  """A clean collection (write_collection) under root/collection, built into root/tfds -> the
  robot dataset's folder."""
  from data_pipelines import build  # noqa: PLC0415 (TFDS: only for the tests that build)

  write_collection(root / "collection", corrupt=False)
  build.build(root / "collection", root / "tfds", "bowl", progress=False)
  return build.dataset_dir(root / "tfds", "bowl")
