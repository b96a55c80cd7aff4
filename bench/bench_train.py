"""Train-step throughput: steps/s, samples/s and MFU of the compiled co-training step.

  python bench/bench_train.py --setting sim paper --steps 20 --out train_bench.json
  python bench/bench_train.py --setting smoke            # tiny model, runs on a laptop CPU

Each setting builds the config of experiments/configs/bowl.py, initializes the state on the mesh
(all devices, data-parallel), places one synthetic batch of the setting's shapes on the devices
and times `--steps` calls of the step that experiments.cotrain runs (augmentation, forward,
backward, AdamW), after `--warmup` calls. The data pipeline is not in the timing (its rate is
bench/bench_loader.py's).

  sim:   bowl.py's defaults (head 240x320, wrists 120x160, 64 robot + 64 hand samples)
  paper: the paper's images (480x640 head and wrist cameras), 64 robot + 64 hand samples
  smoke: bowl.py:smoke

FLOPs per step are XLA's cost analysis of the compiled step (multiply-adds count 2). MFU divides
the achieved FLOP/s by the card's dense bf16 peak (the table below; `--peak` overrides) times the
device count. `--method` picks any method of egomimic_jax/train/methods.py (its first stage).

Where the time goes: the cost analysis's bytes accessed give the step's memory-traffic floor at
the card's HBM bandwidth (`hbm_floor_ms`; a step far above both floors is bound by neither, e.g.
by launches or poorly fused ops); `--set model.backbone_norm=frozen_bn` (any config field,
repeatable) benches a variant; `--profile DIR` writes a jax.profiler trace of the timed steps
(TensorBoard's profile plugin or Perfetto read it; `bench/trace_summary.py DIR` prints the
kernels that take the time).

  python bench/bench_train.py --setting sim --set model.backbone_norm=frozen_bn --profile /tmp/prof
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import json
import platform
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from egomimic_jax.data import batch_source  # noqa: E402
from egomimic_jax.data.schema import HAND, ROBOT  # noqa: E402
from egomimic_jax.train import methods, sharding  # noqa: E402
from experiments.configs import bowl  # noqa: E402

# Dense bf16 tensor-core peaks in FLOP/s (vendor data sheets, SXM parts, no sparsity).
PEAK_BF16 = {"H100": 989e12, "H200": 989e12, "A100": 312e12, "A40": 150e12}
# HBM bandwidth in bytes/s (SXM parts).
PEAK_HBM = {"H100": 3.35e12, "H200": 4.8e12, "A100": 2.0e12, "A40": 0.696e12}


def peak_flops(device, table=PEAK_BF16) -> float | None:
  kind = getattr(device, "device_kind", "")
  for name, peak in table.items():
    if name in kind:
      return peak
  return None


def apply_overrides(config, overrides) -> None:
  """`--set path=value` items onto a ConfigDict: value as a Python literal (1e-4, (8, 16), True),
  else as a string; an unknown path raises naming it."""
  for item in overrides:
    path, sep, text = item.partition("=")
    if not sep:
      raise SystemExit(f"--set {item!r}: expected FIELD=VALUE, e.g. model.backbone_norm=frozen_bn")
    *parents, leaf = path.split(".")
    node = config
    for name in parents:
      node = getattr(node, name, None)
      if node is None:
        raise SystemExit(f"--set {item!r}: the config has no field {path!r}")
    if leaf not in node:
      raise SystemExit(f"--set {item!r}: the config has no field {path!r}")
    try:
      value = ast.literal_eval(text)
    except (ValueError, SyntaxError):
      value = text
    setattr(node, leaf, value)


def setting_config(name: str, method: str, overrides=()):
  """The setting's bowl.py config with `--set` overrides applied before methods.resolve."""
  c = bowl.get_config("smoke" if name == "smoke" else None)
  c.method = method
  if name == "paper":
    c.data.head_hw = (480, 640)
    c.data.wrist_hw = (480, 640)
  elif name not in ("sim", "smoke"):
    raise ValueError(f"--setting {name!r}: expected sim, paper or smoke")
  apply_overrides(c, overrides)
  return methods.resolve(c)


