"""Images, masks and lines with the overlay's edge cases, for the host and device overlay tests."""

import numpy as np


def edge_cases(height: int, width: int, batch: int = 6, seed: int = 0):
  """(images (B, H, W, 3) uint8, masks (B, H, W) 0/1, lines (B, 2, 2, 2) px, valid (B, 2)): random
  lines and, in rows 0 to 5, a point, a vertical line, a nearly horizontal one, an endpoint far
  off the image, a line wholly outside (and a line not valid), a non-finite endpoint."""
  assert batch >= 6
  H, W = height, width
  rng = np.random.default_rng(seed)
  images = rng.integers(1, 255, (batch, H, W, 3), dtype=np.uint8)
  masks = (rng.random((batch, H, W)) < 0.2).astype(np.uint8)
  lines = (rng.random((batch, 2, 2, 2)) * [1.4 * W, 1.4 * H] - [0.2 * W, 0.2 * H])
  lines = lines.astype(np.float32)
  lines[0, 0, 1] = lines[0, 0, 0]  # a point: a disc
  lines[1, 0, 1, 0] = lines[1, 0, 0, 0]  # vertical
  lines[2, 0, 1, 1] = lines[2, 0, 0, 1] + 0.3  # nearly horizontal
  lines[3, 1] = [[-5000.0, 3.0], [W / 2, H / 2]]  # an endpoint far off the image
  lines[4, 1] = [[W + 10.0, -10.0], [W + 20.0, H + 5.0]]  # wholly outside
  lines[5, 1, 0, 0] = np.nan  # a broken line is not drawn
  valid = np.ones((batch, 2), bool)
  valid[4, 0] = False
  return images, masks, lines, valid
