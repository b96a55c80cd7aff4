"""Compile and run time of the human recorder's programs, each in its own process and time box.

  python bench/bench_record_compile.py --config=bowl.py --batch 4 --timeout 240 --parallel 8 \
      --out record_compile.json
  python bench/bench_record_compile.py --config=bowl.py:smoke --variants step,render

On one H100 (2026-12-24) `experiments.collect --embodiment=hand` at the sim default (batch 4,
512x512 fisheye frames) had not compiled after 300 s, XLA reporting a very slow compile of an
`input_reduce_fusion`, both before and after its frames moved to a program of their own; on one
H200 the same collection ran. Each variant below compiles one program of the recorder
(experiments/human_recorder.py, `HumanCollector`) or a part of one, so the slow one is named. (On
that H100 it was the frames' program at 2 frames per map step, then the config's: not done in
180 s, where 1 frame compiled in 2.3 s; collect.hand.render_chunk has been 1 since.)

  init            the batch's reset (`_init`: env reset and the person's first plan)
  step            one control step of the batch: the person's act and one env step, vmapped
  sim             the simulation's chunk program as it runs (`_sim`: chunk_s of control steps, a
                  scan over frames, each frame's FRAME_EVERY control steps a scan of their own)
  sim_unrolled    the same with each frame's control steps unrolled (the recorder until
                  2026-12-24; the same physics up to float rounding)
  render          the frames' program as it runs (`_render`: shard_map, lax.map over (episode,
                  frame) items, collect.hand.render_chunk at a time)
  render1         the same, one frame per map step
  render2         the same, two frames per map step
  render_barrier  the same with the per-pixel nearest-hit key written out before shading
                  (RenderModel.key_barrier)

Inputs: the batch's reset states (the recorder's own reset), for the render variants their geom
poses and one head pose (looking from the person's eye at the hands' rest) repeated over the
chunk's frames. Reported: lower_s (tracing), compile_s (XLA), call_s (the median of `--iters`
calls after one warm-up, blocked until ready), and per call control steps or frames.
`--parallel N` runs N variants at once (they share the device and the host's cores; a compile's
time can grow with the others'). `--dump=sim,render2 --dump_dir=DIR` writes their HLO as text
(bench/boxed_variants.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import boxed_variants  # noqa: E402  (bench/ is sys.path[0] when this script runs)

VARIANTS = ("init", "step", "sim", "sim_unrolled", "render", "render1", "render2",
            "render_barrier")


def _keys(B: int):
  """(B,) the keys of the recorder's episodes 0..B-1 at seed 0."""
  from experiments import human_recorder as hr  # noqa: PLC0415

  return hr.episode_keys(0, range(B))


def _inputs(collector, B: int):
  """(carry, frame {geom_xpos, geom_xmat, T_world_rgb} (B, F, ...), scene) of B reset episodes."""
  import jax  # noqa: PLC0415
  import jax.numpy as jnp  # noqa: PLC0415

  from egomimic_jax.sim import aria_camera, cameras  # noqa: PLC0415
  from experiments import human_recorder as hr  # noqa: PLC0415

  carry = collector._init(_keys(B))
  s = carry[0]
  F = collector.chunk // hr.FRAME_EVERY
  target = collector.env.rest_pos.mean(0) * jnp.array([1.0, 1.0, 0.5])
  T_rgb = aria_camera.T_world_rgb_from_upright(aria_camera.look_at_upright(
      jnp.asarray(collector.expert.cfg.eye, jnp.float32), target))
  rep = lambda v: jnp.broadcast_to(v[:, None], (B, F) + v.shape[1:])
  frame = dict(geom_xpos=rep(s.data.geom_xpos), geom_xmat=rep(s.data.geom_xmat),
               T_world_rgb=jnp.broadcast_to(T_rgb, (B, F, 4, 4)))
  snap = cameras.snapshot(s)
  return carry, frame, (snap.fields, snap.light)


