"""Models: ResNet18 + torchvision import, transformer pieces, the ACT/CVAE policy, MimicPlay.

Shapes are checked with `jax.eval_shape` (tracing only, so even the paper config is cheap); the few
numeric checks compile once each, with XLA's cheap-compile options (2 shared CPU cores).
"""

import functools
import math
import sys

import flax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egomimic_jax.data import schema
from egomimic_jax.data.schema import HAND, ROBOT
from egomimic_jax.models import act, mimicplay, resnet, torch_import, transformer

# Compile time, not run time, dominates these tests; XLA's backend optimizations buy nothing here.
jit = functools.partial(jax.jit, compiler_options={"xla_backend_optimization_level": 0,
                                                   "xla_llvm_disable_expensive_passes": True})
IMG = (32, 32)


_synthetic_batch = jit(schema.synthetic_batch, static_argnums=(1, 2, 3, 4, 5))


def _batch(embodiment, b=2, chunk=8, hw=IMG, seed=0):
  """A real batch (one small compile per shape instead of dozens of eager random ops)."""
  return _synthetic_batch(jax.random.key(seed + embodiment), embodiment, b, hw, hw, chunk)


def _spec(embodiment, b=2, chunk=8, hw=IMG):
  return schema.batch_spec(embodiment, b, hw, hw, chunk)


def _shapes(tree):
  return jax.tree.map(lambda x: x.shape, tree)


def _n_params(tree):
  return sum(math.prod(x.shape) for x in jax.tree.leaves(tree))


# ---------------------------------------------------------------------------------------------------
# ResNet and the torchvision import


def test_resnet18_matches_torchvision_size_and_stride():
  m = resnet.ResNet()
  images = jax.ShapeDtypeStruct((1, 480, 640, 3), jnp.uint8)
  variables = jax.eval_shape(m.init, jax.random.key(0), images)
  # torchvision resnet18 has 11,689,512 parameters, 513,000 of them in fc.
  assert _n_params(variables["params"]) == 11_689_512 - 513_000
  assert jax.eval_shape(m.apply, variables, images).shape == (1, 15, 20, 512)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.bfloat16])
def test_channel_group_norm_equals_flax_group_norm(dtype):
  """Same parameters, outputs and gradients as nn.GroupNorm (float64 reference for float32)."""
  rng = np.random.default_rng(0)
  x = jnp.asarray(rng.normal(1.5, 2.0, (3, 5, 7, 64)), dtype)
  ours, ref = resnet.ChannelGroupNorm(32, dtype=dtype), flax.linen.GroupNorm(32, dtype=dtype)
  v = ours.init(jax.random.key(0), x)
  assert jax.tree.map(jnp.shape, v) == jax.tree.map(jnp.shape, ref.init(jax.random.key(0), x))
  p = {"params": {"scale": jnp.linspace(0.5, 2, 64), "bias": jnp.linspace(-1, 1, 64)}}
  tol = 1e-5 if dtype == jnp.float32 else 3e-2
  y = np.asarray(ours.apply(p, x), np.float64)
  np.testing.assert_allclose(y, np.asarray(ref.apply(p, x), np.float64), atol=tol)
  # float64 reference of the formula: (x - mean) / sqrt(var + eps) * scale + bias per group
  xg = np.asarray(x, np.float64).reshape(3, 5, 7, 32, 2)
  z = (xg - xg.mean((1, 2, 4), keepdims=True)) / np.sqrt(xg.var((1, 2, 4), keepdims=True) + 1e-5)
  want = z.reshape(3, 5, 7, 64) * np.linspace(0.5, 2, 64) + np.linspace(-1, 1, 64)
  np.testing.assert_allclose(y, want, atol=tol)
  loss = lambda m: lambda p, x: jnp.sum(jnp.sin(m.apply(p, x).astype(jnp.float32)))
  g_ours = jax.grad(loss(ours), argnums=(0, 1))(p, x)
  g_ref = jax.grad(loss(ref), argnums=(0, 1))(p, x)
  jax.tree.map(lambda a, b: np.testing.assert_allclose(np.asarray(a, np.float64),
                                                       np.asarray(b, np.float64),
                                                       atol=50 * tol, rtol=tol), g_ours, g_ref)


