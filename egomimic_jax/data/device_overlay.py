"""The visual overlay drawn in the train step (jnp) instead of in the loader (numpy).

  fields = device_overlay.fields(masks, lines, valid)   # host: what the loader would have drawn
  batch = {**batch, device_overlay.KEY: fields}         # rides along with the batch to the device
  batch = device_overlay.apply(batch)                   # inside the jitted step: drawn, key gone

With DatasetSource(overlay_on="device") a batch leaves the loader with its head images as stored
and, under the key "overlay", the dataset fields batch_overlay.overlay_batch draws from:

  overlay/mask   (B, H, W) uint8 0/1     present iff the visual mode blacks out the arm or hand
  overlay/line   (B, L, 2, 2) float32    present iff the mode draws the red line; (u, v) pixels
  overlay/valid  (B, L) bool             with overlay/line

`apply` draws what is present with masking.overlay, image by image (masked pixels black, then the
red line on top; a line with a non-finite endpoint is not drawn, as on the host), and returns the
batch without the key, so that the model sees schema.py's contract. The pixels are overlay_batch's:
a pixel is red iff its center lies within masking.line_thickness(H, W) / 2 of a valid segment, in
the same float32 expressions (tests/test_device_overlay.py: equal on the CPU backend; a compiler
that contracts a multiply-add may move a pixel exactly at the line's edge).

Why: the drawing is part of what a loader thread does per batch, and the loader, not the step,
bounds co-training on the GPU machine (docs/PERFORMANCE.md, "Robot dataset loader"). Left to the
step, one thread reads 1.21x the samples (884 against 731 a second, batch 64 at 240x320, one core
of a 2-core CPU, three runs each; the masks are still inflated and stacked on the host, only the
drawing moves). On an accelerator the drawing is a few fused elementwise passes over
the head images; on a CPU device it tests every pixel against every line and costs more than the
host's (batch_overlay.py), so "auto" draws on the host there. The masks cross to the device as 1
byte a pixel, a third of the head image's bytes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from egomimic_jax.data import masking

KEY = "overlay"
PLACES = ("host", "device")


def resolve_place(place: str) -> str:
  """"host" or "device" for a config's data.overlay_on ("auto": the device on an accelerator, the
  host on a CPU backend; module docstring)."""
  if place == "auto":
    return "host" if jax.default_backend() == "cpu" else "device"
  if place not in PLACES:
    raise ValueError(f"data.overlay_on={place!r}: expected 'auto', 'host' or 'device'")
  return place


def fields(masks, lines, valid) -> dict:
  """The batch's "overlay" entry from batch_overlay.from_records' arrays (None: not drawn)."""
  out = {}
  if masks is not None:
    out["mask"] = np.asarray(masks, np.uint8)
  if lines is not None:
    out["line"] = np.asarray(lines, np.float32)
    out["valid"] = np.asarray(valid, bool)
  return out


def spec(batch: int, head_hw, lines: int, draw_mask: bool, draw_line: bool) -> dict:
  """ShapeDtypeStructs of the "overlay" entry (`lines` per image, e.g. 2: one per arm or hand)."""
  out = {}
  if draw_mask:
    out["mask"] = jax.ShapeDtypeStruct((batch, *head_hw), jnp.uint8)
  if draw_line:
    out["line"] = jax.ShapeDtypeStruct((batch, lines, 2, 2), jnp.float32)
    out["valid"] = jax.ShapeDtypeStruct((batch, lines), jnp.bool_)
  return out


def apply(batch):
  """The batch with the "overlay" entry drawn into images/head and removed; a batch without one
  (or None) is returned as it is. jnp, for use inside jit; shapes as in the module docstring."""
  if batch is None or KEY not in batch:
    return batch
  batch = dict(batch)
  ov = batch.pop(KEY)
  head = batch["images"]["head"]
  H, W = head.shape[1:3]
  draw_mask, draw_line = "mask" in ov, "line" in ov
  B = head.shape[0]
  mask = ov["mask"] > 0 if draw_mask else jnp.zeros((B, 1), bool)
  if draw_line:
    finite = jnp.isfinite(ov["line"])
    line = jnp.where(finite, ov["line"], 0.0)
    valid = ov["valid"] & jnp.all(finite, (2, 3))
  else:
    line, valid = jnp.zeros((B, 1, 2, 2), jnp.float32), jnp.zeros((B, 1), bool)
  th = masking.line_thickness(H, W)
  draw = jax.vmap(lambda i, m, l, v: masking.overlay(i, m, l, th, v, draw_mask=draw_mask,
                                                     draw_line=draw_line))
  batch["images"] = {**batch["images"], "head": draw(head, mask, line, valid)}
  return batch
