"""TFDS builder of the robot embodiment's episodes (DESIGN.md 3.2): `robot_dataset/<task>`.

One builder config per task (bowl, laundry, groceries: episode_dataset.TASKS); an episode whose
`task` attribute names another task is skipped with the error in the build report. The records are
the same for every task: what a task changes is the scene the images show and what the arms do.
Input: a collection folder of ALOHA HDF5 episodes (data_pipelines/aloha) and its
`calibration.json`, given as TFDS's manual_dir. Output: array_record files, readable with
`tfds.data_source` or `tfds.builder_from_directory(...).as_data_source(split)` without TensorFlow.

Layout: one record per observation step, every feature a flat `Tensor`:

  images/head         (H, W, 3) uint8 zlib  head camera, undistorted pinhole (the calibration's K)
  images/left_wrist   (h, w, 3) uint8 zlib
  images/right_wrist  (h, w, 3) uint8 zlib
  masks/head          (H, W) uint8 zlib     0/1 kinematic mask of both arms in images/head
  line/head           (2, 2, 2) float32     per arm (left, right) the overlay line's endpoints
                                            (u, v) px in images/head: gripper, then elbow keypoint
  line/valid          (2,) bool             the line's endpoints lie in front of the camera
  proprio             (20,) float32         unnormalized (schema.ROBOT_PROPRIO)
  pose_actions        (100, 6) float32      unnormalized, head-camera frame of this step
  pose_mask           (100, 2) bool
  joint_actions       (100, 14) float32     unnormalized
  joint_mask          (100,) bool
  timestamp_ns        () int64              step time on the episode clock
  episode_id          () int64              stable id of the episode file (`episode_id`)
  step                () int32              index of the step in its episode

Why per step and not per episode: training samples single steps uniformly at random, so a record
must be the unit a batch is made of. A whole-episode record would decode (zlib) every frame of the
episode to use one; nested `Dataset` features come back as lazy per-step sources, slow to index
(DESIGN.md 5). A per-step record is one array_record read plus four small zlib inflates. The action
chunks are stored precomputed (8 KB a step) so the loader does no geometry. Image sizes are
dynamic in the features (the shape is stored per record), so one config serves every resolution a
collection is rendered at.

Masks and lines (data_pipelines/robot_masks.py) are what the methods' visual modes need
(masking.VISUAL_MODES); the loader draws them, so one dataset serves every mode. They come from
forward kinematics of the joints at each head frame's capture time and the calibration's
T_camera_base, in the undistorted image's K. A 0/1 mask inflates from a few hundred bytes: far
less than storing a masked and a line-overlaid copy of every frame. The hand dataset carries the
same fields (episode_dataset.overlay_features).

Steps without a valid head frame (before the first frame, or a dropped-frame gap; reader.py) are not
observations and are left out; their actions still appear in the chunks of earlier steps.

Splits (by a hash of the file name), skipped episodes, the report and the train statistics are
data_pipelines/episode_dataset.py's; data_pipelines/build.py saves the report and the statistics
beside the dataset.
"""

from __future__ import annotations

import dataclasses
import pathlib
import shutil

import numpy as np
import tensorflow_datasets as tfds

from data_pipelines import robot_masks
from data_pipelines.aloha import reader
from data_pipelines.aloha.rig_calibration import RigCalibration, read_rig_calibration
# split_of stays importable from here: the split of a robot episode file is asked for by name.
from data_pipelines.episode_dataset import (EpisodeBuilder, EpisodeRecords, compress_all,  # noqa: F401
                                            episode_id, overlay_features, split_of, zlib_image)
from data_pipelines.episode_dataset import TASKS
from data_pipelines.errors import RecordingError
from egomimic_jax.data import chunking, schema

NAME = "robot_dataset"
CALIBRATION = "calibration.json"


@dataclasses.dataclass
class RobotConfig(tfds.core.BuilderConfig):
  """task: the `task` attribute the episodes must carry (None: any)."""
  task: str | None = None


