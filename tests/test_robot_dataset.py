"""Robot TFDS dataset: build from ALOHA files, read back without TensorFlow, stats, skips, the
stored kinematic masks and overlay lines."""

import dataclasses
import json
import sys

import h5py
import jax
import numpy as np
import pytest
import tensorflow_datasets as tfds

import robot_collection as rc
from data_pipelines import build, robot_dataset, robot_masks
from data_pipelines.errors import RecordingError
from egomimic_jax.data import masking, schema
from egomimic_jax.robots import viperx
from egomimic_jax.data.normalization import NormStats, StatsAccumulator


@pytest.fixture(scope="module")
def built(tmp_path_factory):
  root = tmp_path_factory.mktemp("robot")
  names = rc.write_collection(root / "collection")
  report = build.build(root / "collection", root / "tfds", "bowl", progress=False)
  return root, names, report


def test_reads_back_with_data_source_in_schema_shapes(built):
  root, names, report = built
  ds = tfds.data_source("robot_dataset/bowl", data_dir=str(root / "tfds"), split="train")
  assert "tensorflow" not in sys.modules
  # Every step has a head frame within the lag limit (frames at steps 0, 2, 3, 5, ...).
  assert len(ds) == report["steps_per_split"]["train"] == 2 * rc.T
  r = ds[3]
  C = schema.CHUNK
  expect = {"proprio": ((schema.ROBOT_PROPRIO,), np.float32),
            "pose_actions": ((C, schema.POSE_DIM), np.float32), "pose_mask": ((C, 2), np.bool_),
            "joint_actions": ((C, schema.JOINT_DIM), np.float32), "joint_mask": ((C,), np.bool_)}
  for k, (shape, dtype) in expect.items():
    assert r[k].shape == shape and r[k].dtype == dtype, k
  assert r["images"]["head"].shape == (*rc.HEAD_HW, 3) and r["images"]["head"].dtype == np.uint8
  for cam in schema.WRIST_CAMERAS:
    assert r["images"][cam].shape == (*rc.WRIST_HW, 3) and r["images"][cam].dtype == np.uint8
  assert r["masks"]["head"].shape == rc.HEAD_HW and r["masks"]["head"].dtype == np.uint8
  assert r["line"]["head"].shape == (2, 2, 2) and r["line"]["head"].dtype == np.float32
  assert r["line"]["valid"].shape == (2,) and r["line"]["valid"].dtype == np.bool_
  assert {int(ds[i]["episode_id"]) for i in range(len(ds))} == {
      robot_dataset.episode_id(n) for n in names["train"]}
  val = tfds.data_source("robot_dataset/bowl", data_dir=str(root / "tfds"), split="validation")
  assert len(val) == rc.T


def _tcp_in_camera(q14, calibration_json):
  """(n, 14) joints -> (n, 2, 3) left, right TCPs in the head-camera frame: FK in each arm's
  base_link frame, then calibration.json's T_camera_base_<arm> applied here."""
  cal = json.loads(calibration_json.read_text())
  out = []
  for arm, s in (("left", slice(0, 6)), ("right", slice(7, 13))):
    p_base = np.asarray(viperx.fk(np.asarray(q14[:, s], np.float32), np.eye(4, dtype=np.float32))
                        .tcp_pos, np.float64)
    T = np.array(cal[f"T_camera_base_{arm}"])
    out.append(p_base @ T[:3, :3].T + T[:3, 3])
  return np.stack(out, 1)


