"""Hand TFDS dataset: camera-frame chunks through the head's motion, records built from MPS
recordings, skipped recordings, the CLI's atomic build, hand batches from the loader (with the
visual modes drawn)."""

import json

import jax
import numpy as np
import pytest
import tensorflow_datasets as tfds

import hand_recordings as hr
import robot_collection as rc
from data_pipelines import build, hand_dataset
from data_pipelines.aria import rotations, time_alignment, undistort
from data_pipelines.aria.synthetic import head_trajectory
from data_pipelines.aria.trajectory import trajectory_from_poses
from data_pipelines.errors import RecordingError
from egomimic_jax.data import chunking, loader, masking, schema
from egomimic_jax.data.normalization import NormStats

B = 4
STEP_NS = 10_000_000  # 1 s over 100 chunk steps


@pytest.fixture(scope="module")
def built(tmp_path_factory):
  root = tmp_path_factory.mktemp("hand")
  names = hr.write_folder(root / "aria")
  report = build.build(root / "aria", root / "tfds", "bowl", progress=False, embodiment="hand",
                       image_hw=hr.HW)
  return root, names, report


def _records(root, split="train"):
  d = build.dataset_dir(root / "tfds", "bowl", "hand")
  ds = tfds.builder_from_directory(str(d)).as_data_source(split)
  return [ds[i] for i in range(len(ds))]


def _chunks_through(traj, t_us, points_world, frame_ns, T_device_camera):
  """The pipeline's functions: hand samples (device frame) -> world -> camera at each frame."""
  T_world_device = time_alignment.interpolate_T_world_device(traj, t_us * 1000)[0]
  points_device = np.einsum("nji,nhj->nhi", T_world_device[:, :3, :3],
                            points_world - T_world_device[:, None, :3, 3])
  T_cw, inside = time_alignment.camera_poses(traj, frame_ns, T_device_camera)
  world, valid = time_alignment.hand_track_world(traj, t_us, points_device,
                                                 np.ones(points_world.shape[:2], bool))
  assert inside.all()
  return chunking.hand_action_chunks(t_us * 1000, world, valid, frame_ns, T_cw)


