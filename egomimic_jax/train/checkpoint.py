"""Checkpoints: the train state plus everything needed to rebuild the policy without the run.

Each step directory holds two orbax items, written with the `args=` API:
  state  ocp.args.StandardSave(TrainState)   params, optimizer state, constants (frozen BN, planner)
  meta   ocp.args.JsonSave(dict)             the resolved config, the normalization statistics the
                                             data was normalized with, dataset fingerprints, stage
so `load(directory)` alone gives a runnable policy. Saves are asynchronous (training continues while
the previous state is written) and the newest `keep` steps are kept.

Restoring checks the stored tree against the abstract state the current code builds (paths, shapes,
dtypes) before reading any array, and names the first mismatched leaf: a checkpoint from another
model size or method fails with a message, not with a broadcasting error deep inside orbax.
"""

from __future__ import annotations

import pathlib
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

STATE, META = "state", "meta"


class CheckpointMismatchError(ValueError):
  pass


def _handlers():
  return {STATE: ocp.StandardCheckpointHandler(), META: ocp.JsonCheckpointHandler()}


def _key_name(k) -> str:
  for attr in ("key", "name", "idx"):
    if hasattr(k, attr):
      return str(getattr(k, attr))
  return str(k)


def _flat(tree) -> dict[str, Any]:
  """'a/b/0/c' -> leaf; containers (dataclass, namedtuple, dict, list) all name their children.

  Orbax stores dataclasses and namedtuples as dicts and empty nodes as None, so paths, not pytree
  structure, are what can be compared between a stored tree and a freshly built one.
  """
  leaves = jax.tree_util.tree_flatten_with_path(tree, is_leaf=lambda x: x is None)[0]
  return {"/".join(_key_name(k) for k in path): leaf for path, leaf in leaves if leaf is not None}


def check_tree(stored, expected, where: str = "checkpoint") -> None:
  """Raises CheckpointMismatchError naming the first leaf whose path, shape or dtype differ.

  stored: orbax metadata (or arrays); expected: ShapeDtypeStructs (jax.eval_shape of the state).
  """
  s, e = _flat(stored), _flat(expected)
  # The model's own order (step, params, opt_state, ...): a wrong size shows up first as a
  # parameter, not as one of its optimizer moments.
  for path in list(e) + sorted(set(s) - set(e)):
    if path not in s:
      raise CheckpointMismatchError(
          f"{where}: leaf {path!r} expected {_describe(e[path])}; the checkpoint has no such leaf")
    if path not in e:
      raise CheckpointMismatchError(
          f"{where}: leaf {path!r} found {_describe(s[path])} but the model has no such leaf")
    if (tuple(s[path].shape) != tuple(e[path].shape)
        or np.dtype(s[path].dtype) != np.dtype(e[path].dtype)):
      raise CheckpointMismatchError(f"{where}: leaf {path!r} expected {_describe(e[path])}, "
                                    f"found {_describe(s[path])}")


def _describe(x) -> str:
  return f"shape {tuple(x.shape)} dtype {np.dtype(x.dtype).name}"


class Checkpointer:
  """A CheckpointManager over one stage's directory: save(step, state, meta), restore(abstract)."""

  def __init__(self, directory, keep: int = 3, async_save: bool = True):
    self.directory = pathlib.Path(directory).absolute()
    options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True,
                                           enable_async_checkpointing=async_save)
    self.manager = ocp.CheckpointManager(self.directory, options=options, item_handlers=_handlers())

  def latest_step(self) -> int | None:
    return self.manager.latest_step()

  def all_steps(self) -> list[int]:
    return list(self.manager.all_steps())

  def save(self, step: int, state, meta: dict) -> None:
    self.manager.save(int(step), args=ocp.args.Composite(
        **{STATE: ocp.args.StandardSave(state), META: ocp.args.JsonSave(meta)}))

  def meta(self, step: int | None = None) -> dict:
    step = self._step(step)
    args = ocp.args.Composite(**{META: ocp.args.JsonRestore()})
    return self.manager.restore(step, args=args)[META]

  def restore(self, abstract_state, step: int | None = None):
    """-> (state, meta) at `step` (default: latest); abstract leaves may carry shardings."""
    step = self._step(step)
    stored = self.manager.item_metadata(step)[STATE]
    check_tree(getattr(stored, "tree", stored), abstract_state,
               where=f"{self.directory / str(step)}")
    out = self.manager.restore(step, args=ocp.args.Composite(
        **{STATE: ocp.args.StandardRestore(abstract_state), META: ocp.args.JsonRestore()}))
    return out[STATE], out[META]

  def _step(self, step):
    step = self.latest_step() if step is None else step
    if step is None:
      raise FileNotFoundError(f"no checkpoint in {self.directory}")
    return step

  def wait(self) -> None:
    """Blocks until pending async saves are on disk."""
    self.manager.wait_until_finished()

  def close(self) -> None:
    self.manager.wait_until_finished()
    self.manager.close()


def load_policy(directory, step: int | None = None):
  """A stage's checkpoint directory alone -> (module, variables, meta).

  The module is rebuilt from the config inside the checkpoint, the abstract state from the module,
  and the stored arrays are checked against it before they are read. variables is what
  `module.apply` takes; meta['norm_stats'] is what inputs must be normalized with.
  """
  import ml_collections

  ckpt = Checkpointer(directory, async_save=False)
  meta = ckpt.meta(step)
  module, abstract = policy_abstract(ml_collections.ConfigDict(meta["config"]), meta["stage"])
  device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
  abstract = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=device),
                          abstract)
  state, meta = ckpt.restore(abstract, step)
  ckpt.close()
  return module, state.variables(), meta


def policy_abstract(config, stage_name: str):
  """(the module a stage of `config` trains, its abstract TrainState): what a checkpoint of that
  stage holds, as ShapeDtypeStructs."""
  from egomimic_jax.data import schema
  from egomimic_jax.models import mimicplay as mimicplay_lib
  from egomimic_jax.train import methods

  stage = next(s for s in methods.stages(config) if s.name == stage_name)
  prog = methods.program(config, stage)
  d = config.data
  specs = {e: schema.batch_spec(e, 1, tuple(d.head_hw), tuple(d.wrist_hw), d.chunk)
           for e in (schema.ROBOT, schema.HAND)}
  key = jax.random.key(0)
  args = (key,)
  if stage.name == "lowlevel":
    robot = jax.tree.map(lambda s: jax.numpy.zeros(s.shape, s.dtype), specs[schema.ROBOT])
    args += (jax.eval_shape(mimicplay_lib.Planner(prog.planner).init, key, robot),)
  abstract = jax.eval_shape(methods.make_init_fn(prog, specs), *args)
  module, _ = methods.modules(prog)
  return module, abstract
