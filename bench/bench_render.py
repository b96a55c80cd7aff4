"""Renderer throughput: camera frames per second for the bowl scene's three cameras.

  python bench/bench_render.py --batch 1 256 1024 --res 120x160 240x320 --out render_bench.json

States are random but valid: MJX forward kinematics on the home pose with perturbed arm joints and
fingers, toy and bowl placed at random in the workspace, per-environment colors and lights jittered
as the environment does. One jit-compiled program renders every (environment, camera) of a batch;
the time per call is the median of `--iters` calls after one warm-up call, excluding compilation.
A frame is one camera image (rgb, depth and segmentation). Needs jax, mujoco and mujoco-mjx only.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from egomimic_jax.sim import render, scene  # noqa: E402


def random_states(mj_model, batch: int, seed: int = 0):
  """(Geoms, Camera, Light) with a leading batch axis, from MJX kinematics of perturbed poses."""
  m = mj_model
  jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
  qpos0 = np.array(m.qpos0, np.float32)
  arm_adr, home = [], []
  for arm in scene.ARMS:
    arm_adr += [m.jnt_qposadr[jid(j)] for j in scene.arm_joint_names(arm)]
    home += list(scene.HOME_ARM_QPOS[arm])
  finger_adr = [m.jnt_qposadr[jid(f"{a}/{f}")] for a in scene.ARMS for f in scene.FINGER_JOINTS]
  toy_adr, bowl_adr = m.jnt_qposadr[jid("toy")], m.jnt_qposadr[jid("bowl")]
  k = jax.random.split(jax.random.PRNGKey(seed), 8)
  qpos = jnp.broadcast_to(jnp.asarray(qpos0), (batch, m.nq))
  qpos = qpos.at[:, np.array(arm_adr)].set(
      jnp.asarray(home) + jax.random.uniform(k[0], (batch, 12), minval=-0.25, maxval=0.25))
  qpos = qpos.at[:, np.array(finger_adr)].set(
      jax.random.uniform(k[1], (batch, 1), minval=0.021, maxval=0.057))
  yaw = jax.random.uniform(k[2], (batch, 2), minval=-np.pi, maxval=np.pi)
  quat = jnp.stack([jnp.cos(yaw / 2), jnp.zeros_like(yaw), jnp.zeros_like(yaw), jnp.sin(yaw / 2)], -1)
  toy_xy = jax.random.uniform(k[3], (batch, 2), minval=jnp.array([0.2, -0.4]),
                              maxval=jnp.array([0.5, -0.1]))
  bowl_xy = jax.random.uniform(k[4], (batch, 2), minval=jnp.array([0.2, 0.0]),
                               maxval=jnp.array([0.5, 0.1]))
  qpos = qpos.at[:, toy_adr:toy_adr + 7].set(
      jnp.concatenate([toy_xy, jnp.full((batch, 1), 0.03), quat[:, 0]], -1))
  qpos = qpos.at[:, bowl_adr:bowl_adr + 7].set(
      jnp.concatenate([bowl_xy, jnp.zeros((batch, 1)), quat[:, 1]], -1))

  model = mjx.put_model(m)
  data0 = mjx.make_data(model)
  data = jax.jit(jax.vmap(lambda q: mjx.kinematics(model, data0.replace(qpos=q))))(qpos)
  rgba = jnp.broadcast_to(jnp.asarray(m.geom_rgba, jnp.float32), (batch, m.ngeom, 4))
  rgba = rgba.at[:, :, :3].add(jax.random.uniform(k[5], (batch, m.ngeom, 3), minval=-0.05,
                                                  maxval=0.05) * (rgba[:, :, :3] != 0.5))
  size = jnp.broadcast_to(jnp.asarray(m.geom_size, jnp.float32), (batch, m.ngeom, 3))
  geoms = render.Geoms(xpos=data.geom_xpos, xmat=data.geom_xmat, size=size, rgba=rgba)
  rm = render.build(m, 8, 8)
  cams = jax.vmap(lambda d: render.cameras_from_data(rm, d))(data)
  base = render.as_light(rm)
  ldir = jnp.asarray(base.dir) + jax.random.uniform(k[6], (batch, 3), minval=-0.3, maxval=0.3)
  scale = jax.random.uniform(k[7], (batch, 1), minval=0.85, maxval=1.15)
  light = render.Light(dir=ldir, diffuse=jnp.asarray(base.diffuse) * scale,
                       ambient=jnp.asarray(base.ambient) * scale,
                       headlight=jnp.broadcast_to(jnp.asarray(base.headlight), (batch, 3)),
                       specular=jnp.broadcast_to(jnp.asarray(base.specular), (batch, 3)),
                       headlight_specular=jnp.broadcast_to(jnp.asarray(base.headlight_specular),
                                                           (batch, 3)))
  return jax.block_until_ready((geoms, cams, light))


def bench_one(mj_model, states, height, width, iters, chunk, shadows, hlo_path=None):
  rm = render.build(mj_model, height, width, shadows=shadows)
  fn = jax.jit(lambda g, c, l: render.render_batch(rm, g, c, l, chunk=chunk))
  t0 = time.perf_counter()
  compiled = fn.lower(*states).compile()
  compile_s = time.perf_counter() - t0
  if hlo_path:
    Path(hlo_path).write_text(compiled.as_text())
  jax.block_until_ready(compiled(*states))
  times = []
  for _ in range(iters):
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(*states))
    times.append(time.perf_counter() - t0)
  batch, n_cam = states[1].fovy.shape
  sec = float(np.median(times))
  stats = jax.devices()[0].memory_stats() or {}
  return dict(batch=batch, cameras=n_cam, height=height, width=width, chunk=chunk,
              shadows=shadows, compile_s=compile_s, call_s=sec,
              frames_per_s=batch * n_cam / sec, rays_per_s=batch * n_cam * height * width / sec,
              peak_gib=stats.get("peak_bytes_in_use", 0) / 2**30)


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--batch", type=int, nargs="+", default=[1, 256, 1024])
  p.add_argument("--res", nargs="+", default=["120x160", "240x320"], help="HxW")
  p.add_argument("--iters", type=int, default=10)
  p.add_argument("--chunk", type=int, nargs="+", default=[0],
                 help="environments per lax.map step (0: all); several: each is timed")
  p.add_argument("--shadows", action="store_true")
  p.add_argument("--toy", type=int, default=0)
  p.add_argument("--bowl", type=int, default=0)
  p.add_argument("--hlo", default="", help="write the last config's optimized HLO here")
  p.add_argument("--out", default="", help="JSON results path")
  args = p.parse_args(argv)

  m = scene.bowl_model(args.toy, args.bowl)
  device = jax.devices()[0]
  print(f"device: {device.device_kind} ({jax.default_backend()}), jax {jax.__version__}")
  meta = dict(device=device.device_kind, backend=jax.default_backend(), jax=jax.__version__,
              mujoco=mujoco.__version__, host=platform.node(),
              ngeom_drawn=len(render.build(m, 8, 8).geom_ids))
  rows = []
  for b in args.batch:
    states = random_states(m, b)
    for res in args.res:
      h, w = (int(x) for x in res.lower().split("x"))
      for chunk in args.chunk:
        r = bench_one(m, states, h, w, args.iters, chunk, args.shadows, args.hlo or None)
        rows.append(r)
        print(f"batch {b:5d}  {h:4d}x{w:<4d}  chunk {chunk:4d}  cams {r['cameras']}  "
              f"{r['frames_per_s']:10.1f} frames/s  {r['rays_per_s'] / 1e6:9.1f} Mrays/s  "
              f"call {r['call_s'] * 1e3:8.2f} ms  compile {r['compile_s']:.1f} s", flush=True)
        if args.out:  # after every row, so a run stopped later keeps the rows it reached
          tmp = Path(args.out + ".tmp")
          tmp.write_text(json.dumps(dict(meta=meta, results=rows), indent=2))
          tmp.replace(args.out)
  if args.out:
    print(f"wrote {args.out}")


if __name__ == "__main__":
  main()