def test_imagenet_normalize():
  mean_color = np.round(np.array(resnet.IMAGENET_MEAN) * 255).astype(np.uint8)
  x = resnet.imagenet_normalize(jnp.broadcast_to(mean_color, (1, 2, 2, 3)))
  np.testing.assert_allclose(x, 0.0, atol=0.01)
  white = resnet.imagenet_normalize(jnp.full((1, 1, 1, 3), 255, jnp.uint8))
  np.testing.assert_allclose(white[0, 0, 0], (1 - np.array(resnet.IMAGENET_MEAN)) /
                             np.array(resnet.IMAGENET_STD), rtol=1e-6)


def _torchvision_resnet18_state_dict(seed=0):
  """Random tensors under torchvision resnet18's exact names and shapes (OIHW convs)."""
  rng = np.random.default_rng(seed)
  sd = {}

  def conv(name, o, i, k):
    sd[name] = rng.normal(0, math.sqrt(2 / (i * k * k)), (o, i, k, k)).astype(np.float32)

  def bn(name, c):
    sd[f"{name}.weight"] = rng.uniform(0.5, 1.5, c).astype(np.float32)
    sd[f"{name}.bias"] = rng.normal(0, 0.1, c).astype(np.float32)
    sd[f"{name}.running_mean"] = rng.normal(0, 0.2, c).astype(np.float32)
    sd[f"{name}.running_var"] = rng.uniform(0.5, 2.0, c).astype(np.float32)
    sd[f"{name}.num_batches_tracked"] = np.array(1000, np.int64)

  conv("conv1.weight", 64, 3, 7)
  bn("bn1", 64)
  cin = 64
  for i, c in enumerate((64, 128, 256, 512), 1):
    for j in range(2):
      p = f"layer{i}.{j}"
      conv(f"{p}.conv1.weight", c, cin if j == 0 else c, 3)
      bn(f"{p}.bn1", c)
      conv(f"{p}.conv2.weight", c, c, 3)
      bn(f"{p}.bn2", c)
      if i > 1 and j == 0:
        conv(f"{p}.downsample.0.weight", c, cin, 1)
        bn(f"{p}.downsample.1", c)
    cin = c
  sd["fc.weight"] = rng.normal(0, 0.01, (1000, 512)).astype(np.float32)
  sd["fc.bias"] = np.zeros(1000, np.float32)
  return sd


def _torch_semantics_resnet18(sd, images):
  """An independent ResNet18 in torch's layout (NCHW, OIHW, explicit BN statistics)."""
  def conv(x, name, stride, pad):
    return jax.lax.conv_general_dilated(x, sd[name], (stride, stride), [(pad, pad)] * 2,
                                        dimension_numbers=("NCHW", "OIHW", "NCHW"))

  def bn(x, name):
    stat = lambda k: sd[f"{name}.{k}"][None, :, None, None]
    return (x - stat("running_mean")) / jnp.sqrt(stat("running_var") + 1e-5) * stat("weight") + \
        stat("bias")

  x = images.astype(jnp.float32) / 255
  x = ((x - np.array(resnet.IMAGENET_MEAN)) / np.array(resnet.IMAGENET_STD)).transpose(0, 3, 1, 2)
  x = jax.nn.relu(bn(conv(x, "conv1.weight", 2, 3), "bn1"))
  x = jax.lax.reduce_window(x, -jnp.inf, jax.lax.max, (1, 1, 3, 3), (1, 1, 2, 2),
                            [(0, 0), (0, 0), (1, 1), (1, 1)])
  for i in range(1, 5):
    for j in range(2):
      p, stride = f"layer{i}.{j}", 2 if i > 1 and j == 0 else 1
      y = jax.nn.relu(bn(conv(x, f"{p}.conv1.weight", stride, 1), f"{p}.bn1"))
      y = bn(conv(y, f"{p}.conv2.weight", 1, 1), f"{p}.bn2")
      if f"{p}.downsample.0.weight" in sd:
        x = bn(conv(x, f"{p}.downsample.0.weight", stride, 0), f"{p}.downsample.1")
      x = jax.nn.relu(x + y)
  return x.transpose(0, 2, 3, 1)


