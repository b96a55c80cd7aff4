"""The training loop: stages, batches, the jitted step, logging, checkpoints, resume.

  summary = train(config, workdir)

writes
  workdir/config.json          the resolved config (methods.resolve)
  workdir/metrics.jsonl        one line per log interval: stage, step, interval means, steps/s
  workdir/checkpoints/<stage>/ orbax steps (state + meta); MimicPlay: planner/ then lowlevel/
  workdir/summary.md           what ran, final losses, throughput, where the checkpoints are
  workdir/tensorboard/         only if a SummaryWriter (tensorboardX or torch) is installed

Resume: a stage with a checkpoint continues from its latest step; a finished stage is skipped. The
batch of step i is source.get(i) and the step key fold_in(key(seed), i), so 2 + 2 steps equal 4.
SIGTERM or SIGINT saves the step just taken before the process stops (train/stop_signal.py), so a
stopped run loses no steps.
Metrics of each step stay on device until the next log (or checkpoint) step, then are fetched in one
transfer; a non-finite loss or gradient norm raises NonFiniteLossError naming the first bad step,
before anything from that interval is saved.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import pathlib
import time
from typing import Mapping

import jax
import numpy as np
from tqdm import tqdm

from egomimic_jax.atomic_file import write_json_atomic, write_text_atomic
from egomimic_jax.data import batch_overlay, batch_source, device_overlay, loader
from egomimic_jax.data.schema import HAND, ROBOT
from egomimic_jax.train import checkpoint as ckpt_lib
from egomimic_jax.train import methods, sharding, stop_signal

log = logging.getLogger(__name__)

SYNTHETIC_WARNING = ("data.source=synthetic: training on random batches of the schema's shapes, "
                     "not on recorded episodes; the policy learns nothing about the task")


class NonFiniteLossError(FloatingPointError):
  pass


def make_sources(config, mesh) -> dict:
  """{ROBOT: source, HAND: source} for config.data.source."""
  if config.data.source == "tfds":
    return _dataset_sources(config, mesh)
  if config.data.source != "synthetic":
    raise ValueError(f"data.source={config.data.source!r}: expected 'synthetic' or 'tfds'")
  d = config.data
  out = {}
  for emb, b in ((ROBOT, d.robot_batch), (HAND, d.hand_batch)):
    sharding.local_batch_size(b, mesh)
    out[emb] = batch_source.SyntheticSource(emb, b, tuple(d.head_hw), tuple(d.wrist_hw), d.chunk,
                                            config.seed, jax.process_index(), jax.process_count())
  return out


def _dataset_sources(config, mesh) -> dict:
  """Dataset sources of data.robot_dataset and, when the method trains on human data,
  data.hand_dataset (data_pipelines/build.py --robot / --hand); batches are prefetched onto the
  mesh by the source, the head images of both masked and line-overlaid as data.mask / data.line
  ask, by the loader or in the train step (data.overlay_on). Both datasets' head images must have
  data.head_hw."""
  d = config.data
  visual_mode = batch_overlay.visual_mode(d.mask, d.line)
  overlay_on = device_overlay.resolve_place(d.get("overlay_on", "host"))
  place = functools.partial(sharding.put_batch, mesh=mesh)
  out = {}
  for emb, name, b in ((ROBOT, "robot", d.robot_batch), (HAND, "hand", d.hand_batch)):
    if emb == HAND and not d.hand:
      continue  # no stage reads it (methods.stages)
    path = d[f"{name}_dataset"]
    if not path:
      raise ValueError(f"data.source=tfds: set data.{name}_dataset to a built dataset folder"
                       + ("" if emb == ROBOT else " (or train a method without human data)"))
    sharding.local_batch_size(b, mesh)
    src = functools.partial(loader.DatasetSource, path, emb, b, chunk=d.chunk, seed=config.seed,
                            action_norm=bool(d.action_norm), process_index=jax.process_index(),
                            process_count=jax.process_count(), place=place,
                            visual_mode=visual_mode, overlay_on=overlay_on)
    asked = d.get("loader_processes", 0)
    processes = loader.resolve_processes(asked)
    try:
      src = src(processes=processes)
    except OSError as e:  # "auto" on a host whose /dev/shm cannot hold the batches: threads
      if asked != "auto" or not processes:
        raise
      log.warning("%s: %s; reading with threads", path, e)
      src = src(processes=0)
    hw = [tuple(d.head_hw)] + ([tuple(d.wrist_hw)] if emb == ROBOT else [])
    if [src.head_hw] + ([src.wrist_hw] if emb == ROBOT else []) != hw:
      # The hand dataset has head images only, rectified to a size chosen at build time.
      have = f"head {src.head_hw}" + (f", wrist {src.wrist_hw}" if emb == ROBOT else "")
      raise ValueError(f"{path}: images are {have}; the config asks for "
                       f"data.head_hw={tuple(d.head_hw)}, data.wrist_hw={tuple(d.wrist_hw)}: set "
                       "them to the dataset's sizes"
                       + ("" if emb == ROBOT else " (or rebuild it with --hand_hw)"))
    out[emb] = src
  return out


def _device_batch(source, step: int, mesh):
  """Batch `step` on the mesh; a source that prefetches to device places its own."""
  if hasattr(source, "device_batch"):
    return source.device_batch(step)
  return sharding.put_batch(source.get(step), mesh)


def _last_logged(path: pathlib.Path, stage: str) -> dict:
  """The last metrics record of `stage` in a metrics.jsonl ({} if none), without stage and step."""
  last = {}
  if path.exists():
    for line in path.read_text().splitlines():
      try:
        rec = json.loads(line)
      except json.JSONDecodeError:
        continue  # a line cut by a kill
      if rec.get("stage") == stage:
        last = {k: v for k, v in rec.items() if k not in ("stage", "step")}
  return last


def _json_safe(tree):
  return json.loads(json.dumps(tree, default=lambda x: list(x) if isinstance(x, tuple) else str(x)))


def _drop_cut_last_line(path: pathlib.Path) -> None:
  """A run killed while writing a line leaves it without its newline; appending to it would glue
  the resumed run's first record onto it. Cut the file back to its last whole line."""
  if not path.exists():
    return
  with open(path, "rb+") as f:
    data = f.read()
    if data and not data.endswith(b"\n"):
      f.truncate(data.rfind(b"\n") + 1)


