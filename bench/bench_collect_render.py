"""Compile and run time of the robot collection's camera program, and of variants of it.

  python bench/bench_collect_render.py --config=bowl.py --variants all --timeout 150 \
      --out collect_render.json
  python bench/bench_collect_render.py --config=bowl.py:smoke --variants collect,expanded

On one H100 the sim-default collection's camera program (experiments/collect.py,
`RobotCollector._render`: the head camera at 240x320 and both wrists at 120x160 for every frame of
a 250-step chunk of B episodes) was still compiling after 3 minutes, XLA reporting a very slow
compile of a `loop_minimum_fusion`, where bench_render.py's chunked program of the same cameras
compiles in 28 s. Each variant below changes one thing of the collection's program, so the one
that compiles fast names the cause. (On one H200, 2026-12-24, every variant but `expanded` compiled
in 0.2 to 3.4 s and the collection itself ran: docs/PERFORMANCE.md, "Collection". On one H100 the
same day, with 32 items per map step, only `wrists_only` (1.5 s) and `chunk8` (3.8 s) compiled
within 60 s: the head camera's 32 frames at once are what the H100 does not compile, and since
then collect.render_chunk is 8. `--render_chunk 32` gives the earlier program.)

  collect       the collector's program as it runs (shard_map over the mesh, lax.map over
                (episode, frame) items in batches of collect.render_chunk, each item gathering its
                episode's geom fields and light by index, rgb only)
  no_shard_map  the same function jitted on one device without shard_map
  expanded      the fields and light repeated per item before the map (no gather in its body)
  all_outputs   rgb, depth and segmentation returned, as bench_render.py does
  head_only     the head camera's frames only
  wrists_only   the wrist cameras' frames only
  chunk8        lax.map in batches of 8 items
  barrier       the per-pixel nearest-hit key written out before shading
                (RenderModel.key_barrier: XLA cannot fuse the ray tests into its consumers)

Every variant but `collect` runs without shard_map. Each runs in its own process with its own
time box (`--timeout`), so one that compiles for minutes costs only its box; the JSON is rewritten
after each. Inputs: B reset states of the config's task (the collector's own reset), their camera
poses repeated over the chunk's steps. Reported: lower_s (tracing), compile_s (XLA), call_s (the
median of `--iters` calls after one warm-up, blocked until ready), frames per call.
`--dump=collect --dump_dir=DIR` writes XLA's HLO of the named variants' programs as text into
DIR/<variant>/ (XLA_FLAGS --xla_dump_to), after optimization too: that file is written before code
generation, so a variant whose compile outlasts its box still leaves the fused program it was
compiling.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import boxed_variants  # noqa: E402  (bench/ is sys.path[0] when this script runs)

VARIANTS = ("collect", "no_shard_map", "expanded", "all_outputs", "head_only", "wrists_only",
            "chunk8", "barrier")


def _program(collector, variant: str):
  """(jitted fn(pose, t, fields, light), its outputs' frame count per episode and step)."""
  import jax  # noqa: PLC0415
  import jax.numpy as jnp  # noqa: PLC0415

  from egomimic_jax.sim import cameras as cam_lib  # noqa: PLC0415
  from experiments import collect  # noqa: PLC0415

  if variant == "collect":
    return collector._render
  if variant == "no_shard_map":
    return jax.jit(collector._render_frames)
  rig = collector.rig
  if variant == "barrier":
    rig = dataclasses.replace(rig, head=dataclasses.replace(rig.head, key_barrier=True),
                              wrist=dataclasses.replace(rig.wrist, key_barrier=True))
  chunk = 8 if variant == "chunk8" else collector.render_chunk
  keep = (lambda render: render) if variant == "all_outputs" else (
      lambda render: (lambda snap: render(snap)[0]))

  def frames(render, poses, fields, light):
    if variant != "expanded":
      return collect.render_items(keep(render), poses, fields, light, chunk)
    # Every item carries its own episode's fields and light: no gather in the map's body.
    B, n = poses.geom_xpos.shape[:2]
    rep = lambda v: jnp.repeat(v, n, axis=0)
    items = (jax.tree.map(lambda v: v.reshape((B * n,) + v.shape[2:]), poses),
             jax.tree.map(rep, fields), jax.tree.map(rep, light))
    out = jax.lax.map(lambda it: keep(render)(cam_lib.Snapshot(*it)), items, batch_size=chunk)
    return jax.tree.map(lambda v: v.reshape((B, n) + v.shape[1:]), out)

  def program(pose, t, fields, light):
    head_idx = collect.head_indices(t.shape[1])
    out = {}
    if variant != "head_only":
      out["wrists"] = frames(rig.render_wrists, pose, fields, light)
    if variant != "wrists_only":
      out["head"] = frames(rig.render_head, jax.tree.map(lambda v: v[:, head_idx], pose), fields,
                           light)
    return out

  return jax.jit(program)


def child(a) -> dict:
  """One variant in this process: lower, compile, time."""
  import jax  # noqa: PLC0415
  import jax.numpy as jnp  # noqa: PLC0415

  from egomimic_jax.eval import conditions as cond_lib  # noqa: PLC0415
  from egomimic_jax.sim import cameras as cam_lib  # noqa: PLC0415
  from experiments import collect, config_loading  # noqa: PLC0415

  cfg = config_loading.load(a.config)
  cfg.collect.batch = a.batch
  if a.render_chunk:
    cfg.collect.render_chunk = a.render_chunk
  collector = collect.RobotCollector(cfg)
  B, T = a.batch, collector.chunk
  state, _ = collector._init(*cond_lib.collection_keys(0, list(range(B))))
  snap = cam_lib.snapshot(state)
  pose = jax.tree.map(lambda v: jnp.broadcast_to(v[:, None], (B, T) + v.shape[1:]), snap.data)
  t = jnp.broadcast_to(jnp.arange(T, dtype=jnp.int32)[None], (B, T))
  args = (pose, t, snap.fields, snap.light)
  jax.block_until_ready(args)
  fn = _program(collector, a.variant)
  timing = boxed_variants.time_program(fn, args, a.iters)
  head_frames = B * (T // 5) * len(collect.HEAD_OFFSETS)
  frames = {"wrists_only": 2 * B * T, "head_only": head_frames}.get(a.variant,
                                                                     2 * B * T + head_frames)
  return dict(variant=a.variant, batch=B, steps=T, head_hw=list(cfg.collect.head_hw),
              wrist_hw=list(cfg.collect.wrist_hw), render_chunk=8 if a.variant == "chunk8"
              else collector.render_chunk, **timing, frames=frames,
              frames_per_s=frames / timing["call_s"])


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
  p.add_argument("--config", default="bowl.py")
  p.add_argument("--batch", type=int, default=32, help="episodes (the collection's batch)")
  p.add_argument("--render_chunk", type=int, default=0,
                 help="items per map step of every variant but chunk8 (0: the config's)")
  boxed_variants.add_arguments(p, VARIANTS, timeout=150.0)
  a = p.parse_args(argv)

  def show(row):
    if "error" in row:
      print(f"{row['variant']:13s} {row['error']}", flush=True)
    else:
      print(f"{row['variant']:13s} lower {row['lower_s']:6.1f} s  compile {row['compile_s']:7.1f}"
            f" s  call {1e3 * row['call_s']:8.1f} ms  {row['frames_per_s']:10.0f} frames/s",
            flush=True)

  return boxed_variants.main(p, a, __file__, child, VARIANTS,
                             [f"--config={a.config}", f"--batch={a.batch}",
                              f"--render_chunk={a.render_chunk}"], show=show,
                             module_re=".*(program|render).*",  # the camera program alone
                             config=a.config)


if __name__ == "__main__":
  sys.exit(main())
