"""Host overlay of a batch (numpy) against masking.overlay (jnp): the same pixels, edge cases."""

import jax
import numpy as np
import pytest

import overlay_cases
from egomimic_jax.data import batch_overlay, masking

H, W, B = 24, 32, 6


@pytest.fixture(scope="module")
def batch():
  return overlay_cases.edge_cases(H, W, B)


@pytest.mark.parametrize("mode", sorted(masking.VISUAL_MODES))
def test_host_overlay_is_masking_overlay(batch, mode):
  images, masks, lines, valid = batch
  draw_mask, draw_line = masking.VISUAL_MODES[mode]
  th = masking.line_thickness(H, W)
  want = jax.vmap(lambda i, m, l, v: masking.overlay(i, m, l, th, v, draw_mask=draw_mask,
                                                     draw_line=draw_line))
  ok = valid & np.all(np.isfinite(lines), (2, 3))
  want = np.asarray(jax.jit(want)(images, masks > 0, np.nan_to_num(lines), ok))
  got = batch_overlay.overlay_batch(images, masks, lines, valid, mode)
  np.testing.assert_array_equal(got, want)
  assert got is images if mode == "no_line_no_mask" else not np.shares_memory(got, images)


@pytest.mark.parametrize("hw", [(240, 320), (480, 640)])
def test_line_pixels_at_training_sizes(hw):
  """Thicker lines (3 and 6 px) keep exactly masking.line_mask's pixels."""
  h, w = hw
  rng = np.random.default_rng(1)
  lines = (rng.random((2, 2, 2, 2)) * [w, h]).astype(np.float32)
  valid = np.ones((2, 2), bool)
  th = masking.line_thickness(h, w)
  n, v, u = batch_overlay.line_pixels(lines, valid, h, w, th)
  got = np.zeros((2, h, w), bool)
  got[n, v, u] = True
  want = jax.jit(jax.vmap(lambda l: masking.line_mask(h, w, l, th)))(lines)
  np.testing.assert_array_equal(got, np.asarray(want))


def test_visual_mode_names_and_fields():
  assert batch_overlay.visual_mode(True, True) == "mask_line"
  assert batch_overlay.visual_mode(True, False) == "no_line"
  assert batch_overlay.visual_mode(False, False) == "no_line_no_mask"
  assert batch_overlay.visual_mode(False, True) == "line_only"
  assert batch_overlay.fields_needed("no_line_no_mask") == ()
  assert batch_overlay.fields_needed("no_line") == (batch_overlay.MASK_FIELD,)
  with pytest.raises(ValueError, match="expected one of"):
    batch_overlay.fields_needed("red")
