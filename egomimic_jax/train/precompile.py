"""Compiles a run's train steps ahead of training, into JAX's persistent compilation cache.

  seconds = precompile.train_steps(config)   # {stage name: compile seconds}

A train step of the paper's model compiles for minutes on a GPU (docs/PERFORMANCE.md: 140 to 205 s
for each of four runs compiling at once on an H200). When the persistent cache is on
(JAX_COMPILATION_CACHE_DIR or jax_compilation_cache_dir), a step compiled here is found there by
the training process later, which then loads it in seconds: experiments.sweep compiles its runs'
steps this way while the simulated data are still being collected.

What is compiled is what loop.run_stage calls (loop.stage_program): each stage's initialization
(sharding.init_program, what a run with no checkpoint yet runs first) and its step, lowered
on the abstract state (replicated on the mesh), the batches of schema.batch_spec at the config's
sizes (split over the mesh's data axis) and the run's key, with nothing read from a dataset. The
batches are those the loader makes with data.overlay_on="host" (the default); a run that draws its
overlay on the device feeds other inputs and compiles its own step.
"""

from __future__ import annotations

import time

import jax

from egomimic_jax.data import schema
from egomimic_jax.data.schema import HAND, ROBOT
from egomimic_jax.train import loop, methods, sharding


def _batch_specs(config, mesh) -> dict:
  """{ROBOT: spec[, HAND: spec]}: the global batches a run's sources give (loop.make_sources)."""
  d = config.data
  data = sharding.data_sharding(mesh)
  out = {}
  for emb, b in ((ROBOT, d.robot_batch), (HAND, d.hand_batch)):
    if emb == HAND and not d.hand:
      continue
    spec = schema.batch_spec(emb, b, tuple(d.head_hw), tuple(d.wrist_hw), d.chunk)
    out[emb] = jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=data), spec)
  return out


def train_steps(config, mesh=None) -> dict:
  """Compiles every stage's train step of `config` (its method resolved) -> {stage: seconds}."""
  config = methods.resolve(config)
  mesh = sharding.make_mesh() if mesh is None else mesh
  rep = sharding.replicated(mesh)
  specs = _batch_specs(config, mesh)
  out, planner_variables = {}, None
  for i, stage in enumerate(methods.stages(config)):
    t = time.perf_counter()
    _, init_fn, args, step_fn = loop.stage_program(config, stage, i, specs, mesh,
                                                   planner_variables)
    init, abstract, shardings = sharding.init_program(init_fn, mesh, *args)
    init.lower(*args).compile()  # a new run's initialization
    state = sharding.with_shardings(abstract, shardings)
    rng = jax.eval_shape(lambda i=i: loop.stage_key(config, i))
    rng = jax.ShapeDtypeStruct(rng.shape, rng.dtype, sharding=rep)
    step_fn.lower(state, specs[ROBOT], specs[HAND] if stage.uses_hand else None, rng).compile()
    out[stage.name] = time.perf_counter() - t
    if stage.name == "planner":
      planner_variables = state.variables()
  return out