def undistort(image: np.ndarray, cal: RigCalibration) -> np.ndarray:
  """(H, W, 3) uint8 frame of the calibrated camera -> the pinhole image with the same K.

  Each output pixel's ray is pushed through the OpenCV distortion (k1, k2, p1, p2[, k3]) and sampled
  bilinearly; pixels that map outside the frame are black. A camera with zero distortion returns
  the frame unchanged.
  """
  if cal.undistorted:
    return image
  d = np.zeros(5)
  d[:min(5, len(cal.distortion))] = cal.distortion[:5]
  k1, k2, p1, p2, k3 = d
  H, W = image.shape[:2]
  K = cal.K
  v, u = np.mgrid[0:H, 0:W].astype(np.float64)
  y = (v - K[1, 2]) / K[1, 1]
  x = (u - K[0, 2] - K[0, 1] * y) / K[0, 0]
  r2 = x * x + y * y
  radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
  xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
  yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
  us = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
  vs = K[1, 1] * yd + K[1, 2]
  inside = (us >= 0) & (us <= W - 1) & (vs >= 0) & (vs <= H - 1)
  u0 = np.clip(np.floor(us), 0, W - 2).astype(int)
  v0 = np.clip(np.floor(vs), 0, H - 2).astype(int)
  a = np.clip(us - u0, 0, 1)[..., None]
  b = np.clip(vs - v0, 0, 1)[..., None]
  img = image.astype(np.float64)
  out = ((1 - a) * (1 - b) * img[v0, u0] + a * (1 - b) * img[v0, u0 + 1]
         + (1 - a) * b * img[v0 + 1, u0] + a * b * img[v0 + 1, u0 + 1])
  return np.where(inside[..., None], np.round(out), 0).astype(np.uint8)


def features() -> tfds.features.FeaturesDict:
  C = schema.CHUNK
  return tfds.features.FeaturesDict({
      "images": {"head": zlib_image(), "left_wrist": zlib_image(), "right_wrist": zlib_image()},
      **overlay_features(),
      "proprio": tfds.features.Tensor(shape=(schema.ROBOT_PROPRIO,), dtype=np.float32),
      "pose_actions": tfds.features.Tensor(shape=(C, schema.POSE_DIM), dtype=np.float32),
      "pose_mask": tfds.features.Tensor(shape=(C, 2), dtype=np.bool_),
      "joint_actions": tfds.features.Tensor(shape=(C, schema.JOINT_DIM), dtype=np.float32),
      "joint_mask": tfds.features.Tensor(shape=(C,), dtype=np.bool_),
      "timestamp_ns": tfds.features.Scalar(dtype=np.int64),
      "episode_id": tfds.features.Scalar(dtype=np.int64),
      "step": tfds.features.Scalar(dtype=np.int32),
  })