@pytest.fixture(scope="module")
def torchvision_npz(tmp_path_factory):
  sd = _torchvision_resnet18_state_dict()
  path = str(tmp_path_factory.mktemp("weights") / "resnet18.npz")
  np.savez(path, **sd)
  return sd, path


def _frozen_template(hw=(64, 64)):
  m = resnet.ResNet(norm="frozen_bn")
  return m, jax.eval_shape(m.init, jax.random.key(0), jax.ShapeDtypeStruct((1, *hw, 3), jnp.uint8))


def test_torch_import_matches_torch_semantics(torchvision_npz):
  sd, path = torchvision_npz
  model, template = _frozen_template()
  variables = torch_import.load_resnet18(path, template, at=())
  images = jax.random.randint(jax.random.key(0), (2, 64, 64, 3), 0, 256).astype(jnp.uint8)
  ours = jit(model.apply)(variables, images)
  sd_jax = {k: jnp.asarray(v, jnp.float32) for k, v in sd.items() if not k.endswith("tracked")}
  ref = jit(_torch_semantics_resnet18)(sd_jax, images)
  assert ours.shape == ref.shape == (2, 2, 2, 512)
  np.testing.assert_allclose(ours, ref, atol=1e-4 * float(jnp.abs(ref).max()))
  # The folded affine is the eval-mode batch norm formula, channel by channel.
  x = np.linspace(-2, 2, 64, dtype=np.float32)
  f = variables[resnet.FROZEN]["layer3_0"]["downsample_1"]
  p = "layer3.0.downsample.1"
  bn = (x - sd[f"{p}.running_mean"][:64]) / np.sqrt(sd[f"{p}.running_var"][:64] + 1e-5) * \
      sd[f"{p}.weight"][:64] + sd[f"{p}.bias"][:64]
  np.testing.assert_allclose(x * f["scale"][:64] + f["bias"][:64], bn, rtol=1e-5, atol=1e-6)


def test_torch_import_into_a_policy_backbone(torchvision_npz):
  _, path = torchvision_npz
  cfg = act.tiny_config(chunk=8, backbone_widths=(64, 128, 256, 512), backbone_blocks=(2, 2, 2, 2),
                        backbone_norm="frozen_bn", backbone_groups=32)
  policy = act.ACTPolicy(cfg)
  template = jax.eval_shape(functools.partial(act.init_variables, policy), jax.random.key(0),
                            {ROBOT: _spec(ROBOT), HAND: _spec(HAND)})
  loaded = torch_import.load_resnet18(path, template)
  bare = torch_import.load_resnet18(path, _frozen_template()[1], at=())
  for c in ("params", resnet.FROZEN):
    same = jax.tree.map(np.array_equal, loaded[c]["backbone"], bare[c])
    assert all(jax.tree.leaves(same)), c
  # Everything outside the backbone is left as it was.
  assert isinstance(loaded["params"]["query_embed"], jax.ShapeDtypeStruct)


def test_torch_import_errors_name_the_key(torchvision_npz, tmp_path):
  sd, _ = torchvision_npz
  _, template = _frozen_template()

  def load(d):
    path = str(tmp_path / "w.npz")
    np.savez(path, **d)
    return torch_import.load_resnet18(path, template, at=())

  bad = dict(sd, **{"layer2.0.downsample.0.weight": np.zeros((128, 64, 3, 3), np.float32)})
  with pytest.raises(ValueError, match=r"layer2\.0\.downsample\.0\.weight.*\(128, 64, 3, 3\)"):
    load(bad)
  with pytest.raises(KeyError, match=r"layer4\.1\.bn2\.running_var"):
    load({k: v for k, v in sd.items() if k != "layer4.1.bn2.running_var"})
  with pytest.raises(ValueError, match=r"layer1\.2\.conv1\.weight"):
    load(dict(sd, **{"layer1.2.conv1.weight": sd["layer1.1.conv1.weight"]}))
  gn = resnet.ResNet()
  gn_template = jax.eval_shape(gn.init, jax.random.key(0), jax.ShapeDtypeStruct((1, 32, 32, 3),
                                                                                jnp.uint8))
  with pytest.raises(ValueError, match="frozen_bn"):
    torch_import.resnet_variables(sd, gn_template)


