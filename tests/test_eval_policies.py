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
