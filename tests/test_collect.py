"""Robot collection end to end: a tiny episode written as ALOHA HDF5, read back with h5py and with
the dataset reader."""

import json

import h5py
import ml_collections
import numpy as np
import pytest

from data_pipelines.aloha import reader
from experiments import collect, config_loading
from experiments.configs import bowl, groceries, laundry


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
  cfg = bowl.get_config("smoke")
  cfg.env.episode_s = 0.4  # 20 control steps
  cfg.collect.chunk_steps = 10
  cfg.collect.batch = 2
  cfg.collect.head_hw = (12, 16)
  cfg.collect.wrist_hw = (8, 10)
  out = tmp_path_factory.mktemp("robot")
  c = collect.RobotCollector(cfg)
  points = c.collect([0, 7], out, seed=3, n_real=1)  # episode 7 is padding: not written
  return cfg, out, points, c


def test_files_are_complete_and_only_real_episodes_written(collected):
  _, out, points, _ = collected
  assert sorted(p.name for p in out.iterdir()) == ["episode_000000.hdf5"]
  assert len(points) == 1


def test_aloha_layout_shapes_and_rates(collected):
  cfg, out, _, _ = collected
  with h5py.File(out / "episode_000000.hdf5") as f:
    T = 20
    assert f["/observations/qpos"].shape == (T, 14)
    assert f["/observations/qvel"].shape == (T, 14)
    assert f["/action"].shape == (T, 14)
    assert f["/observations/images/cam_left_wrist"].shape == (T, 8, 10, 3)
    assert f["/observations/images/cam_right_wrist"].dtype == np.uint8
    head = f["/observations/images/cam_high"]
    ts = f["/observations/images/cam_high_timestamp_ns"][:]
    assert head.shape == (12, 12, 16, 3)  # 30 fps over 0.4 s
    assert np.all(np.diff(ts) > 0)
    np.testing.assert_allclose(np.mean(np.diff(ts)) / 1e9, 1 / 30, rtol=0.2)
    steps = f["/observations/timestamp_ns"][:]
    np.testing.assert_array_equal(np.diff(steps), 20_000_000)  # 50 Hz
    assert f.attrs["control_hz"] == 50.0 and f.attrs["head_fps"] == 30.0
    assert f.attrs["task"] == "bowl" and f.attrs["embodiment"] == "robot"
    scene = json.loads(f.attrs["scene"])
    assert {"toy", "bowl", "toy_pose", "bowl_pose", "mount_pos"} <= set(scene)
    assert f.attrs["collection_time_s"] == pytest.approx(cfg.env.episode_s
                                                        + cfg.collect.reset_overhead_s)
    # The first observation is the reset pose, the gripper open.
    q = f["/observations/qpos"][:]
    assert np.all(np.isfinite(q)) and abs(q[0, 13] - 0.045) < 1e-3
    assert head[:].std() > 0  # something was rendered
    stored = {k: f[k][:] for k in (reader.QPOS, reader.QVEL, reader.ACTION) + reader.IMAGE_KEYS}
  # The dataset builders' reader accepts the file and returns what it holds.
  ep = reader.read_episode(out / "episode_000000.hdf5")
  assert ep.num_steps == T and ep.attrs["task"] == "bowl" and ep.attrs["scene"] == scene
  for k, got in ((reader.QPOS, ep.qpos), (reader.QVEL, ep.qvel), (reader.ACTION, ep.action)):
    np.testing.assert_array_equal(got, stored[k], err_msg=k)
  for k in reader.IMAGE_KEYS:
    np.testing.assert_array_equal(ep.images[k], stored[k], err_msg=k)
  np.testing.assert_array_equal(ep.timestamp_ns, steps)
  np.testing.assert_array_equal(np.diff(ep.timestamp_ns), round(1e9 / ep.attrs["control_hz"]))
  np.testing.assert_array_equal(ep.head_timestamp_ns, ts)
  assert ep.head_valid.all() and np.all(ep.head_timestamp_ns[ep.head_index] <= ep.timestamp_ns)


