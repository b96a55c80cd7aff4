"""The overlay drawn in the train step (device_overlay.apply) against the loader's host overlay:
the same pixels in every visual mode, the entry removed, and the step drawing before its loss."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import overlay_cases
from egomimic_jax.data import batch_overlay, device_overlay, masking
from egomimic_jax.train import augment
from egomimic_jax.train import step as step_lib
from egomimic_jax.train.state import TrainState

H, W, B = 24, 32, 6


@pytest.fixture(scope="module")
def drawn_from():
  return overlay_cases.edge_cases(H, W, B, seed=3)


def _batch(images, overlay=None):
  out = {"images": {"head": images, "left_wrist": images[:, :8, :8]},
         "proprio": np.arange(B * 3, dtype=np.float32).reshape(B, 3)}
  if overlay is not None:
    out[device_overlay.KEY] = overlay
  return out


def _fields(drawn_from, mode):
  _, masks, lines, valid = drawn_from
  draw_mask, draw_line = masking.VISUAL_MODES[mode]
  return device_overlay.fields(masks if draw_mask else None, lines if draw_line else None,
                               valid if draw_line else None)


@pytest.mark.parametrize("mode", sorted(masking.VISUAL_MODES))
def test_apply_draws_the_pixels_the_host_overlay_draws(drawn_from, mode):
  images, masks, lines, valid = drawn_from
  fields = _fields(drawn_from, mode)
  draw_mask, draw_line = masking.VISUAL_MODES[mode]
  assert set(fields) == ({"mask"} if draw_mask else set()) | ({"line", "valid"} if draw_line
                                                               else set())
  spec = device_overlay.spec(B, (H, W), 2, draw_mask, draw_line)
  assert jax.tree.map(lambda s: (s.shape, s.dtype), spec) == jax.tree.map(
      lambda a: (a.shape, a.dtype), fields)
  got = jax.jit(device_overlay.apply)(_batch(images, fields))
  assert device_overlay.KEY not in got
  want = batch_overlay.overlay_batch(images, masks, lines, valid, mode)
  np.testing.assert_array_equal(np.asarray(got["images"]["head"]), want)
  np.testing.assert_array_equal(np.asarray(got["images"]["left_wrist"]), images[:, :8, :8])
  np.testing.assert_array_equal(np.asarray(got["proprio"]), _batch(images)["proprio"])


def test_a_batch_without_the_entry_is_left_as_it_is(drawn_from):
  assert device_overlay.apply(None) is None
  batch = _batch(drawn_from[0])
  assert device_overlay.apply(batch) is batch


def test_the_place_resolves_by_backend_and_a_wrong_one_is_named():
  assert device_overlay.resolve_place("auto") == ("host" if jax.default_backend() == "cpu"
                                                  else "device")
  assert device_overlay.resolve_place("device") == "device"
  with pytest.raises(ValueError, match="data.overlay_on='gpu'.*'auto', 'host' or 'device'"):
    device_overlay.resolve_place("gpu")


def test_the_train_step_draws_before_it_augments_and_takes_the_loss(drawn_from):
  """One step on a batch with the fields gives the metrics and update of one on the same batch
  drawn on the host; the loss sees the drawn images (it sums them) and never the entry."""
  images, masks, lines, valid = drawn_from

  def loss_fn(params, constants, robot, hand, key):
    assert device_overlay.KEY not in robot and device_overlay.KEY not in hand
    pixels = robot["images"]["head"].astype(jnp.float32).mean() + hand["images"]["head"].mean()
    loss = params["w"] * pixels
    return loss, {"loss": loss, "pixels": pixels}

  tx = optax.sgd(0.1)
  jitter = augment.JitterConfig(0.2, 0.2, 0.2, 0.05)
  step = jax.jit(step_lib.make_step_fn(loss_fn, tx, jitter))
  state = TrainState.create({"w": jnp.float32(1.0)}, tx)
  rng = jax.random.key(0)
  host = batch_overlay.overlay_batch(images, masks, lines, valid, "mask_line")
  want_state, want = step(state, _batch(host), _batch(host[::-1]), rng)
  flipped = jax.tree.map(lambda a: a[::-1], _fields(drawn_from, "mask_line"))
  got_state, got = step(state, _batch(images, _fields(drawn_from, "mask_line")),
                        _batch(images[::-1], flipped), rng)
  assert float(got["pixels"]) == float(want["pixels"])
  assert float(got_state.params["w"]) == float(want_state.params["w"])
  raw_state, raw = step(state, _batch(images), _batch(images[::-1]), rng)
  assert float(raw["pixels"]) != float(want["pixels"])  # the drawing changed what the loss saw