def test_torch_import_of_pth_without_torch_says_what_to_do(monkeypatch, tmp_path):
  """torch is optional (not a dependency): a .pth file then fails naming the file, the missing
  package and the two ways out (an .npz conversion, or installing torch); .npz needs no torch."""
  monkeypatch.setitem(sys.modules, "torch", None)  # `import torch` raises ImportError
  pth = tmp_path / "resnet18.pth"
  pth.write_bytes(b"not read: the import fails first")
  _, template = _frozen_template()
  with pytest.raises(ImportError, match=r"resnet18\.pth: reading a \.pth state dict needs torch; "
                     r"convert it to \.npz .* or install torch") as e:
    torch_import.load_resnet18(str(pth), template, at=())
  assert isinstance(e.value.__cause__, ImportError)
  npz = tmp_path / "resnet18.npz"
  np.savez(npz, w=np.ones(2, np.float32))
  assert torch_import.load_state_dict(str(npz))["w"].tolist() == [1.0, 1.0]


def test_torch_import_reads_pth(torchvision_npz, tmp_path):
  torch = pytest.importorskip("torch")
  sd, path = torchvision_npz
  pth = str(tmp_path / "resnet18.pth")
  torch.save({k: torch.from_numpy(np.asarray(v)) for k, v in sd.items()}, pth)
  _, template = _frozen_template()
  a = torch_import.load_resnet18(pth, template, at=())
  b = torch_import.load_resnet18(path, template, at=())
  assert all(jax.tree.leaves(jax.tree.map(np.array_equal, a, b)))


# ---------------------------------------------------------------------------------------------------
# Transformer pieces