def test_a_rerun_collects_only_what_is_missing_and_matches_a_straight_run(collected, tmp_path):
  """Collection stopped after episode 0 (with a half-written episode 1 left behind) and run again
  collects episode 1 only, keeps episode 0's file as it was, and ends with the files of an
  uninterrupted run: an episode depends on (seed, id), not on the batch it was simulated in."""
  cfg, _, _, c = collected
  straight, resumed = tmp_path / "straight", tmp_path / "resumed"
  assert collect.collect_robot(cfg, straight, 2, collector=c) == [0, 1]  # one batch of two
  assert collect.collect_robot(cfg, resumed, 1, collector=c) == [0]  # episode 0 beside padding
  kept = (resumed / "episode_000000.hdf5").stat().st_mtime_ns
  (resumed / "episode_000001.hdf5.tmp").write_bytes(b"cut short")
  assert collect.collect_robot(cfg, resumed, 2, collector=c) == [1]
  assert sorted(p.name for p in resumed.iterdir()) == sorted(p.name for p in straight.iterdir()) \
      == ["calibration.json", "collection.json", "episode_000000.hdf5", "episode_000001.hdf5"]
  assert (resumed / "episode_000000.hdf5").stat().st_mtime_ns == kept
  assert collect.collect_robot(cfg, resumed, 2, collector=c) == []  # complete: nothing to do
  for name in ("episode_000000.hdf5", "episode_000001.hdf5"):
    with h5py.File(straight / name) as a, h5py.File(resumed / name) as b:
      for k in ("/observations/qpos", "/action", "/observations/images/cam_high"):
        np.testing.assert_array_equal(a[k][:], b[k][:], err_msg=f"{name} {k}")
      assert a.attrs["episode"] == b.attrs["episode"] == int(name[8:14])
  assert (resumed / "calibration.json").read_text() == (straight / "calibration.json").read_text()


def test_rig_calibration(collected):
  _, _, _, c = collected
  cal = collect.rig_calibration(c.env, (480, 640))
  K = np.array(cal["head_camera"]["K"])
  assert K[0, 0] == pytest.approx(266.5, abs=0.5)  # EgoMimic's rectified Aria pinhole
  for arm in ("left", "right"):
    T = np.array(cal[f"T_camera_base_{arm}"])
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    assert T[2, 3] > 0.1  # the arm's base is in front of the camera


@pytest.mark.slow  # a second env reset and the sensors' render compile: about 2.5 min on 2 cores
def test_evaluation_sees_what_collection_recorded(collected):
  """The evaluation's sensors on episode 0 of the "collected" layout (the reset that collection
  started episode 0 from) give the recorded frame bit for bit (head and wrist cameras) and the
  proprioception the dataset reader computes from the recorded joints and calibration.json: no
  skew between training data and what a policy sees in evaluation."""
  import jax

  from data_pipelines.aloha import hdf5_writer, rig_calibration
  from egomimic_jax.eval import conditions, observation, policies

  cfg, out, _, c = collected
  conds = conditions.make(1, seed=3, layout="collected")  # evaluate --layout=collected --seed=3
  spec = policies.PolicySpec(kind="replay", head_hw=tuple(cfg.collect.head_hw),
                             wrist_hw=tuple(cfg.collect.wrist_hw))
  sensors = observation.Sensors(c.env, spec)
  reset_observe = jax.jit(lambda k, l: sensors(c.env.reset(k, l)))
  obs = reset_observe(conds.keys[0], conds.layouts[0])
  cal_path = out.parent / "calibration.json"  # as the collect command writes it
  hdf5_writer.write_json_atomic(cal_path, collect.rig_calibration(c.env, tuple(cfg.collect.head_hw)))
  cal = rig_calibration.read_rig_calibration(cal_path)
  with h5py.File(out / "episode_000000.hdf5") as f:
    np.testing.assert_array_equal(obs["images"]["head"], f["/observations/images/cam_high"][0])
    for side in ("left", "right"):
      np.testing.assert_array_equal(obs["images"][f"{side}_wrist"],
                                    f[f"/observations/images/cam_{side}_wrist"][0])
    want = reader.robot_proprio(f["/observations/qpos"][:1], cal)[0]
  np.testing.assert_allclose(obs["proprio"], want, atol=1e-5)


