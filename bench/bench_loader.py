"""Dataset loader throughput: samples per second of DatasetSource batches on this machine.

  python bench/bench_loader.py --robot /tmp/smoke_collect --batch 64 --out loader_bench.json
  python bench/bench_loader.py --dataset data/tfds/robot_dataset/bowl/1.0.0

--robot builds the robot dataset of a collection first (into a temporary folder, build time
reported); --dataset reads one already built. Timed, each after `--warmup` batches:
  read:     get(step) without prefetch: random-access reads, zlib inflate, stacking, normalization
  prefetch: get(step) with the background thread (the rate a training loop that only consumes sees)
  device:   device_batch(step): prefetched and placed on a mesh over all devices (put_batch)
Steps are consecutive, so every batch is a fresh random draw of records (no cache reuse).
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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from data_pipelines import build  # noqa: E402
from egomimic_jax.data import loader, schema  # noqa: E402
from egomimic_jax.train import sharding  # noqa: E402


def rate(fn, batch: int, steps: int, warmup: int) -> float:
  for s in range(warmup):
    fn(s)
  t = time.perf_counter()
  for s in range(warmup, warmup + steps):
    fn(s)
  return batch * steps / (time.perf_counter() - t)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  g = p.add_mutually_exclusive_group(required=True)
  g.add_argument("--robot", help="collection folder to build first")
  g.add_argument("--dataset", help="built dataset folder (…/robot_dataset/<task>/<version>)")
  p.add_argument("--batch", type=int, default=64)
  p.add_argument("--steps", type=int, default=30)
  p.add_argument("--warmup", type=int, default=3)
  p.add_argument("--prefetch", type=int, default=2)
  p.add_argument("--out", help="write the results as JSON here")
  a = p.parse_args(argv)
  result = dict(batch=a.batch, steps=a.steps, machine=platform.processor() or platform.machine())
  with tempfile.TemporaryDirectory() as tmp:
    path = a.dataset
    if a.robot:
      t = time.perf_counter()
      report = build.build(a.robot, tmp, "bowl", progress=False)
      result.update(build_s=time.perf_counter() - t, build_steps=report["steps"],
                    head_bytes_per_frame=report["head_bytes_per_frame"],
                    wrist_bytes_per_frame=report["wrist_bytes_per_frame"])
      path = report["dataset_dir"]
    plain = loader.DatasetSource(path, schema.ROBOT, a.batch, prefetch=0)
    result.update(records=plain.num_records, head_hw=plain.head_hw, wrist_hw=plain.wrist_hw)
    result["read_samples_per_s"] = rate(plain.get, a.batch, a.steps, a.warmup)
    ahead = loader.DatasetSource(path, schema.ROBOT, a.batch, prefetch=a.prefetch)
    result["prefetch_samples_per_s"] = rate(ahead.get, a.batch, a.steps, a.warmup)
    ahead.close()
    mesh = sharding.make_mesh()
    dev = loader.DatasetSource(path, schema.ROBOT, a.batch, prefetch=a.prefetch,
                               place=functools.partial(sharding.put_batch, mesh=mesh))

    def placed(s):
      d = dev.device_batch(s)
      d["images"]["head"].block_until_ready()

    result["device_samples_per_s"] = rate(placed, a.batch, a.steps, a.warmup)
    result["devices"] = f"{mesh.devices.size} x {mesh.devices.flat[0].platform}"
    dev.close()
  print(json.dumps(result, indent=1))
  if a.out:
    Path(a.out).write_text(json.dumps(result, indent=1))
  return 0


if __name__ == "__main__":
  sys.exit(main())