def _chunk_unrolled(collector):
  """The simulation's chunk of one episode with each frame's control steps unrolled."""
  import jax  # noqa: PLC0415
  import jax.numpy as jnp  # noqa: PLC0415

  from egomimic_jax.sim import aria_camera  # noqa: PLC0415
  from experiments import human_recorder as hr  # noqa: PLC0415

  env, expert = collector.env, collector.expert

  def frame_block(c, _):
    s, x = c
    heads, frame, obs0 = [], None, None
    for k in range(hr.FRAME_EVERY):
      x, a, T_up = expert.act(x, s)
      T_rgb = aria_camera.T_world_rgb_from_upright(T_up)
      if k == 0:
        frame = dict(geom_xpos=s.data.geom_xpos, geom_xmat=s.data.geom_xmat, T_world_rgb=T_rgb)
        obs0 = env.observe(s)
      heads.append(T_rgb)
      s = env.step(s, a)
    out = dict(frame=frame, T_world_rgb=jnp.stack(heads), landmarks=obs0["landmarks"],
               T_world_wrist=obs0["T_world_wrist"], t=s.t - hr.FRAME_EVERY)
    return (s, x), out

  return lambda carry: jax.lax.scan(frame_block, carry, None,
                                    length=collector.chunk // hr.FRAME_EVERY)


def child(a) -> dict:
  """One variant in this process: lower, compile, time."""
  import jax  # noqa: PLC0415

  from experiments import config_loading  # noqa: PLC0415
  from experiments import human_recorder as hr  # noqa: PLC0415

  cfg = config_loading.load(a.config)
  cfg.collect.hand.batch = a.batch
  if a.variant in ("render1", "render2"):
    cfg.collect.hand.render_chunk = int(a.variant[-1])
  collector = hr.HumanCollector(cfg)
  if a.variant == "render_barrier":  # read when `_render` is traced, below
    collector.rm = dataclasses.replace(collector.rm, key_barrier=True)
  B = a.batch
  if a.variant == "init":  # before _inputs resets the batch with it
    return _timed(a, collector, collector._init, (_keys(B),), dict(episodes=B))
  carry, frame, scene = _inputs(collector, B)
  jax.block_until_ready((carry, frame, scene))
  env, expert = collector.env, collector.expert

  def one_step(c):
    s, x = c
    x, act, _ = expert.act(x, s)
    return env.step(s, act), x

  if a.variant == "step":
    fn, args, work = jax.jit(jax.vmap(one_step)), (carry,), dict(control_steps=B)
  elif a.variant == "sim":
    fn, args, work = jax.jit(jax.vmap(collector._chunk_one)), (carry,), dict(
        control_steps=B * collector.chunk)  # the recorder's, without donation (called again)
  elif a.variant == "sim_unrolled":
    fn, args, work = jax.jit(jax.vmap(_chunk_unrolled(collector))), (carry,), dict(
        control_steps=B * collector.chunk)
  else:
    fn, args = collector._render, (frame, *scene)
    work = dict(frames=B * (collector.chunk // hr.FRAME_EVERY))
  return _timed(a, collector, fn, args, work)


def _timed(a, collector, fn, args, work: dict) -> dict:
  """The row of fn(*args): lower, compile, a warm-up call, then the median of a.iters calls."""
  timing = boxed_variants.time_program(fn, args, a.iters)
  row = dict(variant=a.variant, batch=a.batch, chunk_steps=collector.chunk,
             rgb_size=int(collector.cfg.collect.hand.rgb_size),
             render_chunk=collector.render_chunk, **timing, **work)
  row.update({f"{k}_per_s": v / timing["call_s"] for k, v in work.items()})
  return row


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
  p.add_argument("--config", default="bowl.py")
  p.add_argument("--batch", type=int, default=4, help="recordings (collect.hand.batch)")
  boxed_variants.add_arguments(p, VARIANTS, timeout=240.0)
  a = p.parse_args(argv)

  def show(row):
    if "error" in row:
      print(f"{row['variant']:15s} {row['error']}", flush=True)
      return
    rate = next(f"{v:10.0f} {k[:-6]}/s" for k, v in row.items() if k.endswith("_per_s"))
    print(f"{row['variant']:15s} lower {row['lower_s']:6.1f} s  compile {row['compile_s']:7.1f} s"
          f"  call {1e3 * row['call_s']:9.1f} ms  {rate}", flush=True)

  return boxed_variants.main(p, a, __file__, child, VARIANTS,
                             [f"--config={a.config}", f"--batch={a.batch}"], show=show,
                             config=a.config, batch=a.batch)


if __name__ == "__main__":
  sys.exit(main())