def episode_steps(path, cal: RigCalibration, task: str | None = None, pool=None) -> EpisodeRecords:
  """Reads, validates and converts one episode file (records: steps with a head frame). Raises
  RecordingError on a bad file. The images go into the records compressed (episode_dataset's
  `Compressed`: the bytes TFDS would store), each distinct head frame and mask once, in `pool`
  (an executor's threads) when given."""
  ep = reader.read_episode(path, calibration=cal)
  if task is not None and ep.attrs.get("task", task) != task:
    raise RecordingError(path, "attrs/task", repr(task), repr(ep.attrs.get("task")))
  ch = chunking.robot_action_chunks(ep.action, cal.T_camera_base)
  proprio = reader.robot_proprio(ep.qpos, cal)
  head = ep.images[reader.HEAD]
  wrists = [ep.images[k] for k in reader.WRISTS]
  eid = episode_id(path)
  keep = np.flatnonzero(ep.head_valid)
  frames = np.unique(ep.head_index[keep])  # head frames shared by several steps are done once
  slot = {int(hi): k for k, hi in enumerate(frames)}
  q_frames = robot_masks.frame_joints(ep.qpos, ep.timestamp_ns, ep.head_timestamp_ns[frames])
  masks, lines, line_valid = robot_masks.episode_masks(q_frames, cal.T_camera_base, cal.K,
                                                       cal.height, cal.width)
  head_z = compress_all([lambda hi=int(hi): undistort(head[hi], cal) for hi in frames], pool)
  mask_z = compress_all(masks, pool)
  wrist_z = compress_all([w[t] for t in keep for w in wrists], pool)
  per_step = [slot[int(ep.head_index[t])] for t in keep]  # each step's head frame and mask
  examples = []
  for j, (t, f) in enumerate(zip(keep, per_step)):
    images = {"head": head_z[f], "left_wrist": wrist_z[2 * j], "right_wrist": wrist_z[2 * j + 1]}
    examples.append((f"{eid}_{t}", {
        "images": images, "masks": {"head": mask_z[f]},
        "line": {"head": lines[f], "valid": line_valid[f]}, "proprio": proprio[t],
        "pose_actions": ch.pose[t], "pose_mask": ch.pose_mask[t], "joint_actions": ch.joints[t],
        "joint_mask": ch.joint_mask[t],
        "timestamp_ns": ep.timestamp_ns[t], "episode_id": eid, "step": np.int32(t)}))
  # Bytes per record, as stored: a head frame and mask count once for every step that shows them.
  head_bytes = sum(head_z[f].nbytes for f in per_step)
  mask_bytes = sum(mask_z[f].nbytes for f in per_step)
  wrist_bytes = sum(z.nbytes for z in wrist_z)
  stats_fields = {"proprio": proprio[keep], "pose_actions": ch.pose[keep],
                  "pose_mask": ch.pose_mask[keep], "joint_actions": ch.joints[keep],
                  "joint_mask": ch.joint_mask[keep]}
  return EpisodeRecords(pathlib.Path(path), examples, stats_fields,
                        counts={"steps_without_head_frame": ep.num_steps - len(keep)},
                        image_bytes={"head": head_bytes, "wrist": wrist_bytes / 2,
                                     "mask": mask_bytes})


class RobotDataset(EpisodeBuilder):
  """Robot episodes, one record per step (module docstring). Build with data_pipelines.build."""

  VERSION = tfds.core.Version("1.1.0")
  RELEASE_NOTES = {
      "1.0.0": "Per-step records: zlib uint8 images, precomputed 100-step chunks.",
      "1.1.0": "masks/head (zlib uint8 0/1 kinematic arm mask), line/head and line/valid (the "
               "overlay line per arm) for the visual modes; the loader draws them.",
  }
  BUILDER_CONFIGS = [RobotConfig(name=t, task=t, description=d) for t, d in TASKS.items()]
  MANUAL_DOWNLOAD_INSTRUCTIONS = (
      "manual_dir: a robot collection folder (ALOHA *.hdf5 episodes and calibration.json), e.g. "
      "what experiments.collect writes.")
  EMBODIMENT = schema.EMBODIMENT_NAMES[schema.ROBOT]
  EPISODES = "ALOHA episode files (*.hdf5)"
  DESCRIPTION = "Teleoperated robot episodes (ALOHA HDF5) as per-step training records."

  def record_features(self):
    return features()

  def prepare(self, root):
    self.calibration = read_rig_calibration(root / CALIBRATION)  # a bad one fails the whole build

  def episode_paths(self, root):
    return sorted(pathlib.Path(root).glob("*.hdf5"))

  def read_episode(self, path):
    return episode_steps(path, self.calibration, self.builder_config.task, self.pool)

  def episode_reader(self):
    return episode_steps, (self.calibration, self.builder_config.task)

  def write_beside(self, dataset_dir, root):
    # Masking and projections need the camera and the arms' bases; the head images keep K.
    shutil.copyfile(pathlib.Path(root) / CALIBRATION, pathlib.Path(dataset_dir) / CALIBRATION)