class _Writer:
  """metrics.jsonl (+ TensorBoard if installed), on process 0 only."""

  def __init__(self, workdir: pathlib.Path, tensorboard: bool):
    self.active = jax.process_index() == 0
    self.jsonl = None
    if self.active:
      path = workdir / "metrics.jsonl"
      _drop_cut_last_line(path)
      self.jsonl = open(path, "a")
    self.tb = None
    if self.active and tensorboard:
      try:
        from tensorboardX import SummaryWriter
      except ImportError:
        try:
          from torch.utils.tensorboard import SummaryWriter
        except ImportError:
          SummaryWriter = None
          log.info("TensorBoard: no SummaryWriter installed (tensorboardX or torch); skipped")
      if SummaryWriter is not None:
        self.tb = SummaryWriter(str(workdir / "tensorboard"))

  def write(self, stage: str, step: int, scalars: Mapping[str, float]) -> None:
    if not self.active:
      return
    self.jsonl.write(json.dumps({"stage": stage, "step": step, **scalars}) + "\n")
    self.jsonl.flush()
    if self.tb is not None:
      for k, v in scalars.items():
        self.tb.add_scalar(f"{stage}/{k}", v, step)

  def close(self) -> None:
    if self.jsonl:
      self.jsonl.close()
    if self.tb is not None:
      self.tb.close()


def _check_and_reduce(stage: str, pending: list) -> dict:
  """[(step, device metrics)] -> interval means; raises at the first non-finite loss/grad norm."""
  steps = [s for s, _ in pending]
  host = jax.device_get([m for _, m in pending])
  for s, m in zip(steps, host):
    bad = {k: float(m[k]) for k in ("loss", "grad_norm") if not np.isfinite(m[k])}
    if bad:
      raise NonFiniteLossError(f"{stage}: non-finite {bad} at step {s} (0-based; the update that "
                               f"would make state.step={s + 1}); nothing after the last checkpoint "
                               "was saved")
  return {k: float(np.mean([m[k] for m in host])) for k in host[0]}


