"""Dataset loader throughput: samples per second of DatasetSource batches on this machine.

  python bench/bench_loader.py --robot /tmp/smoke_collect --batch 64 --out loader_bench.json
  python bench/bench_loader.py --dataset data/tfds/robot_dataset/bowl/1.1.0
  python bench/bench_loader.py --robot /tmp/smoke_collect --png docs/results/robot_mask_line.png
  python bench/bench_loader.py --robot /tmp/robot --hand /tmp/aria --processes 4 8

--robot builds the robot dataset of a collection first (into a temporary folder, build time
reported); --dataset reads one already built; --hand builds a hand dataset of a folder of Aria
recordings at the robot dataset's head size (--hand_dataset reads one already built). Timed, each
after `--warmup` batches, with the overlay of `--visual_mode` (default mask_line, the egomimic
method's) on the head images:
  read_raw: get(step) without prefetch and without overlay ("no_line_no_mask": masks not decoded)
  read:     get(step) without prefetch: random-access reads, zlib inflate, overlay, stacking,
            normalization
  prefetch: get(step) with background threads reading ahead (the rate a training loop that only
            consumes sees), once per `--workers` count (default: 1 thread, then the loader's
            default of one per core, at most 8), then once per `--processes` count (worker
            processes reading, DatasetSource(processes=N); their start is in the warm-up)
  device:   device_batch(step): prefetched (default threads) and placed on a mesh over all devices
            (put_batch)
  paired:   with --hand or --hand_dataset, a robot and a hand source read side by side as a
            co-training reads them (one batch of each per step, samples counted over both):
            with the loader's default threads, then once per `--processes` count (N processes
            for each source)
Steps are consecutive, so every batch is a fresh random draw of records (no cache reuse).
`--overlay_on device` times the same rows with the drawing left to the train step
(DatasetSource(overlay_on="device")): read and prefetch then stack the masks and lines instead of
drawing, and the device row also draws them (device_overlay.apply, jitted) before it counts a batch.

Overlay alone (--overlay_hw, default 240x320, batch --batch, two lines per image, a disc mask):
  overlay_host_ms:   data/batch_overlay.overlay_batch (numpy, what the loader runs)
  overlay_device_ms: jitted vmap of masking.overlay on the default device, inputs already placed
Both are medians of `--overlay_reps` calls after one warm-up (compile) call.

--png writes the first records of batch 0: head image as stored | as the visual mode draws it,
each scaled up 4x (nearest), one row per record (`--png_rows`).
"""

from __future__ import annotations

import argparse
import functools
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from data_pipelines import build  # noqa: E402
from egomimic_jax.data import batch_overlay, device_overlay, loader, masking, schema  # noqa: E402
from egomimic_jax.train import sharding  # noqa: E402


def rate(fn, batch: int, steps: int, warmup: int) -> float:
  for s in range(warmup):
    fn(s)
  t = time.perf_counter()
  for s in range(warmup, warmup + steps):
    fn(s)
  return batch * steps / (time.perf_counter() - t)


def overlay_ms(batch: int, height: int, width: int, reps: int) -> dict:
  """Median ms per batch of the host overlay and of the jitted device one (module docstring)."""
  rng = np.random.default_rng(0)
  images = rng.integers(0, 256, (batch, height, width, 3), np.uint8)
  vv, uu = np.mgrid[:height, :width]
  shift = rng.uniform(-0.1, 0.1, (batch, 1, 1)) * width
  masks = ((uu - 0.4 * width - shift) ** 2 + (vv - 0.5 * height) ** 2
           < (0.2 * height) ** 2).astype(np.uint8)
  ends = np.array([[[0.2, 0.8], [0.45, 0.3]], [[0.8, 0.8], [0.55, 0.3]]]) * [width, height]
  lines = (ends + rng.normal(0, 0.02 * width, (batch, 2, 2, 2))).astype(np.float32)
  valid = np.ones((batch, 2), bool)
  th = masking.line_thickness(height, width)

  def median_ms(fn):
    fn()
    ts = []
    for _ in range(reps):
      t = time.perf_counter()
      fn()
      ts.append(time.perf_counter() - t)
    return 1000 * float(np.median(ts))

  host = median_ms(lambda: batch_overlay.overlay_batch(images, masks, lines, valid, "mask_line"))
  dev_fn = jax.jit(jax.vmap(lambda i, m, l, v: masking.overlay(i, m > 0, l, th, v)))
  placed = [jax.device_put(x) for x in (images, masks, lines, valid)]
  device = median_ms(lambda: dev_fn(*placed).block_until_ready())
  return dict(overlay_hw=[height, width], overlay_host_ms=host, overlay_device_ms=device)


def paired_rows(robot: str, hand: str, a, on: dict) -> dict:
  """{key: samples/s} of a robot and a hand source read side by side (module docstring)."""
  out = {}
  rows = [({}, "paired_threads_samples_per_s")]
  rows += [(dict(processes=n), f"paired_{n}_processes_samples_per_s") for n in a.processes]
  for kwargs, key in rows:
    sources = [loader.DatasetSource(path, emb, a.batch, prefetch=a.prefetch, **on, **kwargs)
               for path, emb in ((robot, schema.ROBOT), (hand, schema.HAND))]

    def both(s):
      for src in sources:
        src.get(s)

    try:
      out[key] = rate(both, 2 * a.batch, a.steps, a.warmup)
    finally:
      for src in sources:
        src.close()
  return out


