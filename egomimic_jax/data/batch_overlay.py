"""The visual overlay of a batch on the host (numpy): masked pixels black, then the red line on top.

  images = overlay_batch(images, masks, lines, valid, "mask_line")

Inputs are the dataset fields both embodiments store per step (episode_dataset.overlay_features;
robot: data_pipelines/robot_masks.py, hand: data_pipelines/hand_frames.py):

  masks/head  (B, H, W) uint8 0/1       what to black out
  line/head   (B, L, 2, 2) float32      L lines (per arm or hand) of two endpoints (u, v) px
  line/valid  (B, L) bool               lines to draw

The pixels are `masking.overlay`'s (jnp): a pixel is red iff its center lies within
`masking.line_thickness(H, W) / 2` of a valid segment, the same float32 arithmetic. Only pixels near
each segment are tested: per line, along its major image axis, the few pixels across it that can be
that close (within 2 r + 1/2 of the line's center at that position, r = thickness / 2: the slope
along the major axis is at most 1).

Why the host and not the device: the DatasetSource calls this in its prefetch worker, beside the
zlib inflate of the same records, so it overlaps the train step and moves no masks to the device.
Measured with bench/bench_loader.py (batch 64, 240 x 320, two lines per image, 2-core CPU,
2026-12-14): host numpy 19 ms per batch; the jitted `masking.overlay`, vmapped, on the CPU device
220 ms with masks, lines and images already placed (it tests every pixel against every line). So
the host it is on a CPU backend. With an accelerator the numpy cost is the same and stays off the
train step's path only as long as the prefetch threads keep up; where they do not (the GPU
machine's host), the loader can leave the drawing to the train step instead
(DatasetSource(overlay_on="device"), device_overlay.py: the same pixels).
"""

from __future__ import annotations

import numpy as np

from egomimic_jax.data import masking

MASK_FIELD = ("masks", "head")
LINE_FIELD = ("line", "head")
LINE_VALID_FIELD = ("line", "valid")


def visual_mode(mask: bool, line: bool) -> str:
  """The masking.VISUAL_MODES name of the data flags (config.data.mask, config.data.line)."""
  return {v: k for k, v in masking.VISUAL_MODES.items()}[(bool(mask), bool(line))]


def fields_needed(mode: str) -> tuple[tuple[str, str], ...]:
  """The dataset fields (feature paths) that `mode` reads."""
  if mode not in masking.VISUAL_MODES:
    raise ValueError(f"visual mode {mode!r}: expected one of {sorted(masking.VISUAL_MODES)}")
  draw_mask, draw_line = masking.VISUAL_MODES[mode]
  return (MASK_FIELD,) * draw_mask + (LINE_FIELD, LINE_VALID_FIELD) * draw_line


def line_pixels(lines, valid, height: int, width: int, thickness: float):
  """Pixels of the lines: (n, v, u) int arrays, n the batch row (duplicates possible).

  lines: (B, L, 2, 2) px (u, v); valid: (B, L) bool; pixels as `masking.line_mask`.
  """
  pts = np.asarray(lines, np.float32)
  B, L = pts.shape[:2]
  pts = pts.reshape(B * L, 2, 2)
  row = np.repeat(np.arange(B), L)
  ok = np.asarray(valid, bool).reshape(B * L) & np.all(np.isfinite(pts), (1, 2))
  pts, row = pts[ok], row[ok]
  r = np.float32(thickness) / 2
  a, b = pts[:, 0], pts[:, 1]  # (N, 2)
  ab = b - a
  major = (np.abs(ab[:, 1]) > np.abs(ab[:, 0])).astype(int)  # 0: along u, 1: along v
  n = np.arange(len(pts))
  lo = np.minimum(a, b)[n, major] - r
  hi = np.maximum(a, b)[n, major] + r
  size = np.where(major == 1, height, width)
  # Along the major axis: every pixel of [lo, hi] inside the image.
  first, last = np.ceil(np.clip(lo, 0, size - 1)), np.minimum(hi, size - 1)
  span = int(np.max(last - first, initial=0)) + 1
  s = first[:, None] + np.arange(span)[None]  # (N, S)
  s_ok = s <= last[:, None]
  # Across it: pixels around the line's center at s (the segment clamped to its ends).
  d_major = ab[n, major]
  frac = np.clip((s - a[n, major][:, None]) / np.where(d_major == 0, 1, d_major)[:, None], 0, 1)
  center = a[n, 1 - major][:, None] + frac * ab[n, 1 - major][:, None]  # (N, S)
  half = int(np.ceil(2 * r + 0.5))
  c = np.round(center)[..., None] + np.arange(-half, half + 1)  # (N, S, C)
  sb = np.broadcast_to(s[..., None], c.shape)
  u = np.where((major == 0)[:, None, None], sb, c).astype(np.float32)
  v = np.where((major == 0)[:, None, None], c, sb).astype(np.float32)
  across = np.where(major == 1, width, height)[:, None, None]
  inside = s_ok[..., None] & (c >= 0) & (c <= across - 1)
  # masking.line_mask's test, the same float32 expressions.
  au, av = a[:, 0, None, None], a[:, 1, None, None]
  bu, bv = ab[:, 0, None, None], ab[:, 1, None, None]
  den = np.maximum(bu * bu + bv * bv, np.float32(1e-9))
  t = np.clip(((u - au) * bu + (v - av) * bv) / den, np.float32(0), np.float32(1))
  du, dv = u - (au + t * bu), v - (av + t * bv)
  hit = inside & (np.sqrt(du * du + dv * dv) <= r)
  k, _, _ = np.nonzero(hit)
  return row[k], v[hit].astype(np.intp), u[hit].astype(np.intp)


