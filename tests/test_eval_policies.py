"""Policies in the evaluation loop: normalization from checkpoints, MimicPlay's two stages, errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import train_setup
from egomimic_jax.data import batch_source, normalization, schema
from egomimic_jax.eval import policies
from egomimic_jax.train import checkpoint, loop, methods


def test_norm_arrays_from_dataset_and_synthetic_statistics():
  acc = normalization.StatsAccumulator()
  rng = np.random.default_rng(0)
  acc.add("proprio", rng.normal(1.0, 2.0, (50, 20)))
  acc.add("joint_actions", rng.normal(-1.0, 0.5, (50, 8, 14)))
  stats = acc.finalize("robot")
  n = policies.norm_arrays(stats.to_json())
  np.testing.assert_allclose(n["proprio_mean"], stats.fields["proprio"].mean)
  np.testing.assert_allclose(n["joint_std"], stats.fields["joint_actions"].std)
  # The no-action-normalization ablation predicts raw joints: unnormalize is the identity.
  raw = policies.norm_arrays(stats.with_mode("no_action_norm").to_json())
  np.testing.assert_array_equal(raw["joint_mean"], 0.0)
  np.testing.assert_array_equal(raw["joint_std"], 1.0)
  np.testing.assert_allclose(raw["proprio_std"], stats.fields["proprio"].std)
  synth = batch_source.SyntheticSource(schema.ROBOT, 2).norm_stats()
  np.testing.assert_array_equal(policies.norm_arrays(synth)["proprio_std"], 1.0)
  with pytest.raises(ValueError, match=r"run/x: normalization statistics have no field 'proprio'"):
    policies.norm_arrays({"joint_actions": synth["joint_actions"]}, where="run/x")


def _far_from_identity(rng):
  """Robot statistics with means far from 0 and stds far from 1 on either side (0.05-0.2 on even
  dimensions, 5-20 on odd ones), as a dataset's NormStats."""
  def gaussian(d):
    mean = rng.uniform(2.0, 6.0, d) * rng.choice([-1.0, 1.0], d)
    std = np.where(np.arange(d) % 2 == 0, rng.uniform(0.05, 0.2, d), rng.uniform(5.0, 20.0, d))
    return normalization.Gaussian(mean.astype(np.float32), std.astype(np.float32),
                                  np.full(d, 100, np.int64))
  return normalization.NormStats("robot", {"proprio": gaussian(schema.ROBOT_PROPRIO),
                                           "joint_actions": gaussian(schema.JOINT_DIM)})


class _EchoPolicy:
  """Stands in for ACTPolicy inside `predict`: records each batch it is applied to and returns,
  as its raw (normalized) joint chunk, variables['params']['raw'] plus the first 14 proprio
  dimensions it was given, so its output depends on the normalized input also under jit."""
  calls = []

  def __init__(self, config):
    self.config = config

  def apply(self, variables, batch, embodiment, train=True, plan=None):
    self.calls.append(dict(batch=batch, embodiment=embodiment, train=train, plan=plan))
    raw = variables["params"]["raw"]
    return {"joints": raw + batch["proprio"][:, None, :schema.JOINT_DIM]}


def _f64(g):
  return np.asarray(g.mean, np.float64), np.asarray(g.std, np.float64)


