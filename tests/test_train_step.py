"""The jitted train step: one trace per specialization, device metrics, robot-only never reads hand
data, frozen collections untouched, augmentation and optimizer pieces."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import train_setup
from egomimic_jax.data import batch_source
from egomimic_jax.data.schema import HAND, ROBOT
from egomimic_jax.train import augment, checkpoint, loop, methods, optimizer, sharding
from egomimic_jax.train import step as step_lib
from egomimic_jax.train.state import TrainState


def _program(method):
  c = methods.resolve(train_setup.config(method))
  return c, methods.program(c, methods.stages(c)[0])


def _sources(c):
  d = c.data
  return {e: batch_source.SyntheticSource(e, b, d.head_hw, d.wrist_hw, d.chunk, c.seed)
          for e, b in ((ROBOT, d.robot_batch), (HAND, d.hand_batch))}


def test_cotrain_step_traces_once_and_keeps_metrics_on_device():
  c, prog = _program("egomimic")
  mesh = sharding.make_mesh()
  sources = _sources(c)
  init_fn = methods.make_init_fn(prog, {e: s.spec() for e, s in sources.items()})
  state, _ = sharding.init_replicated(init_fn, mesh, jax.random.key(0))
  params0 = jax.tree.map(np.asarray, state.params)
  tx = optimizer.make(prog.opt, prog.total_steps)
  fn = chex.assert_max_traces(step_lib.make_step_fn(methods.make_loss_fn(prog), tx, prog.jitter),
                              n=1)
  step = step_lib.jit_step(fn, sharding.replicated(mesh))
  rng = jax.random.key(1)
  for s in range(3):
    state, metrics = step(state, sharding.put_batch(sources[ROBOT].get(s), mesh),
                          sharding.put_batch(sources[HAND].get(s), mesh), rng)
  assert int(state.step) == 3
  assert all(isinstance(v, jax.Array) for v in metrics.values())
  assert {"loss", "robot/loss", "hand/loss", "grad_norm"} <= set(metrics)
  assert np.isfinite(float(metrics["loss"]))
  moved = jax.tree.map(lambda a, b: not np.allclose(a, b), params0, jax.device_get(state.params))
  assert any(jax.tree.leaves(moved))


class _PoisonedSource:
  """A hand source that fails the test if the trainer so much as asks it for a batch."""
  embodiment = HAND

  def __init__(self, real):
    self.real = real

  def spec(self):
    return self.real.spec()

  def get(self, step):
    raise AssertionError(f"robot-only method read hand batch {step}")

  def norm_stats(self):
    raise AssertionError("robot-only method read hand statistics")

  def fingerprint(self):
    raise AssertionError("robot-only method read the hand fingerprint")


# Every method that trains without hand data; read from the registry so a new one is covered.
ROBOT_ONLY = [name for name, m in methods.METHODS.items() if not m.hand]


def test_robot_only_methods_are_read_from_the_registry():
  assert {"egomimic_no_human", "act", "no_hand_data"} <= set(ROBOT_ONLY)
  assert not {"egomimic", "mimicplay"} & set(ROBOT_ONLY)


# no_hand_data resolves to egomimic_no_human's program and reuses its compiled step (the cache of
# methods.compiled_step); act compiles one more.
@pytest.mark.parametrize("method", ROBOT_ONLY)
def test_robot_only_methods_never_touch_hand_data(method, tmp_path):
  c = train_setup.config(method)
  sources = _sources(methods.resolve(c))
  sources[HAND] = _PoisonedSource(sources[HAND])
  out = loop.train(c, tmp_path, sources=sources)
  final = out["stages"][0]["final"]
  assert np.isfinite(final["loss"]) and not any(k.startswith("hand/") for k in final)
  for name in ("config.json", "metrics.jsonl", "summary.md"):
    assert (tmp_path / name).exists()


@pytest.mark.parametrize("method", ROBOT_ONLY)
def test_robot_only_methods_have_one_robot_stage(method):
  c = methods.resolve(train_setup.config(method))
  (stage,) = methods.stages(c)
  assert not stage.uses_hand
  assert methods.act_config(c).embodiments == (ROBOT,)


def test_mimicplay_has_planner_then_lowlevel_and_data_ablations_only_flip_data_flags():
  c = methods.resolve(train_setup.config("mimicplay"))
  assert [(s.name, s.uses_hand) for s in methods.stages(c)] == [("planner", True),
                                                                ("lowlevel", False)]
  base = methods.resolve(train_setup.config("egomimic"))
  ablations = [("no_line", dict(line=False)), ("no_line_no_mask", dict(line=False, mask=False)),
               ("no_action_norm", dict(action_norm=False))]
  for name, flags in ablations:
    c = methods.resolve(train_setup.config(name))
    assert methods.act_config(c) == methods.act_config(base)
    for f in methods.DATA_FLAGS:
      assert c.data[f] == flags.get(f, True), (name, f)
  # An explicit data flag beats the method's.
  c = train_setup.config("egomimic")
  c.data.line = False
  assert methods.resolve(c).data.line is False


def test_frozen_collection_is_not_optimized():
  params = {"w": jnp.ones(3)}
  constants = {"frozen": {"scale": jnp.full(3, 2.0)}}
  tx = optimizer.make(optimizer.OptimizerConfig(lr=0.1), 10)
  state = TrainState.create(params, tx, constants)

  def loss_fn(p, k, rb, hb, key):
    del hb, key
    return jnp.sum(p["w"] * k["frozen"]["scale"] * rb["x"]), {"loss": jnp.float32(0)}

  fn = step_lib.make_step_fn(loss_fn, tx, augment.JitterConfig(0, 0, 0, 0))
  new, _ = jax.jit(fn)(state, {"x": jnp.ones(3), "images": {}}, None, jax.random.key(0))
  assert "frozen" not in new.params
  np.testing.assert_array_equal(new.constants["frozen"]["scale"], 2.0)
  assert not np.allclose(new.params["w"], 1.0)


def test_schedule_is_constant_by_default_with_optional_warmup():
  c = optimizer.OptimizerConfig()
  s = optimizer.schedule(c, 100)
  assert float(s(0)) == pytest.approx(5e-5) and float(s(99)) == pytest.approx(5e-5)
  w = optimizer.schedule(optimizer.OptimizerConfig(warmup_steps=10, decay_factor=0.1), 110)
  assert float(w(0)) == 0.0 and float(w(10)) == pytest.approx(5e-5)
  assert float(w(110)) == pytest.approx(5e-6)


def test_color_jitter_is_per_example_deterministic_and_uint8():
  images = jnp.tile(jnp.array([200, 100, 50], jnp.uint8), (4, 8, 8, 1))
  cfg = augment.JitterConfig()
  out = jax.jit(augment.color_jitter, static_argnums=2)(jax.random.key(0), images, cfg)
  again = jax.jit(augment.color_jitter, static_argnums=2)(jax.random.key(0), images, cfg)
  assert out.dtype == jnp.uint8 and out.shape == images.shape
  np.testing.assert_array_equal(out, again)
  per_example = np.asarray(out).reshape(4, -1, 3)[:, 0]
  assert len({tuple(p) for p in per_example}) == 4  # each example its own factors
  off = augment.augment_batch(jax.random.key(0), {"images": {"head": images}},
                              augment.JitterConfig(0, 0, 0, 0))
  np.testing.assert_array_equal(off["images"]["head"], images)
  # Hue rotation alone keeps luma: a gray image stays gray.
  gray = jnp.full((2, 4, 4, 3), 128, jnp.uint8)
  g = augment.color_jitter(jax.random.key(3), gray, augment.JitterConfig(0, 0, 0, 0.05))
  np.testing.assert_allclose(np.asarray(g, np.int32), 128, atol=1)


def test_color_jitter_elementwise_mixing_equals_matrix_products():
  rng = np.random.default_rng(0)
  x = jnp.asarray(rng.uniform(size=(3, 5, 6, 3)), jnp.float32)
  m = jnp.asarray(rng.normal(size=(3, 3, 3)), jnp.float32)
  np.testing.assert_allclose(augment._mix(x, m), np.einsum("bhwc,bdc->bhwd", x, m), atol=1e-6)
  np.testing.assert_allclose(augment._gray(x), np.asarray(x) @ augment._GRAY, atol=1e-6)


def test_mimicplay_trains_planner_then_lowlevel_end_to_end(tmp_path):
  c = train_setup.config("mimicplay", steps=4)
  out = loop.train(c, tmp_path)
  assert [r["stage"] for r in out["stages"]] == ["planner", "lowlevel"]
  assert all(np.isfinite(r["final"]["loss"]) for r in out["stages"])
  planner_params = out["stages"][0]["state"].params
  lowlevel = out["stages"][1]["state"]
  # The low-level checkpoint carries the trained planner, untouched by stage 2.
  jax.tree.map(np.testing.assert_array_equal, jax.device_get(planner_params),
               jax.device_get(lowlevel.constants["planner"]["params"]))
  module, variables, meta = checkpoint.load_policy(tmp_path / "checkpoints" / "lowlevel")
  assert meta["stage"] == "lowlevel" and module.config.plan_token and "planner" in variables
  # What the evaluation compiles ahead of training is this checkpoint's program: same spec,
  # same parameter shapes and dtypes (eval/policies.untrained).
  from egomimic_jax.eval import policies

  loaded, ahead = policies.from_checkpoint(tmp_path), policies.untrained(c)
  assert ahead.spec == loaded.spec and ahead.spec.kind == "mimicplay"
  shapes = lambda p: jax.tree.map(lambda x: (np.shape(x), np.asarray(x).dtype), p.params)
  assert shapes(ahead) == shapes(loaded)