def test_sine_position_2d_is_detrs_formula():
  h, w, dim = 3, 5, 16
  pos = transformer.sine_position_2d(h, w, dim)
  n = dim // 2
  for r in range(h):
    for c in range(w):
      for i in range(dim):
        coord, k = ((r + 1) / (h + 1e-6), i) if i < n else ((c + 1) / (w + 1e-6), i - n)
        angle = coord * 2 * math.pi / 10000 ** (2 * (k // 2) / n)
        expected = math.sin(angle) if k % 2 == 0 else math.cos(angle)
        assert pos[r, c, i] == pytest.approx(expected, abs=1e-5)


def test_sine_position_1d():
  table = transformer.sine_position_1d(4, 6)
  assert table.shape == (4, 6)
  np.testing.assert_allclose(table[0], [0, 1, 0, 1, 0, 1], atol=1e-7)
  assert table[2, 2] == pytest.approx(math.sin(2 / 10000 ** (2 / 6)), abs=1e-6)


# ---------------------------------------------------------------------------------------------------
# ACT / EgoMimic policy


def _eval_shape_policy(cfg, batches, **call):
  policy = act.ACTPolicy(cfg)
  variables = jax.eval_shape(functools.partial(act.init_variables, policy), jax.random.key(0), batches)
  outs = {}
  for e, b in batches.items():
    for train in (True, False):
      outs[e, train] = jax.eval_shape(
          lambda v, b, k, e=e, train=train: policy.apply(v, b, e, train=train, rngs=act.rngs(k),
                                                         **call), variables, b, jax.random.key(1))
  return variables, outs


def test_paper_config_head_shapes_both_embodiments():
  cfg = act.ACTConfig()
  batches = {e: schema.batch_spec(e, 2, (64, 96), (64, 96)) for e in (ROBOT, HAND)}
  variables, outs = _eval_shape_policy(cfg, batches)
  for train in (True, False):
    robot, hand = outs[ROBOT, train], outs[HAND, train]
    assert robot["pose"].shape == hand["pose"].shape == (2, 100, 6)
    assert robot["joints"].shape == (2, 100, 14)
    assert hand["joints"] is None
    latent = (2, 32) if train else None
    assert (robot["mu"] and robot["mu"].shape) == (hand["logvar"] and hand["logvar"].shape) == latent
  p = variables["params"]
  assert p["query_embed"].shape == (100, 512)
  assert len(p["encoder"]) == 4 and len(p["decoder"]) == 8  # 7 layers + the final LayerNorm
  assert p["decoder"]["layer_6"]["ffn"]["linear1"]["kernel"].shape == (512, 3200)
  assert p["pose_head"]["kernel"].shape == (512, 6) and p["joint_head"]["kernel"].shape == (512, 14)
  assert p["proprio_proj_robot"]["kernel"].shape == (20, 512)
  assert p["proprio_proj_hand"]["kernel"].shape == (6, 512)
  assert p["cvae_action_proj_robot"]["kernel"].shape == (20, 512)  # 14 joints + 6 pose
  assert p["cvae_action_proj_hand"]["kernel"].shape == (6, 512)


def test_act_baseline_needs_no_hand_or_pose_inputs():
  cfg = act.act_baseline_config(act.tiny_config(chunk=8))
  robot = {k: v for k, v in _spec(ROBOT).items() if k not in ("pose_actions", "pose_mask")}
  variables, outs = _eval_shape_policy(cfg, {ROBOT: robot})
  assert outs[ROBOT, True]["pose"] is None and outs[ROBOT, True]["joints"].shape == (2, 8, 14)
  params = variables["params"]
  assert "pose_head" not in params and not [k for k in params if k.endswith("_hand")]
  assert params["cvae_action_proj_robot"]["kernel"].shape == (14, 32)
  with pytest.raises(ValueError, match="embodiment"):
    jax.eval_shape(lambda v, b: act.ACTPolicy(cfg).apply(v, b, HAND), variables, _spec(HAND))


def test_no_wrist_cameras_option():
  cfg = act.tiny_config(chunk=8, wrist_cameras=False)
  robot = _spec(ROBOT)
  robot["images"] = {"head": robot["images"]["head"]}
  _, outs = _eval_shape_policy(cfg, {ROBOT: robot})
  assert outs[ROBOT, False]["joints"].shape == (2, 8, 14)


def test_bfloat16_compute_keeps_float32_params_and_outputs():
  variables, outs = _eval_shape_policy(act.tiny_config(chunk=8, dtype="bfloat16"),
                                       {ROBOT: _spec(ROBOT), HAND: _spec(HAND)})
  assert {x.dtype for x in jax.tree.leaves(variables)} == {jnp.dtype(jnp.float32)}
  assert {x.dtype for x in jax.tree.leaves(outs)} == {jnp.dtype(jnp.float32)}


def test_chunk_length_is_checked():
  with pytest.raises(ValueError, match="chunk"):
    _eval_shape_policy(act.tiny_config(chunk=100), {HAND: _spec(HAND, chunk=8)})


def test_missing_input_names_the_key():
  robot = _spec(ROBOT)
  del robot["images"]["left_wrist"]
  with pytest.raises(KeyError, match="images/left_wrist"):
    _eval_shape_policy(act.tiny_config(chunk=8), {ROBOT: robot})


@pytest.fixture(scope="module")
def tiny_policy():
  # Dropout 0 only to halve compile time: inference never uses it.
  policy = act.ACTPolicy(act.tiny_config(chunk=8, dropout=0.0))
  batches = {ROBOT: _batch(ROBOT), HAND: _batch(HAND)}
  variables = jit(functools.partial(act.init_variables, policy))(jax.random.key(0), batches)
  # No rngs at all: inference (z = 0, no dropout) must not draw any randomness.
  forward = jit(lambda v, b: policy.apply(v, b, ROBOT, train=False))
  return policy, variables, batches, forward


def test_inference_is_deterministic(tiny_policy):
  _, variables, batches, forward = tiny_policy
  a = forward(variables, batches[ROBOT])
  b = forward(variables, batches[ROBOT])
  assert a["mu"] is None and a["logvar"] is None
  np.testing.assert_array_equal(a["pose"], b["pose"])
  np.testing.assert_array_equal(a["joints"], b["joints"])
  assert np.isfinite(np.asarray(a["joints"])).all()


def test_last_decoder_layer_feeds_the_heads(tiny_policy):
  _, variables, batches, forward = tiny_policy
  last = f"layer_{act.tiny_config().dec_layers - 1}"
  bumped = flax.core.unfreeze(jax.tree.map(lambda x: x, variables))
  ffn = bumped["params"]["decoder"][last]["ffn"]["linear2"]
  ffn["bias"] = ffn["bias"] + 1.0 + jnp.arange(ffn["bias"].shape[0])
  a = forward(variables, batches[ROBOT])
  b = forward(bumped, batches[ROBOT])
  assert not np.allclose(a["joints"], b["joints"])


def test_joint_head_is_not_in_the_hand_graph(tiny_policy):
  policy, variables, batches, _ = tiny_policy
  _, state = jax.eval_shape(
      lambda v: policy.apply(v, batches[HAND], HAND, capture_intermediates=True,
                             mutable=["intermediates"]), variables)
  called = state["intermediates"]
  assert "pose_head" in called and "proprio_proj_hand" in called
  assert "joint_head" not in called and "proprio_proj_robot" not in called


# ---------------------------------------------------------------------------------------------------
# MimicPlay


def test_planner_shapes_both_embodiments():
  planner = mimicplay.Planner(mimicplay.tiny_planner_config())
  robot, hand = schema.batch_spec(ROBOT, 2, IMG, IMG), schema.batch_spec(HAND, 2, IMG, IMG)
  variables = jax.eval_shape(planner.init, jax.random.key(0), robot)
  for batch in (robot, hand):
    out = jax.eval_shape(planner.apply, variables, batch)
    assert out["means"].shape == out["scales"].shape == (2, 5, 60)
    assert out["logits"].shape == (2, 5) and out["latent"].shape == (2, 32)


def test_mimicplay_lowlevel_shapes():
  planner = mimicplay.Planner(mimicplay.tiny_planner_config())
  policy = act.ACTPolicy(mimicplay.lowlevel_config(act.tiny_config()))
  robot = schema.batch_spec(ROBOT, 2, IMG, IMG)
  pv = jax.eval_shape(planner.init, jax.random.key(0), robot)
  plan = jax.eval_shape(functools.partial(mimicplay.plan_latent, planner), pv, robot)
  variables = jax.eval_shape(lambda k, b, p: act.init_variables(policy, k, b, p),
                             jax.random.key(0), {ROBOT: robot}, plan)
  out = jax.eval_shape(lambda v, b, p: policy.apply(v, b, ROBOT, plan=p), variables, robot, plan)
  assert out["joints"].shape == (2, 100, 14) and out["pose"] is None
  assert variables["params"]["token_pos_embed"].shape == (3, 32)
  with pytest.raises(ValueError, match="plan"):
    jax.eval_shape(lambda v, b: policy.apply(v, b, ROBOT), variables, robot)


def test_plan_targets_pick_segment_ends_and_mask():
  batch = _batch(HAND, chunk=100)
  batch["pose_mask"] = batch["pose_mask"].at[0, 50:, 1].set(False)
  target, valid = jit(mimicplay.plan_targets, static_argnums=1)(batch, 10)
  assert target.shape == valid.shape == (2, 60)
  np.testing.assert_array_equal(target[1].reshape(10, 6), batch["pose_actions"][1, 9::10])
  v = np.asarray(valid[0]).reshape(10, 6)
  assert v[:5].all() and v[5:, :3].all() and not v[5:, 3:].any()
  assert not np.asarray(target[0]).reshape(10, 6)[5:, 3:].any()


def test_gmm_log_prob_single_mode_is_diagonal_gaussian():
  log_prob = jit(mimicplay.gmm_log_prob)
  rng = np.random.default_rng(0)
  mu, sd, x = rng.normal(size=(3, 1, 4)), rng.uniform(0.5, 2, (3, 1, 4)), rng.normal(size=(3, 4))
  out = {"means": mu, "scales": sd, "logits": np.zeros((3, 1))}
  gauss = -0.5 * ((x - mu[:, 0]) / sd[:, 0])**2 - np.log(sd[:, 0]) - 0.5 * np.log(2 * np.pi)
  np.testing.assert_allclose(log_prob(out, x), gauss.sum(-1), rtol=1e-5)
  valid = np.array([[True, True, False, False]] * 3)
  np.testing.assert_allclose(log_prob(out, x, valid), gauss[:, :2].sum(-1), rtol=1e-5)
  # Two identical modes give the same density as one.
  two = {"means": np.repeat(mu, 2, 1), "scales": np.repeat(sd, 2, 1), "logits": np.zeros((3, 2))}
  np.testing.assert_allclose(log_prob(two, x), gauss.sum(-1), rtol=1e-5)
