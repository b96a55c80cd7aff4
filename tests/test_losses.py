"""Losses: masked L1 and KL, the co-training loss and its gradients, overfitting, MimicPlay stages."""

import functools

import flax
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from egomimic_jax.data import schema
from egomimic_jax.data.schema import HAND, ROBOT
from egomimic_jax.models import act, mimicplay
from egomimic_jax.train import losses

# Compile time, not run time, dominates these tests; XLA's backend optimizations buy nothing here.
jit = functools.partial(jax.jit, compiler_options={"xla_backend_optimization_level": 0,
                                                   "xla_llvm_disable_expensive_passes": True})
IMG, CHUNK, B = (32, 32), 8, 2
_synthetic_batch = jit(schema.synthetic_batch, static_argnums=(1, 2, 3, 4, 5))


def _batch(embodiment, seed=0, chunk=CHUNK):
  return _synthetic_batch(jax.random.key(seed + embodiment), embodiment, B, IMG, IMG, chunk)


def test_masked_l1_averages_valid_elements_only():
  pred = jnp.array([[1.0, 2.0], [3.0, jnp.nan]])
  target = jnp.zeros((2, 2))
  mask = jnp.array([[True, True], [True, False]])
  assert losses.masked_l1(pred, target, mask) == pytest.approx(2.0)
  assert losses.masked_l1(pred, target, jnp.zeros((2, 2), bool)) == 0.0
  # A per-row mask broadcasts over the trailing axis.
  assert losses.masked_l1(pred[:1], target[:1], jnp.array([[True]])) == pytest.approx(1.5)


def test_kl_matches_closed_form():
  mu = jnp.array([[0.0, 1.0], [2.0, 0.0]])
  logvar = jnp.array([[0.0, 0.0], [jnp.log(2.0), 0.0]])
  # KL(N(m, s^2) || N(0, 1)) = (s^2 + m^2 - 1 - log s^2) / 2 per dim.
  per_example = [0.5, (2 + 4 - 1 - np.log(2)) / 2]
  assert losses.kl_to_standard_normal(mu, logvar) == pytest.approx(np.mean(per_example), rel=1e-6)
  assert losses.kl_to_standard_normal(jnp.zeros((3, 4)), jnp.zeros((3, 4))) == 0.0


@pytest.fixture(scope="module")
def setup():
  # Dropout 0: a fixed batch can be memorized, and its random masks would double compile time.
  policy = act.ACTPolicy(act.tiny_config(chunk=CHUNK, dropout=0.0))
  batches = {ROBOT: _batch(ROBOT), HAND: _batch(HAND)}
  variables = jit(functools.partial(act.init_variables, policy))(jax.random.key(0), batches)
  return policy, variables["params"], batches


def _robot_only_leaves(params):
  """Paths of parameters that exist for the robot alone (joint head and robot projections)."""
  flat = flax.traverse_util.flatten_dict(params)
  return [p for p in flat if p[0] == "joint_head" or p[0].endswith("_robot")]


def test_hand_batch_gives_no_gradient_to_robot_parts(setup):
  policy, params, batches = setup
  cfg = losses.LossConfig()

  def hand_loss(p, key):
    out = policy.apply({"params": p}, batches[HAND], HAND, train=True, rngs=act.rngs(key))
    return losses.embodiment_loss(out, batches[HAND], HAND, cfg.kl_weight)[0]

  grads = flax.traverse_util.flatten_dict(jit(jax.grad(hand_loss))(params, jax.random.key(1)))
  robot_only = _robot_only_leaves(params)
  assert {p[0] for p in robot_only} == {"joint_head", "proprio_proj_robot", "cvae_proprio_proj_robot",
                                         "cvae_action_proj_robot"}
  for path in robot_only:
    assert not np.any(grads[path]), path
  for shared in (("pose_head", "kernel"), ("proprio_proj_hand", "kernel"),
                 ("cvae_action_proj_hand", "kernel"), ("backbone", "conv1", "kernel")):
    assert np.abs(grads[shared]).sum() > 0, shared


@pytest.fixture(scope="module")
def train_step(setup):
  """One jitted Adam step on the co-training loss."""
  policy, _, _ = setup
  opt = optax.adam(1e-3)
  cfg = losses.LossConfig(kl_weight=1.0)

  def step(params, opt_state, robot, hand, key):
    (loss, metrics), grads = jax.value_and_grad(losses.cotrain_loss, has_aux=True)(
        params, policy, robot, hand, key, cfg)
    updates, opt_state = opt.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state, metrics

  return jit(step, donate_argnums=(0, 1)), opt


def _fit(setup, train_step, steps):
  _, params, batches = setup
  step, opt = train_step
  params = jax.tree.map(jnp.copy, params)
  opt_state = opt.init(params)
  history = []
  for i in range(steps):
    params, opt_state, metrics = step(params, opt_state, batches[ROBOT], batches[HAND],
                                      jax.random.fold_in(jax.random.key(0), i))
    history.append(metrics)
  return jax.device_get(history)