def _palm_at(t_ns: int) -> np.ndarray:
  """(2, 3) where the recording's palms are at a frame time, as sample_hand_track takes them:
  on their line between two tracked samples, else the nearest tracked sample's place."""
  t = hr.hand_us() * 1000
  tracked = hr.confidence(len(t)) > 0
  hi = int(np.searchsorted(t, t_ns, side="right"))
  lo = hi - 1
  out = hr.palm_camera(np.array([t_ns // 1000]))[0]
  for h in range(2):
    if not (tracked[lo, h] and tracked[hi, h]):
      near = lo if tracked[lo, h] and (t_ns - t[lo] <= t[hi] - t_ns or not tracked[hi, h]) else hi
      out[h] = hr.palm_camera(t[near:near + 1] // 1000)[0, h]
  return out


def test_world_fixed_hand_moves_against_the_head_in_the_camera_frame():
  T_dc = undistort.T_device_pinhole(hr.camera(), hr.pinhole())
  t_us = 5_000_000 + np.arange(2000, dtype=np.int64) * 1000
  # Head walking along world x without turning: the fixed hand slides back by the same amount.
  R = rotations.quat_xyzw_to_mat(np.array([0.0, 0.0, 0.3, 0.95]) / np.hypot(0.3, 0.95))
  p = np.stack([0.3 * (t_us - t_us[0]) * 1e-6, np.zeros(2000), np.full(2000, 1.6)], -1)
  walk = trajectory_from_poses(t_us, rotations.make_T(np.broadcast_to(R, (2000, 3, 3)), p))
  hand_world = (walk.T_world_device[0] @ T_dc @ [0.0, 0.05, 0.4, 1.0])[:3]
  samples = t_us[::33]
  pts = np.broadcast_to(hand_world + [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]], (len(samples), 2, 3))
  idx = np.array([100, 400, 800])  # ms into the recording
  ch = _chunks_through(walk, samples, pts, t_us[idx] * 1000, T_dc)
  ref = np.einsum("fij,hj->fhi", rotations.inv_T(walk.T_world_device[idx] @ T_dc)[:, :3, :3],
                  hand_world + [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]])
  ref += rotations.inv_T(walk.T_world_device[idx] @ T_dc)[:, None, :3, 3]
  assert ch.pose_mask.all()
  got = ch.pose.reshape(3, 100, 2, 3)
  np.testing.assert_allclose(got, np.broadcast_to(ref[:, None], got.shape), atol=1e-6)
  R_wc = (walk.T_world_device[0] @ T_dc)[:3, :3]
  np.testing.assert_allclose(ref[1, 0] - ref[0, 0], -R_wc.T @ (p[400] - p[100]), atol=1e-12)
  assert np.linalg.norm(ref[1, 0] - ref[0, 0]) > 0.08  # 0.09 m walked

  # Turning and walking head, hand moving on a line in the world: step k is the hand at t + k/100 s
  # seen from the camera at t (float64 reference on the trajectory's own samples).
  traj = head_trajectory(5_000_000, 2.0)
  v = np.array([[0.2, -0.1, 0.05], [-0.1, 0.0, 0.3]])
  start = (traj.T_world_device[0] @ T_dc @ [0.0, 0.05, 0.4, 1.0])[:3]
  along = lambda tt: start + v[None] * ((tt - t_us[0]) * 1e-6)[:, None, None]
  idx = np.array([100, 400, 1500])
  ch = _chunks_through(traj, samples, along(samples), t_us[idx] * 1000, T_dc)
  T_cw = rotations.inv_T(traj.T_world_device[idx] @ T_dc)
  for f, i in enumerate(idx):
    steps_us = t_us[i] + np.arange(100) * 10_000
    want = np.einsum("ij,khj->khi", T_cw[f, :3, :3], along(steps_us)) + T_cw[f, :3, 3]
    ok = ch.pose_mask[f]
    np.testing.assert_array_equal(ok, (steps_us <= samples[-1])[:, None].repeat(2, 1))
    np.testing.assert_allclose(ch.pose[f].reshape(100, 2, 3)[ok], want[ok], atol=1e-6)
    assert (ch.pose[f].reshape(100, 2, 3)[~ok] == 0).all()
  assert not ch.pose_mask[2].all()  # the last frame's chunk passes the track's end


def test_records_have_the_field_contract(built):
  root, _, _ = built
  records = _records(root) + _records(root, "validation")
  H, W = hr.HW
  C = schema.CHUNK
  expect = {"proprio": ((6,), np.float32), "pose_actions": ((C, 6), np.float32),
            "pose_mask": ((C, 2), np.bool_)}
  feats = tfds.builder_from_directory(str(build.dataset_dir(root / "tfds", "bowl", "hand"))).info
  for k, dtype in (("timestamp_ns", np.int64), ("episode_id", np.int64), ("step", np.int32)):
    assert feats.features[k].np_dtype == dtype, k  # scalars read back as Python ints
  for r in records:
    for k, (shape, dtype) in expect.items():
      assert r[k].shape == shape and r[k].dtype == dtype, k
    assert set(r["images"]) == {"head"}
    assert r["images"]["head"].shape == (H, W, 3) and r["images"]["head"].dtype == np.uint8
    m = r["masks"]["head"]
    assert m.shape == (H, W) and m.dtype == np.uint8 and set(np.unique(m)) <= {0, 1}
    assert r["line"]["head"].shape == (2, 2, 2) and r["line"]["head"].dtype == np.float32
    assert r["line"]["valid"].shape == (2,) and r["line"]["valid"].dtype == np.bool_
    lines = r["line"]["head"][r["line"]["valid"]]
    assert ((lines >= 0) & (lines <= [W - 1, H - 1])).all()
    assert m.any() == r["line"]["valid"].any()
    assert int(r["timestamp_ns"]) == hr.frame_ns()[int(r["step"])]
  assert {int(r["episode_id"]) for r in records} == {
      hand_dataset.episode_id(f"mps_{n}_vrs") for n in built[1].values() if n != "nohands"}
  # The hands were made on straight lines in the camera frame: proprio is their place at the frame.
  train = _records(root)
  assert sum(r["line"]["valid"].all() for r in train) > 10  # both hands in view most of the time
  for r in train:
    want = _palm_at(int(r["timestamp_ns"]))
    tracked = (r["proprio"].reshape(2, 3) != 0).any(1)
    np.testing.assert_allclose(r["proprio"].reshape(2, 3)[tracked], want[tracked], atol=1e-5)
    p0 = r["pose_actions"][0].reshape(2, 3)
    np.testing.assert_allclose(p0[r["pose_mask"][0]], want[r["pose_mask"][0]], atol=1e-3)


def test_pose_mask_false_past_the_end_and_where_the_hand_is_missing(built):
  root, _, _ = built
  end_ns = hr.hand_us()[-1] * 1000
  t = hr.hand_us() * 1000
  gap = (t[min(hr.LEFT_MISSING) - 1], t[max(hr.LEFT_MISSING) + 1])  # left untracked inside
  seen_end = seen_gap = seen_missing_now = 0
  for r in _records(root):
    steps = int(r["timestamp_ns"]) + np.arange(schema.CHUNK) * STEP_NS
    mask = r["pose_mask"]
    assert not mask[steps > end_ns].any()
    seen_end += (steps > end_ns).any()
    inside = (steps > gap[0]) & (steps < gap[1])
    assert not mask[inside, 0].any()
    seen_gap += inside.any() and mask[:, 0].any()
    if (r["proprio"][:3] == 0).all():  # left not tracked now: no left supervision at all
      seen_missing_now += 1
      assert not mask[:, 0].any() and mask[:, 1].any()
    assert (r["pose_actions"].reshape(-1, 2, 3)[~mask] == 0).all()
    assert mask.any(0).any() and mask.mean(0).max() >= hand_dataset.MIN_CHUNK_VALID
  assert seen_end and seen_gap and seen_missing_now


def test_report_counts_drops_and_skips_the_recording_without_hands(built):
  root, names, report = built
  d = build.dataset_dir(root / "tfds", "bowl", "hand")
  saved = json.loads((d / build.REPORT).read_text())
  assert saved["episodes_read"] == 2 and saved["episodes_skipped"] == 1
  skip = saved["skipped"][0]
  assert skip["file"] == "mps_nohands_vrs" and "no tracked hand" in skip["error"]
  assert "wrist_and_palm_poses.csv" in skip["error"]
  assert saved["frames"] == 2 * hr.FRAMES
  assert saved["frames_dropped"] == saved["frames"] - saved["steps"] > 0
  assert saved["frames_without_hand"] == 2 * 3  # 3 frames of each recording fall in the gap
  assert saved["frames_with_short_chunks"] > 0 and saved["frames_without_slam_pose"] == 0
  assert saved["head_bytes_per_frame"] > 0 and saved["mask_bytes_per_frame"] > 0
  assert saved["dataset_bytes_per_step"] > 0
  ep = saved["episodes"][f"mps_{names['train']}_vrs"]
  assert ep["metadata"] == hr.METADATA and ep["mask_landmarks"] and ep["split"] == "train"
  assert "metadata" not in saved["episodes"][f"mps_{names['validation']}_vrs"]
  cam = json.loads((d / hand_dataset.CAMERA).read_text())
  np.testing.assert_allclose(cam["K"], hr.pinhole().K)
  assert (cam["height"], cam["width"]) == hr.HW


def test_reading_workers_build_the_records_one_process_builds(built, tmp_path):
  """readers=2 against the fixture's one-process build: the same report (the recording without
  hands skipped with its error, raised in a worker), statistics and records."""
  root, _, straight = built
  report = build.build(root / "aria", tmp_path / "tfds", "bowl", progress=False,
                       embodiment="hand", image_hw=hr.HW, readers=2)
  assert report["readers"] == 2
  for k in ("episodes_read", "episodes_skipped", "skipped", "steps", "frames", "episodes",
            "frames_dropped", "head_bytes_per_frame", "mask_bytes_per_frame"):
    assert report[k] == straight[k], k
  got_dir, want_dir = (build.dataset_dir(d, "bowl", "hand") for d in (tmp_path / "tfds",
                                                                       root / "tfds"))
  assert (got_dir / build.NORM_STATS).read_text() == (want_dir / build.NORM_STATS).read_text()
  for split in ("train", "validation"):
    got = tfds.data_source("hand_dataset/bowl", data_dir=str(tmp_path / "tfds"), split=split)
    want = tfds.data_source("hand_dataset/bowl", data_dir=str(root / "tfds"), split=split)
    assert len(got) == len(want) > 0
    for i in range(len(want)):
      np.testing.assert_array_equal(got[i]["images"]["head"], want[i]["images"]["head"])
      np.testing.assert_array_equal(got[i]["pose_actions"], want[i]["pose_actions"])
      assert int(got[i]["step"]) == int(want[i]["step"])


def test_norm_stats_are_train_only_and_skip_missing_hands(built):
  root, _, _ = built
  stats = NormStats.load(build.dataset_dir(root / "tfds", "bowl", "hand") / build.NORM_STATS)
  assert stats.embodiment == "hand"
  p = np.stack([r["proprio"] for r in _records(root)]).reshape(-1, 2, 3)
  tracked = (p != 0).any(-1)
  want = np.concatenate([p[tracked[:, h], h].mean(0) for h in range(2)])
  np.testing.assert_allclose(stats.fields["proprio"].mean, want, atol=1e-5)


def test_other_task_bad_metadata_or_no_usable_frame_is_a_recording_error(built, tmp_path):
  root, names, _ = built
  path = root / "aria" / f"mps_{names['train']}_vrs"
  opts = hand_dataset.HandOptions(hr.pinhole())
  with pytest.raises(RecordingError, match=r"_episode.json: task: expected 'laundry'"):
    hand_dataset.recording_steps(path, opts, task="laundry")
  # Every chunk of this recording crosses a tracking gap or its end: none is whole.
  whole = hand_dataset.HandOptions(hr.pinhole(), min_chunk_valid=1.0)
  with pytest.raises(RecordingError, match=r"_vrs: frames: expected at least one RGB frame"):
    hand_dataset.recording_steps(path, whole)
  (tmp_path / "x_episode.json").write_text("[1, 2]")
  with pytest.raises(RecordingError, match="x_episode.json: file: expected a JSON object"):
    hand_dataset.read_metadata(tmp_path / "x_episode.json")


def test_cli_build_is_atomic(built, tmp_path, capsys, monkeypatch):
  root, _, _ = built
  args = ["--config=bowl", f"--hand={root / 'aria'}", f"--out={tmp_path / 'o'}",
          f"--hand_hw={hr.HW[0]},{hr.HW[1]}"]
  assert build.main(args) == 0
  text = capsys.readouterr().out
  out = json.loads(text[text.rindex("\n{") + 1:])
  d = build.dataset_dir(tmp_path / "o", "bowl", "hand")
  assert out["dataset_dir"] == str(d) and out["episodes_skipped"] == 1 and out["steps"] > 0
  first = (d / build.REPORT).read_text()
  calls = []

  def interrupted(self, path):
    calls.append(path)
    if len(calls) > 1:
      raise RuntimeError("interrupted")
    return orig(self, path)

  orig = hand_dataset.HandDataset.read_episode
  monkeypatch.setattr(hand_dataset.HandDataset, "read_episode", interrupted)
  for out_dir in (tmp_path / "o", tmp_path / "fresh"):  # over an old build, and into nothing
    calls.clear()
    with pytest.raises(RuntimeError, match="interrupted"):
      build.main([a if not a.startswith("--out") else f"--out={out_dir}" for a in args])
    left = sorted(p.name for p in build.dataset_dir(out_dir, "bowl", "hand").parent.iterdir())
    assert left == (["1.0.0"] if out_dir.name == "o" else [])
  assert (d / build.REPORT).read_text() == first  # the old build is whole


def test_hand_source_draws_the_stored_masks_and_lines(built):
  root, _, _ = built
  d = build.dataset_dir(root / "tfds", "bowl", "hand")
  raw = loader.DatasetSource(d, schema.HAND, B, prefetch=0)
  src = loader.DatasetSource(d, schema.HAND, B, prefetch=0, visual_mode="mask_line")
  th = masking.line_thickness(*hr.HW)
  blacked = 0
  for step in range(3):
    head, before = src.get(step)["images"]["head"], raw.get(step)["images"]["head"]
    for img, was, i in zip(head, before, src.indices(step)):
      r = src.data[int(i)]
      mask = r["masks"]["head"].astype(bool)
      line = np.asarray(masking.line_mask(*hr.HW, r["line"]["head"], th, r["line"]["valid"]))
      assert np.all(img[mask & ~line] == 0)  # masked pixels are black
      np.testing.assert_array_equal(img[line], np.broadcast_to(masking.RED, img[line].shape))
      np.testing.assert_array_equal(img[~mask & ~line], was[~mask & ~line])
      blacked += int((was[mask & ~line] != 0).any(-1).sum())
  assert blacked > 0  # the masks covered pixels that were not black already
  raw.close()
  src.close()


def test_hand_source_serves_schema_batches_and_the_loop_builds_it(built, tmp_path):
  root, _, _ = built
  d = build.dataset_dir(root / "tfds", "bowl", "hand")
  src = loader.DatasetSource(d, schema.HAND, B, prefetch=0)
  b = src.get(0)
  shapes = lambda t: jax.tree.map(lambda x: (tuple(x.shape), np.dtype(x.dtype)), t)
  assert shapes(b) == shapes(schema.batch_spec(schema.HAND, B, hr.HW, hr.HW)) == shapes(src.spec())
  assert (b["embodiment"] == schema.HAND).all() and src.head_hw == hr.HW
  ahead = loader.DatasetSource(d, schema.HAND, B, prefetch=2)
  for step in (3, 0):
    jax.tree.map(np.testing.assert_array_equal, ahead.get(step), src.get(step))
  ahead.close()
  with pytest.raises(ValueError, match="'hand' dataset; expected 'robot'"):
    loader.DatasetSource(d, schema.ROBOT, B, prefetch=0)

  import train_setup
  from egomimic_jax.train import loop, methods, sharding

  rc.write_collection(tmp_path / "robot", corrupt=False)
  build.build(tmp_path / "robot", tmp_path / "tfds", "bowl", progress=False)
  c = train_setup.config("egomimic")
  c.data.update(source="tfds", robot_dataset=str(build.dataset_dir(tmp_path / "tfds", "bowl")),
                hand_dataset=str(d), head_hw=hr.HW, wrist_hw=rc.WRIST_HW)
  sources = loop.make_sources(methods.resolve(c), sharding.make_mesh())
  hand = sources[schema.HAND]
  assert isinstance(hand, loader.DatasetSource) and hand.embodiment == schema.HAND
  # egomimic: data.mask and data.line on, for both embodiments.
  assert hand.visual_mode == sources[schema.ROBOT].visual_mode == "mask_line"
  hb = hand.get(0)
  assert hb["pose_actions"].shape == (c.data.hand_batch, c.data.chunk, schema.POSE_DIM)
  assert "left_wrist" not in hb["images"] and "joint_actions" not in hb
  for s in sources.values():
    s.close()