def bench(name: str, method: str, steps: int, warmup: int, overrides=(), profile: str = "") -> dict:
  config = setting_config(name, method, overrides)
  mesh = sharding.make_mesh()
  d = config.data
  sources = {e: batch_source.SyntheticSource(e, b, tuple(d.head_hw), tuple(d.wrist_hw), d.chunk)
             for e, b in ((ROBOT, d.robot_batch), (HAND, d.hand_batch))}
  stage = methods.stages(config)[0]
  prog = methods.program(config, stage)
  init_fn = methods.make_init_fn(prog, {e: s.spec() for e, s in sources.items()})
  args = (jax.random.key(0),)
  if stage.name == "lowlevel":
    raise ValueError("bench the planner stage of mimicplay (its first stage), not 'lowlevel'")
  state, abstract = sharding.init_replicated(init_fn, mesh, *args)
  n_params = sum(int(np.prod(x.shape)) for x in jax.tree.leaves(abstract.params))
  rb = sharding.put_batch(sources[ROBOT].get(0), mesh)
  hb = sharding.put_batch(sources[HAND].get(0), mesh) if stage.uses_hand else None
  rng = jax.device_put(jax.random.key(1), sharding.replicated(mesh))
  step_fn = methods.compiled_step(prog, sharding.replicated(mesh))

  t = time.perf_counter()
  compiled = step_fn.lower(state, rb, hb, rng).compile()
  compile_s = time.perf_counter() - t
  cost = compiled.cost_analysis()
  cost = cost[0] if isinstance(cost, (list, tuple)) else cost
  flops = float(cost.get("flops", float("nan"))) if cost else float("nan")
  bytes_accessed = float(cost.get("bytes accessed", float("nan"))) if cost else float("nan")
  mem = compiled.memory_analysis()
  temp_gib = getattr(mem, "temp_size_in_bytes", 0) / 2**30 if mem is not None else float("nan")

  for _ in range(warmup):
    state, metrics = compiled(state, rb, hb, rng)
  jax.block_until_ready(metrics)
  trace = (jax.profiler.trace(f"{profile}/{name}", create_perfetto_trace=True) if profile
           else contextlib.nullcontext())
  with trace:
    t = time.perf_counter()
    for _ in range(steps):
      state, metrics = compiled(state, rb, hb, rng)
    loss = float(jax.block_until_ready(metrics)["loss"])
    dt = (time.perf_counter() - t) / steps

  samples = d.robot_batch + (d.hand_batch if stage.uses_hand else 0)
  peak = peak_flops(jax.devices()[0])
  hbm = peak_flops(jax.devices()[0], PEAK_HBM)
  row = {"setting": name, "method": method, "stage": stage.name, "params": n_params,
         "head_hw": list(d.head_hw), "wrist_hw": list(d.wrist_hw),
         "robot_batch": d.robot_batch, "hand_batch": d.hand_batch if stage.uses_hand else 0,
         "dtype": config.model.dtype, "compile_s": compile_s, "step_s": dt,
         "steps_per_s": 1.0 / dt, "samples_per_s": samples / dt, "flops_per_step": flops,
         "tflops_per_s": flops / dt / 1e12, "temp_gib": temp_gib, "loss": loss,
         "mfu": (flops / dt / (peak * jax.device_count())) if peak else None,
         "bytes_per_step": bytes_accessed,
         "flops_floor_ms": 1e3 * flops / (peak * jax.device_count()) if peak else None,
         "hbm_floor_ms": 1e3 * bytes_accessed / (hbm * jax.device_count()) if hbm else None,
         "overrides": list(overrides)}
  if name == "paper":
    # The paper's schedule: 120k iterations at batch 128.
    row["hours_for_120k_steps"] = 120_000 * dt / 3600
  return row


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--setting", nargs="+", default=["sim", "paper"])
  p.add_argument("--method", default="egomimic")
  p.add_argument("--steps", type=int, default=20)
  p.add_argument("--warmup", type=int, default=3)
  p.add_argument("--peak", type=float, default=0.0, help="peak FLOP/s per device (overrides)")
  p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                 help="config override, e.g. model.backbone_norm=frozen_bn (repeatable)")
  p.add_argument("--profile", default="", help="folder for a jax.profiler trace of the timed steps")
  p.add_argument("--out", default="")
  a = p.parse_args()
  if a.peak:
    PEAK_BF16.clear()
    PEAK_BF16[""] = a.peak
  dev = jax.devices()[0]
  meta = {"backend": jax.default_backend(), "device": getattr(dev, "device_kind", str(dev)),
          "devices": jax.device_count(), "jax": jax.__version__, "host": platform.node(),
          "date": time.strftime("%Y-%m-%d")}
  print(meta, flush=True)
  rows = []
  for s in a.setting:
    try:
      rows.append(bench(s, a.method, a.steps, a.warmup, a.set, a.profile))
    except Exception as e:  # an OOM at one setting must not lose the others' figures
      rows.append({"setting": s, "method": a.method, "error": f"{type(e).__name__}: {e}"[:2000]})
    print(json.dumps(rows[-1]), flush=True)
  print(f"\n{'setting':8s} {'steps/s':>8s} {'samples/s':>10s} {'TFLOP/s':>8s} {'MFU':>6s} "
        f"{'step ms':>8s} {'FLOP ms':>8s} {'HBM ms':>8s}")
  for r in rows:
    if "error" in r:
      print(f"{r['setting']:8s} error: {r['error'][:200]}")
      continue
    mfu = f"{100 * r['mfu']:5.1f}%" if r["mfu"] is not None else "   n/a"
    floors = " ".join(f"{r[k]:8.1f}" if r[k] is not None else "     n/a"
                      for k in ("flops_floor_ms", "hbm_floor_ms"))
    print(f"{r['setting']:8s} {r['steps_per_s']:8.2f} {r['samples_per_s']:10.1f} "
          f"{r['tflops_per_s']:8.1f} {mfu} {1e3 * r['step_s']:8.1f} {floors}")
  if a.out:
    Path(a.out).write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))


if __name__ == "__main__":
  main()