def _meta(config, stage: methods.Stage, sources: dict, step: int) -> dict:
  return {"config": _json_safe(config.to_dict()), "stage": stage.name, "step": int(step),
          "norm_stats": {n: sources[e].norm_stats() for e, n in ((ROBOT, "robot"), (HAND, "hand"))
                         if stage.uses_hand or e == ROBOT},
          "data_fingerprints": {n: sources[e].fingerprint() for e, n in ((ROBOT, "robot"),
                                                                         (HAND, "hand"))
                                if stage.uses_hand or e == ROBOT}}


def stage_key(config, stage_index: int) -> jax.Array:
  """The key a stage's train steps draw from (the same on every process)."""
  return jax.random.fold_in(jax.random.key(config.seed), stage_index)


def stage_program(config, stage: methods.Stage, stage_index: int, specs: dict, mesh,
                  planner_variables=None) -> tuple:
  """(program, init_fn, init_fn's args, jitted train step) of one stage as run_stage trains it.

  specs: {ROBOT: spec[, HAND: spec]}, the batches the sources give; planner_variables: the
  trained planner's, for a stage that starts from them (MimicPlay's low level).
  """
  prog = methods.program(config, stage)
  init_fn = methods.make_init_fn(prog, specs)
  init_key = jax.random.fold_in(jax.random.key(config.seed), 1000 + stage_index)
  args = (init_key,) if planner_variables is None else (init_key, planner_variables)
  return prog, init_fn, args, methods.compiled_step(prog, sharding.replicated(mesh))


def abstract_state(init_fn, args: tuple, mesh):
  """The train state init_fn(*args) makes, as shapes replicated on the mesh (no computation)."""
  _, abstract, shardings = sharding.init_program(init_fn, mesh, *args)
  return sharding.with_shardings(abstract, shardings)


def run_stage(config, stage: methods.Stage, stage_index: int, workdir: pathlib.Path, mesh,
              sources: dict, writer: _Writer, planner_variables=None, stop=None) -> dict:
  """Trains one stage to stage.steps (resuming if it has checkpoints) -> its summary dict.
  stop: an Event (stop_signal.requests); once set, the step just taken is logged and saved and
  stop_signal.Stopped raised."""
  _, init_fn, args, step_fn = stage_program(
      config, stage, stage_index, {e: s.spec() for e, s in sources.items()}, mesh,
      planner_variables)
  # Made inside a jit with a replicated output, not device_put: on many hosts the mesh holds
  # devices this process cannot address, and every process computes the same key.
  rng = jax.jit(lambda: stage_key(config, stage_index), out_shardings=sharding.replicated(mesh))()
  ckpt = ckpt_lib.Checkpointer(workdir / "checkpoints" / stage.name, config.train.keep_checkpoints,
                               config.train.async_checkpoints)
  start = ckpt.latest_step()
  if start is None:
    state, abstract = sharding.init_replicated(init_fn, mesh, *args)
    start = 0
  else:
    abstract = abstract_state(init_fn, args, mesh)
    state, _ = ckpt.restore(abstract, start)
    log.info("%s: resumed from %s at step %d", stage.name, ckpt.directory, start)
  robot, hand = sources[ROBOT], (sources[HAND] if stage.uses_hand else None)
  log_every, ckpt_every = config.train.log_every, config.train.checkpoint_every
  n_params = sum(int(np.prod(x.shape)) for x in jax.tree.leaves(abstract.params))
  log.info("%s: %d parameters, steps %d..%d, robot batch %d, hand batch %s", stage.name,
               n_params, start, stage.steps, config.data.robot_batch,
               config.data.hand_batch if hand else "none")

  guard = "disallow" if config.train.transfer_guard else "allow"
  pending, last, t_log, s_log = [], {}, time.perf_counter(), start
  t0, timed_from = None, None
  bar = tqdm(total=stage.steps, initial=start, desc=stage.name, unit="step",
             disable=jax.process_index() != 0, dynamic_ncols=True)
  try:
    for s in range(start, stage.steps):
      rb = _device_batch(robot, s, mesh)
      hb = _device_batch(hand, s, mesh) if hand is not None else None
      with jax.transfer_guard(guard):
        state, metrics = step_fn(state, rb, hb, rng)
      pending.append((s, metrics))
      done = s + 1
      halt = stop is not None and stop.is_set()
      save = done % ckpt_every == 0 or done == stage.steps or halt
      if done % log_every == 0 or save:
        last = _check_and_reduce(stage.name, pending)
        now = time.perf_counter()
        last["steps_per_s"] = (done - s_log) / (now - t_log)
        if t0 is None:  # the first interval holds the compilation; time from its end
          t0, timed_from = now, done
        writer.write(stage.name, done, last)
        bar.set_postfix(loss=f"{last['loss']:.4f}")
        pending, t_log, s_log = [], now, done
      if save:
        ckpt.save(done, state, _meta(config, stage, sources, done))
      bar.update(1)
      if halt:
        raise stop_signal.stopped(stop, f"{stage.name} step {done}")
  finally:
    bar.close()
    ckpt.close()
  if not last and start >= stage.steps:  # finished before this run: its last logged metrics
    last = _last_logged(workdir / "metrics.jsonl", stage.name)
  steady = None
  if t0 is not None and stage.steps > timed_from:
    steady = (stage.steps - timed_from) / (time.perf_counter() - t0)
  return {"stage": stage.name, "steps": stage.steps, "resumed_from": start,
          "final": last, "steps_per_s": steady, "checkpoints": str(ckpt.directory),
          "state": state}