def test_config_names_resolve():
  path = config_loading.resolve("bowl.py:smoke")
  assert path.endswith("experiments/configs/bowl.py:smoke")
  with pytest.raises(SystemExit, match="no such file"):
    config_loading.resolve("nope.py")


@pytest.mark.parametrize("variant", ["", "smoke", "cpu"])
def test_bowl_variants_train_on_what_they_collect(variant):
  """Every variant's loader sizes are its collection sizes (the loader does not resize) and its
  chunk reaches the 1 s that evaluation executes of it (25 steps at 25 Hz)."""
  from experiments.configs import bowl
  c = bowl.get_config(variant)
  assert tuple(c.data.head_hw) == tuple(c.collect.head_hw)
  assert tuple(c.data.wrist_hw) == tuple(c.collect.wrist_hw)
  # One value each: an override of either field (as --config.collect.head_hw=96,128 makes) sets
  # what training reads too, and the frozen copy a run records keeps them equal.
  c.collect.head_hw = (96, 128)
  c.data.wrist_hw = (24, 32)
  frozen = ml_collections.FrozenConfigDict(c)
  assert tuple(frozen.data.head_hw) == (96, 128) and tuple(frozen.collect.wrist_hw) == (24, 32)
  if variant != "smoke":  # smoke trains 8-step chunks for speed; it is never evaluated for points
    assert c.data.chunk >= 25
  with pytest.raises(ValueError, match="unknown variant"):
    bowl.get_config("big")


@pytest.mark.slow
@pytest.mark.parametrize("task", ["laundry", "groceries"])
def test_bimanual_task_episodes_carry_their_scene(task, tmp_path):
  """Laundry and Groceries collections write the same ALOHA layout, with the task's own scene
  facts (shirt color and layout; bag position and pack poses) and collection time."""
  cfg = {"laundry": laundry, "groceries": groceries}[task].get_config("smoke")
  cfg.env.episode_s = 0.2
  cfg.collect.update(chunk_steps=10, batch=1, head_hw=(12, 16), wrist_hw=(8, 10))
  collect.RobotCollector(cfg).collect([4], tmp_path, seed=0)
  with h5py.File(tmp_path / "episode_000004.hdf5") as f:
    assert f["/action"].shape == (10, 14)
    assert f["/observations/images/cam_high"][:].std() > 0
    assert f.attrs["task"] == task
    assert f.attrs["collection_time_s"] == pytest.approx(
        cfg.env.episode_s + cfg.collect.reset_overhead_s)
    scene = json.loads(f.attrs["scene"])
  if task == "laundry":
    assert {"shirt_color", "shirt_rgb", "shirt_layout", "panels"} <= set(scene)
  else:
    assert 0 <= scene["bag_position"] < 10
    assert np.array(scene["pack_poses"]).shape == (3, 7)


@pytest.mark.parametrize("embodiment", ["robot", "hand"])
def test_the_command_exits_zero_after_a_collection(embodiment, tmp_path):
  """`python -m experiments.collect` exits with status 0 once its episodes are written (absl's
  app.run exits with whatever main returns: the collectors' lists of ids must not reach it)."""
  import subprocess
  import sys
  script = f"""
import sys
from absl import app
from experiments import collect, config_loading
collect.collect_robot = collect.collect_hand = lambda cfg, out, episodes: list(range(episodes))
collect.define_flags()
sys.argv = config_loading.resolve_argv(["collect", "--config=bowl.py:smoke",
                                        "--embodiment={embodiment}", "--episodes=2",
                                        "--out={tmp_path}"])
app.run(collect.main)
"""
  run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=300, env={**__import__("os").environ, "JAX_PLATFORMS": "cpu"})
  assert run.returncode == 0, run.stderr[-2000:]