L1_KEYS = ("robot/l1_pose", "robot/l1_joints", "hand/l1_pose")


def _l1(metrics):
  # The first total is mostly the KL of a random posterior, which falls fast; the L1 terms show fitting.
  return sum(metrics[k] for k in L1_KEYS)


def test_cotrain_loss_decreases(setup, train_step):
  history = _fit(setup, train_step, 60)
  first, last = history[0], history[-1]
  assert set(first) >= {"loss", "robot/kl", "hand/kl", *L1_KEYS}
  assert "hand/l1_joints" not in first
  assert np.isfinite([h["loss"] for h in history]).all()
  assert last["loss"] < 0.5 * first["loss"], (first["loss"], last["loss"])
  assert _l1(last) < 0.6 * _l1(first), (_l1(first), _l1(last))


@pytest.mark.slow
def test_tiny_batch_overfits(setup, train_step):
  history = _fit(setup, train_step, 400)
  first, last = history[0], history[-1]
  assert last["loss"] < 0.1 * first["loss"], (first["loss"], last["loss"])
  for k in L1_KEYS:
    assert last[k] < 0.1 * first[k], (k, first[k], last[k])


def test_validation_loss_draws_no_randomness(setup):
  policy, params, batches = setup
  # Without rngs, flax raises on any dropout or z sample; tracing is enough to prove there is none.
  loss, metrics = jax.eval_shape(
      lambda p, r, h: losses.cotrain_loss(p, policy, r, h, jax.random.key(0), train=False), params,
      batches[ROBOT], batches[HAND])
  assert loss.shape == () and "hand/kl" in metrics
  with pytest.raises(flax.errors.InvalidRngError):
    jax.eval_shape(lambda p, h: policy.apply({"params": p}, h, HAND, train=True), params,
                   batches[HAND])


def test_act_baseline_loss_is_robot_joints_and_kl():
  policy = act.ACTPolicy(act.act_baseline_config(act.tiny_config(chunk=CHUNK)))
  robot = {k: v for k, v in _batch(ROBOT).items() if k not in ("pose_actions", "pose_mask")}
  # Shapes only: what is computed (and which batch keys are read) shows without compiling.
  variables = jax.eval_shape(functools.partial(act.init_variables, policy), jax.random.key(0),
                             {ROBOT: robot})
  loss, metrics = jax.eval_shape(
      lambda p, k: losses.cotrain_loss(p, policy, robot, None, k), variables["params"],
      jax.random.key(1))
  assert loss.shape == () and set(metrics) == {"loss", "robot/l1_joints", "robot/kl", "robot/loss"}


def test_mimicplay_planner_nll_decreases_and_lowlevel_trains_alone():
  planner = mimicplay.Planner(mimicplay.tiny_planner_config())
  batches = {e: _batch(e, seed=3, chunk=100) for e in (ROBOT, HAND)}
  planner_vars = jit(planner.init)(jax.random.key(0), batches[ROBOT])
  opt = optax.adam(3e-3)

  @jit
  def step(params, opt_state):
    (loss, metrics), grads = jax.value_and_grad(losses.planner_loss, has_aux=True)(
        params, planner, batches)
    updates, opt_state = opt.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state, metrics

  params, opt_state = planner_vars["params"], opt.init(planner_vars["params"])
  history = []
  for _ in range(30):
    params, opt_state, metrics = step(params, opt_state)
    history.append(jax.device_get(metrics))
  nll = [h["loss"] for h in history]
  assert np.isfinite(nll).all() and {"robot/nll", "hand/nll"} <= set(history[0])
  assert nll[-1] < nll[0] - 0.5 * abs(nll[0]), (nll[0], nll[-1])

  # Stage 2: the low-level policy trains on robot data with the stage-1 planner held fixed.
  policy = act.ACTPolicy(mimicplay.lowlevel_config(act.tiny_config(chunk=100)))
  robot = batches[ROBOT]
  frozen = {"params": params}
  plan = jax.eval_shape(functools.partial(mimicplay.plan_latent, planner), frozen, robot)
  lowlevel = jax.eval_shape(lambda k, b, p: act.init_variables(policy, k, b, p), jax.random.key(0),
                            {ROBOT: robot}, plan)
  (loss, metrics), grads = jax.eval_shape(
      jax.value_and_grad(lambda p, k: losses.mimicplay_policy_loss(p, policy, planner, frozen, robot,
                                                                   k), has_aux=True),
      lowlevel["params"], jax.random.key(1))
  assert loss.shape == () and "robot/l1_joints" in metrics
  assert jax.tree.structure(grads) == jax.tree.structure(lowlevel["params"])
  assert "plan_proj" in lowlevel["params"]