def save_png(path, source: loader.DatasetSource, raw: loader.DatasetSource, rows: int):
  from PIL import Image

  up = lambda x: np.repeat(np.repeat(x, 4, 0), 4, 1)
  drawn, stored = source.get(0)["images"]["head"], raw.get(0)["images"]["head"]
  gap = np.full((4 * drawn.shape[1], 4, 3), 255, np.uint8)
  strip = np.concatenate([np.concatenate([up(stored[i]), gap, up(drawn[i])], 1)
                          for i in range(min(rows, len(drawn)))], 0)
  Path(path).parent.mkdir(parents=True, exist_ok=True)
  Image.fromarray(strip).save(path, optimize=True)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  g = p.add_mutually_exclusive_group(required=True)
  g.add_argument("--robot", help="collection folder to build first")
  g.add_argument("--dataset", help="built dataset folder (…/robot_dataset/<task>/<version>)")
  h = p.add_mutually_exclusive_group()
  h.add_argument("--hand", help="folder of Aria recordings to build first (the paired rows)")
  h.add_argument("--hand_dataset",
                 help="built hand dataset folder (…/hand_dataset/<task>/<version>)")
  p.add_argument("--batch", type=int, default=64)
  p.add_argument("--steps", type=int, default=30)
  p.add_argument("--warmup", type=int, default=3)
  p.add_argument("--prefetch", type=int, default=2)
  p.add_argument("--workers", type=int, nargs="+", default=[1, 0],
                 help="reading threads of the prefetch rows (0: the loader's default)")
  p.add_argument("--processes", type=int, nargs="*", default=[],
                 help="worker-process counts of extra prefetch rows (DatasetSource(processes=N))")
  p.add_argument("--visual_mode", default="mask_line", choices=sorted(masking.VISUAL_MODES))
  p.add_argument("--overlay_on", default="host", choices=device_overlay.PLACES,
                 help="where the visual mode is drawn (module docstring)")
  p.add_argument("--overlay_hw", default="240x320", help="HxW of the overlay timing ('' skips)")
  p.add_argument("--overlay_reps", type=int, default=10)
  p.add_argument("--png", help="write raw | overlaid head images of batch 0 here")
  p.add_argument("--png_rows", type=int, default=2)
  p.add_argument("--out", help="write the results as JSON here")
  a = p.parse_args(argv)
  result = dict(batch=a.batch, steps=a.steps, visual_mode=a.visual_mode, overlay_on=a.overlay_on,
                machine=platform.processor() or platform.machine())
  with tempfile.TemporaryDirectory() as tmp:
    path = a.dataset
    if a.robot:
      t = time.perf_counter()
      report = build.build(a.robot, tmp, "bowl", progress=False)
      result.update(build_s=time.perf_counter() - t, build_steps=report["steps"],
                    head_bytes_per_frame=report["head_bytes_per_frame"],
                    wrist_bytes_per_frame=report["wrist_bytes_per_frame"],
                    mask_bytes_per_frame=report["mask_bytes_per_frame"])
      path = report["dataset_dir"]
    raw = loader.DatasetSource(path, schema.ROBOT, a.batch, prefetch=0)
    result.update(records=raw.num_records, head_hw=raw.head_hw, wrist_hw=raw.wrist_hw)
    result["read_raw_samples_per_s"] = rate(raw.get, a.batch, a.steps, a.warmup)
    on = dict(visual_mode=a.visual_mode, overlay_on=a.overlay_on)
    plain = loader.DatasetSource(path, schema.ROBOT, a.batch, prefetch=0, **on)
    result["read_samples_per_s"] = rate(plain.get, a.batch, a.steps, a.warmup)
    if a.png:
      save_png(a.png, loader.DatasetSource(path, schema.ROBOT, a.batch, prefetch=0,
                                           visual_mode=a.visual_mode), raw, a.png_rows)
      result["png"] = a.png
    rows = [(dict(workers=w), "prefetch_samples_per_s" if w == 0 else
             f"prefetch_{w}_threads_samples_per_s") for w in a.workers]
    rows += [(dict(processes=n), f"prefetch_{n}_processes_samples_per_s") for n in a.processes]
    for kwargs, key in rows:
      ahead = loader.DatasetSource(path, schema.ROBOT, a.batch, prefetch=a.prefetch, **on,
                                   **kwargs)
      result[key] = rate(ahead.get, a.batch, a.steps, a.warmup)
      if kwargs.get("workers", 1) == 0:
        result["prefetch_threads"] = ahead.workers
      ahead.close()
    mesh = sharding.make_mesh()
    dev = loader.DatasetSource(path, schema.ROBOT, a.batch, prefetch=a.prefetch,
                               place=functools.partial(sharding.put_batch, mesh=mesh), **on)
    draw = jax.jit(device_overlay.apply)

    def placed(s):
      d = draw(dev.device_batch(s))
      d["images"]["head"].block_until_ready()

    result["device_samples_per_s"] = rate(placed, a.batch, a.steps, a.warmup)
    result["devices"] = f"{mesh.devices.size} x {mesh.devices.flat[0].platform}"
    dev.close()
    hand = a.hand_dataset
    if a.hand:
      t = time.perf_counter()
      report = build.build(a.hand, tmp, "bowl", progress=False, embodiment="hand",
                           image_hw=tuple(raw.head_hw))
      result.update(hand_build_s=time.perf_counter() - t, hand_build_steps=report["steps"],
                    hand_head_bytes_per_frame=report["head_bytes_per_frame"])
      hand = report["dataset_dir"]
    if hand:
      result.update(paired_rows(path, hand, a, on))
  if a.overlay_hw:
    h, w = (int(x) for x in a.overlay_hw.split("x"))
    result.update(overlay_ms(a.batch, h, w, a.overlay_reps))
  print(json.dumps(result, indent=1))
  if a.out:
    Path(a.out).write_text(json.dumps(result, indent=1))
  return 0


if __name__ == "__main__":
  sys.exit(main())