def test_records_match_the_episode(built):
  """Every validation record against the episode file read with h5py: step t's chunk holds every
  2nd command (25 Hz over 4 s) from t on, valid up to the episode's end and the last command
  after it; the poses are FK of those commands; proprio is the measured joints of step t."""
  root, names, _ = built
  path = root / "collection" / names["validation"][0]
  ds = tfds.builder_from_directory(str(build.dataset_dir(root / "tfds", "bowl"))).as_data_source(
      "validation")
  with h5py.File(path, "r") as f:
    action, qpos = f["/action"][:], f["/observations/qpos"][:]
    step_ns = f["/observations/timestamp_ns"][:]
    head = f["/observations/images/cam_high"][:]
    head_ns = f["/observations/images/cam_high_timestamp_ns"][:]
    wrists = [f[f"/observations/images/cam_{side}_wrist"][:] for side in ("left", "right")]
  n, C = len(action), schema.CHUNK
  # The synthetic joints tell the command from the measurement and every column from the others.
  assert np.all(np.abs(action - qpos).max(0) > 1e-3)
  assert np.all(np.abs(action[:, :, None] - action[:, None, :]).max(0)[~np.eye(14, dtype=bool)]
                > 1e-3)
  cmd_tcp = _tcp_in_camera(action, root / "collection" / "calibration.json").reshape(n, 6)
  qpos_tcp = _tcp_in_camera(qpos, root / "collection" / "calibration.json").reshape(n, 6)
  by_step = {int(ds[i]["step"]): ds[i] for i in range(len(ds))}
  assert sorted(by_step) == list(range(n))  # a head frame at step 0: every step is a record
  for t, r in by_step.items():
    k = len(action[t::2])  # chunk steps inside the episode
    valid = np.arange(C) < k
    np.testing.assert_array_equal(r["joint_mask"], valid)
    np.testing.assert_array_equal(r["pose_mask"], np.stack([valid, valid], 1))
    np.testing.assert_array_equal(r["joint_actions"][:k], action[t::2])
    np.testing.assert_array_equal(r["joint_actions"][k:], np.broadcast_to(action[-1], (C - k, 14)))
    np.testing.assert_allclose(r["pose_actions"][:k], cmd_tcp[t::2], rtol=0, atol=1e-5)
    np.testing.assert_allclose(r["pose_actions"][k:], np.broadcast_to(cmd_tcp[-1], (C - k, 6)),
                               rtol=0, atol=1e-5)
    np.testing.assert_array_equal(r["proprio"][:14], qpos[t])
    np.testing.assert_allclose(r["proprio"][14:], qpos_tcp[t], rtol=0, atol=1e-5)
    frame = np.searchsorted(head_ns, step_ns[t], side="right") - 1  # latest at or before step t
    np.testing.assert_array_equal(r["images"]["head"], head[frame])  # no distortion: unchanged
    np.testing.assert_array_equal(r["images"]["left_wrist"], wrists[0][t])
    np.testing.assert_array_equal(r["images"]["right_wrist"], wrists[1][t])
    assert r["timestamp_ns"] == step_ns[t]
    assert int(r["episode_id"]) == robot_dataset.episode_id(names["validation"][0])
  last = by_step[n - 1]  # the last step's chunk is all past the end but its first step
  assert last["joint_mask"].sum() == 1 and last["pose_mask"][:, 0].sum() == 1