def train(config, workdir, sources: dict | None = None) -> dict:
  """Runs every stage of config.method in workdir -> {'stages': [...], 'config': resolved}.

  sources: {ROBOT: BatchSource, HAND: BatchSource} to train on instead of config.data.source.
  """
  sharding.maybe_initialize_distributed(config.train.distributed)
  config = methods.resolve(config)
  workdir = pathlib.Path(workdir)
  workdir.mkdir(parents=True, exist_ok=True)
  mesh = sharding.make_mesh()
  owned = sources is None  # sources made here are closed here (worker processes, shared memory)
  if owned:
    sources = make_sources(config, mesh)
    if config.data.source == "synthetic":
      log.warning(SYNTHETIC_WARNING)
  if jax.process_index() == 0:
    write_json_atomic(workdir / "config.json", _json_safe(config.to_dict()), indent=2)
  log.info("method %s on %d %s device(s), mesh %s, compute dtype %s", config.method,
               jax.device_count(), jax.default_backend(), dict(mesh.shape), config.model.dtype)
  writer = _Writer(workdir, config.train.tensorboard)
  results, planner_variables, t_start = [], None, time.perf_counter()
  # SIGTERM/SIGINT: save the step just taken, then stop (one process only: stop_signal)
  with stop_signal.requests(enabled=jax.process_count() == 1) as stop:
    try:
      for i, stage in enumerate(methods.stages(config)):
        r = run_stage(config, stage, i, workdir, mesh, sources, writer, planner_variables, stop)
        if stage.name == "planner":
          planner_variables = r["state"].variables()
        results.append(r)
    finally:
      writer.close()
      for src in sources.values() if owned else ():
        if hasattr(src, "close"):
          src.close()
  wall = time.perf_counter() - t_start
  if jax.process_index() == 0:
    write_text_atomic(workdir / "summary.md", _summary_md(config, results, wall))
  return {"stages": results, "config": config, "wall_s": wall}


def _summary_md(config, results, wall_s: float) -> str:
  lines = [f"# {config.method} on {config.task}", "",
           f"- data source: {config.data.source}"
           + (f" ({SYNTHETIC_WARNING})" if config.data.source == "synthetic" else ""),
           f"- data flags: hand={config.data.hand} mask={config.data.mask} "
           f"line={config.data.line} action_norm={config.data.action_norm}",
           f"- devices: {jax.device_count()} x {jax.default_backend()}, compute dtype "
           f"{config.model.dtype}", f"- wall time: {wall_s:.1f} s", "",
           "| stage | steps | resumed from | final loss | steps/s (after compile) | checkpoints |",
           "|---|---|---|---|---|---|"]
  for r in results:
    loss = r["final"].get("loss", math.nan)
    sps = f"{r['steps_per_s']:.2f}" if r["steps_per_s"] else "-"
    lines.append(f"| {r['stage']} | {r['steps']} | {r['resumed_from']} | {loss:.4f} | {sps} | "
                 f"`{r['checkpoints']}` |")
  return "\n".join(lines) + "\n"