def overlay_batch(images, masks, lines, valid, mode: str = "mask_line") -> np.ndarray:
  """(B, H, W, 3) uint8 images overlaid as `mode` (masking.VISUAL_MODES) asks; a new array.

  masks (B, H, W) 0/1, lines (B, L, 2, 2), valid (B, L): the fields of the module docstring; the
  ones `mode` does not use may be None. "no_line_no_mask" returns `images` itself.
  """
  if mode not in masking.VISUAL_MODES:
    raise ValueError(f"overlay_batch: mode {mode!r}; expected one of "
                     f"{sorted(masking.VISUAL_MODES)}")
  draw_mask, draw_line = masking.VISUAL_MODES[mode]
  if not (draw_mask or draw_line):
    return images
  images = np.asarray(images, np.uint8)
  H, W = images.shape[1:3]
  if draw_mask:
    keep = (np.asarray(masks) == 0).view(np.uint8)
    out = np.empty_like(images)
    for ch in range(3):  # per channel: 3x faster than numpy's broadcast over the last axis
      np.multiply(images[..., ch], keep, out=out[..., ch])
  else:
    out = images.copy()
  if draw_line:
    n, v, u = line_pixels(lines, valid, H, W, masking.line_thickness(H, W))
    out[n, v, u] = masking.RED
  return out


def dataset_decoders(features, mode: str, dataset_dir) -> dict | None:
  """TFDS decoders for reading a dataset in `mode`: the mask is left undecoded (its zlib bytes are
  not inflated) when the mode draws none.

  features: the dataset's tfds FeaturesDict. Raises ValueError naming `dataset_dir` and the field
  when the mode needs one the dataset lacks (e.g. a robot_dataset built before 1.1.0).
  """
  for group, name in fields_needed(mode):
    if group not in features or name not in features[group]:
      raise ValueError(
          f"{dataset_dir}: visual mode {mode!r} reads the field '{group}/{name}', which this "
          f"dataset does not have (it has {sorted(features.keys())}); rebuild it "
          "(python -m data_pipelines.build) or train with data.mask=False, data.line=False")
  group, name = MASK_FIELD
  if MASK_FIELD not in fields_needed(mode) and group in features and name in features[group]:
    import tensorflow_datasets as tfds  # the loader's reader; nothing else here needs it
    return {group: {name: tfds.decode.SkipDecoding()}}
  return None


def from_records(records, mode: str):
  """(masks (B, H, W) uint8 or None, lines (B, L, 2, 2) or None, valid (B, L) or None): the
  fields `mode` reads, stacked from decoded dataset records."""
  need = fields_needed(mode)
  get = lambda f: np.stack([r[f[0]][f[1]] for r in records]) if f in need else None
  return get(MASK_FIELD), get(LINE_FIELD), get(LINE_VALID_FIELD)