def test_norm_stats_are_train_only(built):
  root, names, _ = built
  d = build.dataset_dir(root / "tfds", "bowl")
  stats = NormStats.load(d / build.NORM_STATS)
  cal = robot_dataset.read_rig_calibration(root / "collection" / "calibration.json")
  train, every = StatsAccumulator(), StatsAccumulator()
  for split in ("train", "validation"):
    for n in names[split]:
      f = robot_dataset.episode_steps(root / "collection" / n, cal).stats_fields
      every.add_batch(f)
      if split == "train":
        train.add_batch(f)
  want, other = train.finalize("robot"), every.finalize("robot")
  for k in ("proprio", "pose_actions", "joint_actions"):
    np.testing.assert_allclose(stats.fields[k].mean, want.fields[k].mean, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(stats.fields[k].std, want.fields[k].std, rtol=1e-6, atol=1e-6)
  assert not np.allclose(stats.fields["proprio"].mean, other.fields["proprio"].mean)


def test_corrupt_episode_is_skipped_and_reported(built):
  root, names, report = built
  saved = json.loads((build.dataset_dir(root / "tfds", "bowl") / build.REPORT).read_text())
  assert saved["episodes_read"] == 3 and saved["episodes_skipped"] == 1
  assert saved["skipped"][0]["file"] == names["corrupt"]
  assert "truncated" in saved["skipped"][0]["error"] or "complete" in saved["skipped"][0]["error"]
  assert saved["steps"] == 3 * rc.T and saved["dataset_bytes"] > 0
  assert 0 < saved["head_bytes_per_frame"] and 0 < saved["wrist_bytes_per_frame"]
  assert 0 < saved["mask_bytes_per_frame"] < saved["head_bytes_per_frame"]


def test_split_spilled_to_disk_builds_the_same_records_without_tensorflow(built, tmp_path,
                                                                          monkeypatch):
  """A split over TFDS's in-memory shuffle buffer (here 0 bytes: every record spills into the
  bucket files) builds, without TensorFlow, the dataset that stayed in memory, record for record
  and in the same order, and leaves no bucket file behind."""
  from tensorflow_datasets.core import shuffle
  root, _, _ = built
  monkeypatch.setattr(shuffle, "MAX_MEM_BUFFER_SIZE", 0)
  report = build.build(root / "collection", tmp_path / "tfds", "bowl", progress=False)
  assert report["episodes_read"] == 3
  assert "tensorflow" not in sys.modules
  assert not list((tmp_path / "tfds").rglob("bucket_*"))
  for g, w in _record_pairs(tmp_path / "tfds", root / "tfds"):
    assert int(g["episode_id"]) == int(w["episode_id"]) and int(g["step"]) == int(w["step"])
    np.testing.assert_array_equal(g["images"]["head"], w["images"]["head"])
    np.testing.assert_array_equal(g["joint_actions"], w["joint_actions"])


def _record_pairs(got_dir, want_dir):
  """(got, want) records of two bowl robot datasets, index for index over both splits."""
  for split in ("train", "validation"):
    got = tfds.data_source("robot_dataset/bowl", data_dir=str(got_dir), split=split)
    want = tfds.data_source("robot_dataset/bowl", data_dir=str(want_dir), split=split)
    assert len(got) == len(want) > 0
    for i in range(len(want)):
      yield got[i], want[i]


def test_compressing_threads_build_the_records_one_thread_builds(built, tmp_path):
  """The images compressed in the builder's threads (the default) against inline (threads=1):
  the same records field for field, and the report's byte counts are the stored zlib sizes."""
  import zlib  # noqa: PLC0415
  root, _, report = built
  inline = build.build(root / "collection", tmp_path / "tfds", "bowl", progress=False, threads=1)
  for k in ("head_bytes_per_frame", "wrist_bytes_per_frame", "mask_bytes_per_frame", "steps"):
    assert inline[k] == report[k], k
  head = 0
  for g, w in _record_pairs(tmp_path / "tfds", root / "tfds"):
    for cam in ("head", "left_wrist", "right_wrist"):
      np.testing.assert_array_equal(g["images"][cam], w["images"][cam])
    np.testing.assert_array_equal(g["masks"]["head"], w["masks"]["head"])
    np.testing.assert_array_equal(g["line"]["head"], w["line"]["head"])
    assert int(g["step"]) == int(w["step"])
    head += len(zlib.compress(np.ascontiguousarray(w["images"]["head"]).tobytes()))
  assert head / report["steps"] == pytest.approx(report["head_bytes_per_frame"], rel=1e-12)


def _killed_in_the_third(reads: list):
  """A RobotDataset.read_episode that appends each episode's name to `reads` and raises
  KeyboardInterrupt (a build killed) on the third."""
  read_episode = robot_dataset.RobotDataset.read_episode

  def killed_in_the_third(self, path):
    if len(reads) == 2:
      raise KeyboardInterrupt
    reads.append(path.name)
    return read_episode(self, path)

  return killed_in_the_third


def test_a_cut_build_resumes_from_the_episodes_it_read(built, tmp_path, monkeypatch):
  """A build killed in its third episode keeps the two it read (.episodes-<version>/); the next
  build reads only the others, writes the records and statistics a straight build writes, and
  removes what it kept. An episode whose file changed since is read again; the temporary folder of
  a build whose process is gone is removed, a running one's is not."""
  import os
  root, _, straight = built
  src, out = root / "collection", tmp_path / "tfds"
  final = build.dataset_dir(out, "bowl")
  kept = build.episode_cache_dir(final)
  read_episode = robot_dataset.RobotDataset.read_episode
  reads = []
  killed_in_the_third = _killed_in_the_third(reads)
  monkeypatch.setattr(robot_dataset.RobotDataset, "read_episode", killed_in_the_third)
  with pytest.raises(KeyboardInterrupt):
    build.build(src, out, "bowl", progress=False)
  assert not final.exists()
  bad = {e["file"] for e in straight["skipped"]}  # the collection's corrupt episode: not kept
  ok = [n for n in reads if n not in bad]
  assert sorted(q.name.split(".hdf5.")[0] + ".hdf5" for q in kept.glob("*.pkl")) == sorted(ok)
  dead = final.parent / f".build-{final.name}-999999999"
  running = final.parent / f".build-{final.name}-{os.getppid()}"
  dead.mkdir()
  running.mkdir()
  reads.clear()
  monkeypatch.setattr(robot_dataset.RobotDataset, "read_episode",
                      lambda self, path: reads.append(path.name) or read_episode(self, path))
  report = build.build(src, out, "bowl", progress=False)
  assert report["episodes_resumed"] == len(ok)
  assert not set(reads) & set(ok) and report["episodes_read"] == 3
  assert not kept.exists() and not dead.exists() and running.is_dir()
  running.rmdir()
  for g, w in _record_pairs(out, root / "tfds"):
    assert int(g["episode_id"]) == int(w["episode_id"]) and int(g["step"]) == int(w["step"])
    np.testing.assert_array_equal(g["images"]["head"], w["images"]["head"])
    np.testing.assert_array_equal(g["masks"]["head"], w["masks"]["head"])
    np.testing.assert_array_equal(g["joint_actions"], w["joint_actions"])
  assert ((final / build.NORM_STATS).read_text()
          == (build.dataset_dir(root / "tfds", "bowl") / build.NORM_STATS).read_text())
  # kept again, then one episode's file changes: only that one is read again
  monkeypatch.setattr(robot_dataset.RobotDataset, "read_episode", killed_in_the_third)
  reads.clear()
  with pytest.raises(KeyboardInterrupt):
    build.build(src, tmp_path / "again", "bowl", progress=False)
  changed = ok[0]
  st = (src / changed).stat()
  os.utime(src / changed, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
  reads.clear()
  monkeypatch.setattr(robot_dataset.RobotDataset, "read_episode",
                      lambda self, path: reads.append(path.name) or read_episode(self, path))
  report = build.build(src, tmp_path / "again", "bowl", progress=False)
  assert report["episodes_resumed"] == len(ok) - 1 and changed in reads
  os.utime(src / changed, ns=(st.st_atime_ns, st.st_mtime_ns))


def test_reading_workers_build_the_records_one_process_builds(built, tmp_path, monkeypatch):
  """readers=2 (episodes read in two worker processes, ahead of the writing) against the
  fixture's build in one process: the same report (the corrupt episode skipped with its error,
  raised in a worker), records, order and statistics, nothing kept afterwards; a build cut in
  its third episode resumes in the workers from the two it kept."""
  root, names, straight = built
  src, want = root / "collection", root / "tfds"
  report = build.build(src, tmp_path / "tfds", "bowl", progress=False, readers=2)
  assert report["readers"] == 2 and straight["readers"] == 1
  for k in ("episodes_read", "episodes_skipped", "skipped", "steps", "steps_per_split",
            "episodes", "head_bytes_per_frame", "wrist_bytes_per_frame", "mask_bytes_per_frame"):
    assert report[k] == straight[k], k
  assert report["skipped"][0]["file"] == names["corrupt"]
  final = build.dataset_dir(tmp_path / "tfds", "bowl")
  assert not build.episode_cache_dir(final).exists()
  for g, w in _record_pairs(tmp_path / "tfds", want):
    assert int(g["episode_id"]) == int(w["episode_id"]) and int(g["step"]) == int(w["step"])
    for cam in ("head", "left_wrist", "right_wrist"):
      np.testing.assert_array_equal(g["images"][cam], w["images"][cam])
    np.testing.assert_array_equal(g["masks"]["head"], w["masks"]["head"])
    np.testing.assert_array_equal(g["pose_actions"], w["pose_actions"])
  assert ((final / build.NORM_STATS).read_text()
          == (build.dataset_dir(want, "bowl") / build.NORM_STATS).read_text())
  reads = []
  monkeypatch.setattr(robot_dataset.RobotDataset, "read_episode", _killed_in_the_third(reads))
  with pytest.raises(KeyboardInterrupt):
    build.build(src, tmp_path / "cut", "bowl", progress=False, readers=1)
  monkeypatch.undo()
  resumed = build.build(src, tmp_path / "cut", "bowl", progress=False, readers=2)
  kept = len([n for n in reads if n != names["corrupt"]])
  assert resumed["episodes_resumed"] == kept > 0 and resumed["episodes_read"] == 3
  for g, w in _record_pairs(tmp_path / "cut", want):
    np.testing.assert_array_equal(g["images"]["head"], w["images"]["head"])
    np.testing.assert_array_equal(g["joint_actions"], w["joint_actions"])


def test_auto_readers_share_the_cores_between_builds():
  from data_pipelines.episode_dataset import MAX_READERS, auto_readers
  assert auto_readers(1, cores=2) == 1 and auto_readers(1, cores=7) == 1  # a start costs more
  assert auto_readers(1, cores=16) == MAX_READERS == 8
  assert auto_readers(3, cores=16) == 4 and auto_readers(8, cores=16) == 1
  assert auto_readers(0, cores=8) == 7


def test_spill_stand_in_refuses_remote_paths():
  from data_pipelines import tfds_spill
  with pytest.raises(ValueError, match="gs://b/x.*TensorFlow"):
    tfds_spill.LOCAL_TF.io.gfile.GFile("gs://b/x", "wb")


def test_failed_build_leaves_no_dataset(tmp_path):
  rc.write_collection(tmp_path / "c", corrupt=False)
  (tmp_path / "c" / "calibration.json").write_text("{not json")
  with pytest.raises(Exception, match="calibration.json"):
    build.build(tmp_path / "c", tmp_path / "tfds", "bowl", progress=False)
  parent = build.dataset_dir(tmp_path / "tfds", "bowl").parent
  assert not parent.exists() or not list(parent.iterdir())


def test_split_whose_every_episode_is_bad_names_the_folder_and_the_errors(tmp_path):
  got = rc.write_collection(tmp_path / "c", corrupt=False)
  names = got["train"] + got["validation"]
  for name in names:  # every episode truncated: each one a documented skip, the splits empty
    path = tmp_path / "c" / name
    path.write_bytes(path.read_bytes()[:1000])
  with pytest.raises(RecordingError) as e:
    build.build(tmp_path / "c", tmp_path / "tfds", "bowl", progress=False)
  msg = str(e.value)
  assert str(tmp_path / "c") in msg and "expected at least one readable episode among its" in msg
  assert "every one skipped" in msg and "expected a complete HDF5 file" in msg and names[0] in msg
  parent = build.dataset_dir(tmp_path / "tfds", "bowl").parent
  assert not parent.exists() or not list(parent.iterdir())


def test_undistort_is_identity_without_distortion_and_moves_pixels_with_it(built):
  root, _, _ = built
  cal = robot_dataset.read_rig_calibration(root / "collection" / "calibration.json")
  img = np.random.default_rng(0).integers(0, 255, (*rc.HEAD_HW, 3), np.uint8)
  assert robot_dataset.undistort(img, cal) is img
  barrel = dataclasses.replace(cal, distortion=np.array([-0.3, 0.0, 0.0, 0.0, 0.0]))
  out = robot_dataset.undistort(img, barrel)
  assert out.shape == img.shape and out.dtype == np.uint8
  cy, cx = 5, 7  # near the principal point (7.5, 5.5) the image barely moves
  assert np.abs(out[cy, cx].astype(int) - img[cy, cx]).max() <= 40
  assert not np.array_equal(out, img)


def test_resolve_task():
  assert build.resolve_task("bowl.py") == "bowl"
  assert build.resolve_task("bowl") == "bowl"
  with pytest.raises(SystemExit):
    build.resolve_task("nope.py")


def test_cli_builds_and_prints_the_report(tmp_path, capsys):
  rc.write_collection(tmp_path / "c", corrupt=False)
  args = ["--config=bowl.py", f"--robot={tmp_path / 'c'}", f"--out={tmp_path / 'o'}"]
  assert build.main(args) == 0
  text = capsys.readouterr().out  # TFDS prints a line of its own before the report
  out = json.loads(text[text.rindex("\n{") + 1:])
  assert out["episodes_read"] == 3 and out["episodes_skipped"] == 0
  d = build.dataset_dir(tmp_path / "o", "bowl")
  assert out["dataset_dir"] == str(d)
  assert (d / "calibration.json").read_text() == (tmp_path / "c" / "calibration.json").read_text()


def test_stored_masks_and_lines_follow_the_kinematics(built):
  """Each record's mask is masking.robot_mask, and its line the projected FK keypoints, of the
  joints at its head frame's capture time (the camera frame as FK's world)."""
  root, names, _ = built
  ds = tfds.builder_from_directory(str(build.dataset_dir(root / "tfds", "bowl"))).as_data_source(
      "validation")
  cal = robot_dataset.read_rig_calibration(root / "collection" / "calibration.json")
  with h5py.File(root / "collection" / names["validation"][0], "r") as f:
    qpos, head_ns = f["/observations/qpos"][:], f["/observations/images/cam_high_timestamp_ns"][:]
  T_cb = cal.T_camera_base.astype(np.float32)
  geom = robot_masks.arm_geometry()
  mask_fn = jax.jit(lambda q, f: masking.robot_mask(geom, q, f, T_cb, np.eye(4), cal.K,
                                                    cal.height, cal.width))
  by_step = {int(ds[i]["step"]): ds[i] for i in range(len(ds))}
  covered = 0
  for t in (1, 4, 9, 22, rc.T - 1):  # steps 1, 4, 9 show the frames of steps 0, 3, 8
    r = by_step[t]
    frame = np.searchsorted(head_ns, t * rc.STEP_NS, side="right") - 1  # latest at or before t
    captured = int(head_ns[frame] // rc.STEP_NS)
    assert captured < t or t == 22  # 22 % 5 == 2: a frame of its own
    q14 = qpos[captured]
    q, finger = np.stack([q14[0:6], q14[7:13]]), q14[[6, 13]]
    np.testing.assert_array_equal(r["masks"]["head"], np.asarray(mask_fn(q, finger)))
    covered += int(r["masks"]["head"].sum())
    for a in range(2):
      kp = np.asarray(viperx.fk(q[a], T_cb[a]).keypoints)[[3, 0]]  # gripper, elbow (camera frame)
      uv = kp[:, :2] / kp[:, 2:] * np.diag(cal.K)[:2] + cal.K[:2, 2]
      np.testing.assert_allclose(r["line"]["head"][a], uv, atol=1e-3)
      assert r["line"]["valid"][a] == bool(np.all(kp[:, 2] > 0))
  assert covered > 0  # the arms are in view: the comparison is not between empty masks


def test_frame_joints_interpolate_between_steps():
  q = np.array([[0.0] * 14, [1.0] * 14, [3.0] * 14], np.float32)
  t = np.array([0, 10, 20])
  out = robot_masks.frame_joints(q, t, np.array([-5, 0, 5, 15, 20, 30]))
  np.testing.assert_allclose(out[:, 0], [0, 0, 0.5, 2, 3, 3])
  assert out.shape == (6, 14) and out.dtype == np.float32
