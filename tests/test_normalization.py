"""Normalization statistics: masks honoured, streaming equals one pass, round trips."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egomimic_jax.data import normalization as norm


def episodes(n=4, seed=0):
  rng = np.random.default_rng(seed)
  out = []
  for i in range(n):
    t = 20 + 7 * i
    pose_mask = rng.random((t, 100, 2)) > 0.3
    pose = rng.normal([0.1, -0.2, 0.6, 0.2, -0.2, 0.6], 0.05, (t, 100, 6))
    pose[~np.repeat(pose_mask, 3, -1)] = 1e6  # padding: must not reach the statistics
    joint_mask = rng.random((t, 100)) > 0.2
    joints = rng.normal(0.5, 0.3, (t, 100, 14))
    joints[~joint_mask] = -1e6
    joints[..., 6] = 0.045  # a gripper that never moves
    out.append(dict(proprio=rng.normal(1.0, 2.0, (t, 20)).astype(np.float32),
                    pose_actions=pose.astype(np.float32), pose_mask=pose_mask,
                    joint_actions=joints.astype(np.float32), joint_mask=joint_mask))
  return out


def accumulate(eps):
  acc = norm.StatsAccumulator()
  for e in eps:
    acc.add_batch(e)
  return acc


def test_masked_streaming_statistics_match_one_pass():
  eps = episodes()
  stats = accumulate(eps).finalize("robot")
  pose = np.concatenate([e["pose_actions"].reshape(-1, 6) for e in eps]).astype(np.float64)
  mask = np.concatenate([np.repeat(e["pose_mask"], 3, -1).reshape(-1, 6) for e in eps])
  for d in range(6):
    np.testing.assert_allclose(stats.fields["pose_actions"].mean[d], pose[mask[:, d], d].mean(),
                               rtol=1e-6)
    np.testing.assert_allclose(stats.fields["pose_actions"].std[d], pose[mask[:, d], d].std(),
                               rtol=1e-5)
    assert stats.fields["pose_actions"].count[d] == mask[:, d].sum()
  joints = np.concatenate([e["joint_actions"][e["joint_mask"]] for e in eps]).astype(np.float64)
  np.testing.assert_allclose(stats.fields["joint_actions"].mean, joints.mean(0), rtol=1e-5)
  proprio = np.concatenate([e["proprio"] for e in eps]).astype(np.float64)
  np.testing.assert_allclose(stats.fields["proprio"].std, proprio.std(0), rtol=1e-5)
  # The constant gripper gets the floor, not zero.
  assert stats.fields["joint_actions"].std[6] == pytest.approx(norm.DEFAULT_EPSILON)


def test_merged_workers_equal_one_accumulator():
  eps = episodes()
  a, b = accumulate(eps[:1]), accumulate(eps[1:])
  a.merge(b)
  one = accumulate(eps).finalize("robot")
  merged = a.finalize("robot")
  for k in one.fields:
    np.testing.assert_allclose(merged.fields[k].mean, one.fields[k].mean, rtol=1e-6)
    np.testing.assert_allclose(merged.fields[k].std, one.fields[k].std, rtol=1e-6)


def test_normalized_train_data_is_standard():
  eps = episodes()
  stats = accumulate(eps).finalize("robot")
  z = [norm.normalize(e, stats) for e in eps]
  pose = np.concatenate([x["pose_actions"][x["pose_mask"][..., 0]][:, :3] for x in z])
  np.testing.assert_allclose(pose.mean(0), 0, atol=1e-4)
  np.testing.assert_allclose(pose.std(0), 1, atol=1e-4)
  assert z[0]["pose_mask"] is eps[0]["pose_mask"]  # fields without statistics pass through


def test_round_trip_numpy_jax_and_json(tmp_path):
  stats = accumulate(episodes()).finalize("robot")
  stats.save(tmp_path / "stats.json")
  loaded = norm.NormStats.load(tmp_path / "stats.json")
  assert loaded.embodiment == "robot" and loaded.mode == "gaussian"
  for k, g in stats.fields.items():
    np.testing.assert_array_equal(loaded.fields[k].mean, g.mean)  # float32 survives JSON exactly
    np.testing.assert_array_equal(loaded.fields[k].std, g.std)
  batch = {k: v[:4] for k, v in episodes(1, seed=5)[0].items()}
  back = norm.unnormalize(norm.normalize(batch, loaded), loaded)
  for k in batch:
    np.testing.assert_allclose(back[k], batch[k], rtol=1e-5, atol=1e-4)
  jbatch = jax.tree.map(jnp.asarray, batch)
  z = jax.jit(lambda b: norm.normalize(b, loaded))(jbatch)
  assert isinstance(z["proprio"], jax.Array) and z["proprio"].dtype == jnp.float32
  np.testing.assert_allclose(z["proprio"], norm.normalize(batch, loaded)["proprio"], rtol=1e-6)
  jback = jax.jit(lambda b: norm.unnormalize(b, loaded))(z)
  np.testing.assert_allclose(jback["joint_actions"], batch["joint_actions"], rtol=1e-5, atol=1e-4)


def test_no_action_norm_mode_leaves_actions(tmp_path):
  stats = accumulate(episodes()).finalize("hand", mode="no_action_norm")
  stats.save(tmp_path / "s.json")
  stats = norm.NormStats.load(tmp_path / "s.json")
  assert stats.mode == "no_action_norm"
  batch = episodes(1, seed=6)[0]
  z = norm.normalize(batch, stats)
  np.testing.assert_array_equal(z["pose_actions"], batch["pose_actions"])
  np.testing.assert_array_equal(z["joint_actions"], batch["joint_actions"])
  assert not np.allclose(z["proprio"], batch["proprio"])
  assert stats.with_mode("gaussian").applies_to("pose_actions")
  with pytest.raises(ValueError, match="mode"):
    stats.with_mode("minmax")


def test_bad_masks_and_empty_dims():
  acc = norm.StatsAccumulator()
  with pytest.raises(ValueError, match="does not fit"):
    acc.add("pose_actions", np.zeros((3, 100, 6)), np.ones((3, 100, 4), bool))
  acc.add("pose_actions", np.zeros((3, 100, 6)), np.zeros((3, 100, 2), bool))
  with pytest.raises(ValueError, match="no unmasked sample"):
    acc.finalize("robot")
  stats = accumulate(episodes(1)).finalize("robot")
  with pytest.raises(ValueError, match="20 dims"):
    norm.normalize({"proprio": np.zeros((2, 6))}, stats)