def test_predict_normalizes_proprio_and_unnormalizes_joints_with_the_checkpoint_statistics(
    monkeypatch):
  """The policy's model sees normalize(proprio) and the rollout gets unnormalize(model output),
  with the statistics a checkpoint carries (not the identity of the synthetic sources); the
  expectations are numpy float64 from the same mean and std arrays."""
  monkeypatch.setattr(policies.act_lib, "ACTPolicy", _EchoPolicy)
  monkeypatch.setattr(_EchoPolicy, "calls", [])
  rng = np.random.default_rng(7)
  E, chunk = 3, 8
  spec = policies.PolicySpec(kind="act", head_hw=(8, 10), chunk=chunk)

  def policy(stats):
    pm, ps = _f64(stats.fields["proprio"])
    proprio = (pm + 1.5 * ps * rng.normal(size=(E, schema.ROBOT_PROPRIO))).astype(np.float32)
    raw = rng.normal(size=(E, chunk, schema.JOINT_DIM)).astype(np.float32)
    obs = {"images": {"head": np.zeros((E, 8, 10, 3), np.uint8)}, "proprio": proprio,
           "t": np.zeros(E, np.int32), "episode": np.arange(E, dtype=np.int32)}
    # As from_checkpoint reads meta['norm_stats']['robot'].
    params = {"variables": {"params": {"raw": raw}}, "norm": policies.norm_arrays(stats.to_json())}
    seen = (proprio.astype(np.float64) - pm) / ps
    jm, js = _f64(stats.fields["joint_actions"])
    expected = (raw.astype(np.float64) + seen[:, None, :schema.JOINT_DIM]) * js + jm
    return obs, params, seen, expected

  stats = _far_from_identity(rng)
  obs, params, seen, expected = policy(stats)
  out = np.asarray(policies.predict(spec, params, obs))
  (call,) = _EchoPolicy.calls
  assert call["embodiment"] == schema.ROBOT and call["train"] is False and call["plan"] is None
  got = np.asarray(call["batch"]["proprio"])
  np.testing.assert_allclose(got, seen, rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(
      got, normalization.normalize({"proprio": obs["proprio"]}, stats)["proprio"], rtol=1e-6,
      atol=1e-6)
  assert out.shape == (E, chunk, schema.JOINT_DIM)
  np.testing.assert_allclose(out, expected, rtol=1e-5, atol=1e-4)
  model_out = params["variables"]["params"]["raw"] + got[:, None, :schema.JOINT_DIM]
  np.testing.assert_allclose(
      out, normalization.unnormalize({"joint_actions": model_out}, stats)["joint_actions"],
      rtol=1e-6, atol=1e-5)
  # Stacked under jit, as the rollout runs them: each policy with its own statistics.
  other = policy(_far_from_identity(rng))
  obs_p = jax.tree.map(lambda *x: np.stack(x), obs, other[0])
  params_p = policies.stack([params, other[1]])
  run = jax.jit(policies.predict_stacked, static_argnums=(0, 3))
  for batching in policies.POLICY_BATCHING:
    out_p = np.asarray(run(spec, params_p, obs_p, batching))
    for j, want in enumerate((expected, other[3])):
      np.testing.assert_allclose(out_p[j], want, rtol=1e-5, atol=1e-4, err_msg=batching)


@pytest.fixture(scope="module")
def mimicplay_run(tmp_path_factory):
  """A MimicPlay run folder with an initialized (untrained) low-level checkpoint."""
  root = tmp_path_factory.mktemp("mimicplay")
  cfg = methods.resolve(train_setup.config("mimicplay", steps=2))
  d = cfg.data
  specs = {e: schema.batch_spec(e, 1, tuple(d.head_hw), tuple(d.wrist_hw), d.chunk)
           for e in (schema.ROBOT, schema.HAND)}
  planner_stage, low_stage = methods.stages(cfg)
  key = jax.random.key(0)
  planner = jax.jit(methods.make_init_fn(methods.program(cfg, planner_stage), specs))(key)
  low = jax.jit(methods.make_init_fn(methods.program(cfg, low_stage), specs))(
      key, planner.variables())
  meta = {"config": loop._json_safe(cfg.to_dict()), "stage": "lowlevel", "step": 2,
          "norm_stats": {"robot": batch_source.SyntheticSource(schema.ROBOT, 2).norm_stats()},
          "data_fingerprints": {}}
  ckpt = checkpoint.Checkpointer(root / "checkpoints" / "lowlevel", async_save=False)
  ckpt.save(2, low, meta)
  ckpt.close()
  (root / "checkpoints" / "planner").mkdir()
  return root


def test_mimicplay_policy_predicts_through_its_planner(mimicplay_run):
  p = policies.from_checkpoint(mimicplay_run)
  assert p.spec.kind == "mimicplay" and p.spec.planner is not None and p.spec.act.plan_token
  assert "planner" in p.params["variables"]
  E = 2
  k = jax.random.split(jax.random.key(1), 3)
  obs = {"images": {"head": jax.random.randint(k[0], (E, 48, 64, 3), 0, 255).astype(jnp.uint8),
                    "left_wrist": jnp.zeros((E, 32, 40, 3), jnp.uint8),
                    "right_wrist": jnp.zeros((E, 32, 40, 3), jnp.uint8)},
         "proprio": jax.random.normal(k[1], (E, 20)), "t": jnp.zeros(E, jnp.int32),
         "episode": jnp.arange(E)}
  out = jax.jit(lambda prm, o: policies.predict(p.spec, prm, o))(p.params, obs)
  assert out.shape == (E, 8, 14) and np.all(np.isfinite(np.asarray(out)))


def test_stage_dir_errors_name_the_folder(tmp_path):
  (tmp_path / "run" / "checkpoints" / "planner").mkdir(parents=True)
  with pytest.raises(FileNotFoundError, match=r"run/checkpoints: no 'policy' or 'lowlevel' stage"):
    policies.stage_dir(tmp_path / "run")
  with pytest.raises(FileNotFoundError, match="expected a run folder"):
    policies.stage_dir(tmp_path)


def test_stacked_policies_predict_alike_one_after_another_and_at_once():
  """predict_stacked's two batchings give each policy's own prediction (the rollout's default,
  one policy after another, keeps the convolutions ungrouped)."""
  cfg = train_setup.config("act")
  pols = [policies.from_config(cfg, jax.random.key(i)) for i in range(2)]
  spec, params = pols[0].spec, policies.stack([p.params for p in pols])
  P, E = 2, 3
  k = jax.random.split(jax.random.key(1), 4)
  H, W = spec.head_hw
  h, w = spec.wrist_hw
  obs = {"images": {"head": jax.random.randint(k[0], (P, E, H, W, 3), 0, 255).astype(jnp.uint8),
                    "left_wrist": jax.random.randint(k[1], (P, E, h, w, 3), 0, 255)
                    .astype(jnp.uint8),
                    "right_wrist": jnp.zeros((P, E, h, w, 3), jnp.uint8)},
         "proprio": jax.random.normal(k[2], (P, E, 20)), "t": jnp.zeros((P, E), jnp.int32),
         "episode": jnp.broadcast_to(jnp.arange(E), (P, E))}
  run = jax.jit(policies.predict_stacked, static_argnums=(0, 3))
  mapped, vmapped = run(spec, params, obs, "map"), run(spec, params, obs, "vmap")
  assert mapped.shape == (P, E, spec.chunk, 14)
  one = jax.jit(policies.predict, static_argnums=0)
  for j, pol in enumerate(pols):
    own = one(spec, pol.params, jax.tree.map(lambda x, j=j: x[j], obs))
    np.testing.assert_allclose(np.asarray(mapped[j]), np.asarray(own), rtol=1e-4, atol=1e-4)
  np.testing.assert_allclose(np.asarray(vmapped), np.asarray(mapped), rtol=1e-4, atol=1e-4)
  assert not np.allclose(np.asarray(mapped[0]), np.asarray(mapped[1]))  # two different policies
  with pytest.raises(ValueError, match="policy batching 'pmap'"):
    policies.predict_stacked(spec, params, obs, "pmap")


def test_methods_of_one_architecture_share_one_inference_spec_and_predict_as_trained():
  """EgoMimic's policy in its inference form (no pose head, hand parts or CVAE encoder) predicts
  what the whole trained model predicts, and ACT, EgoMimic without and with human data group
  into one evaluation program; a variable of another shape is refused by name."""
  cfg = methods.resolve(train_setup.config("egomimic"))
  d = cfg.data
  full_cfg = methods.act_config(cfg)
  assert full_cfg.predict_pose and schema.HAND in full_cfg.embodiments
  batches = {e: jax.tree.map(lambda s: jnp.zeros((1,) + s.shape[1:], s.dtype),
                             schema.batch_spec(e, 1, tuple(d.head_hw), tuple(d.wrist_hw), d.chunk))
             for e in full_cfg.embodiments}
  key = jax.random.key(3)
  full = jax.jit(lambda k: policies.act_lib.init_variables(
      policies.act_lib.ACTPolicy(full_cfg), k, batches))(key)
  pol = policies.from_config(cfg, key)
  assert "pose_head" in full["params"] and "pose_head" not in pol.params["variables"]["params"]
  assert not any(k.startswith("cvae") for k in pol.params["variables"]["params"])
  E = 3
  k = jax.random.split(jax.random.key(4), 3)
  (H, W), (h, w) = d.head_hw, d.wrist_hw
  obs = {"images": {"head": jax.random.randint(k[0], (E, H, W, 3), 0, 255).astype(jnp.uint8),
                    "left_wrist": jax.random.randint(k[1], (E, h, w, 3), 0, 255)
                    .astype(jnp.uint8),
                    "right_wrist": jnp.zeros((E, h, w, 3), jnp.uint8)},
         "proprio": jax.random.normal(k[2], (E, 20)), "t": jnp.zeros(E, jnp.int32),
         "episode": jnp.arange(E)}
  full_spec = policies.PolicySpec(kind="act", act=full_cfg, head_hw=pol.spec.head_hw,
                                  wrist_hw=pol.spec.wrist_hw, visual_mode=pol.spec.visual_mode,
                                  chunk=pol.spec.chunk)
  one = jax.jit(policies.predict, static_argnums=0)
  want = one(full_spec, {"variables": full, "norm": pol.params["norm"]}, obs)
  np.testing.assert_allclose(np.asarray(one(pol.spec, pol.params, obs)), np.asarray(want),
                             rtol=1e-5, atol=1e-5)
  others = [policies.from_config(train_setup.config(m), key) for m in ("act", "egomimic_no_human")]
  (spec, idx), = policies.group([pol] + others)
  assert idx == [0, 1, 2]
  policies.stack([p.params for p in [pol] + others])
  bad = jax.tree.map(np.asarray, full)
  bad["params"]["joint_head"]["kernel"] = np.zeros((3, 14), np.float32)
  with pytest.raises(ValueError, match=r"params/joint_head/kernel has shape \(3, 14\)"):
    policies.inference_form(full_cfg, bad, tuple(d.head_hw), tuple(d.wrist_hw))
