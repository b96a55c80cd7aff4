"""Devices and data placement: one mesh, a data-parallel batch axis, replicated parameters.

One code path for 1 CPU, 1 GPU, 8 GPUs and many hosts: the mesh spans `jax.devices()` (all
processes' devices) on the 'data' axis; batches are split along their leading axis over it, and the
train state is replicated, so XLA inserts the gradient all-reduce. Each process supplies only its
own slice of the global batch (`put_batch` -> `jax.make_array_from_process_local_data`).

  mesh = make_mesh()
  state = init_replicated(init_fn, mesh, key)     # eval_shape first, then jit with out_shardings
  batch = put_batch(source.get(step), mesh)       # (B_local, ...) numpy -> (B_global, ...) Array
"""

from __future__ import annotations

import logging
import os

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

DATA_AXIS = "data"


def _env_int(name: str) -> int | None:
  value = os.environ.get(name)
  if value is None or value == "":
    return None
  try:
    return int(value)
  except ValueError:
    raise ValueError(f"environment variable {name}={value!r}: expected an integer") from None


def maybe_initialize_distributed(enabled: bool | str = "auto") -> bool:
  """`jax.distributed.initialize()` for multi-host runs; True if it ran.

  enabled=True always initializes; "auto" initializes only when JAX_COORDINATOR_ADDRESS is set;
  False never. The coordinator address and process ids come from JAX_COORDINATOR_ADDRESS,
  JAX_NUM_PROCESSES and JAX_PROCESS_ID where they are set (a hand launch: the same command on
  every host, each with its own JAX_PROCESS_ID), else from the cluster's environment (SLURM, Open
  MPI, Kubernetes, Cloud TPU), which jax detects. Must run before anything touches a device;
  a second call in an initialized process does nothing and returns True.
  """
  address = os.environ.get("JAX_COORDINATOR_ADDRESS") or None
  if enabled == "auto":
    enabled = bool(address)
  if not enabled:
    return False
  if jax.distributed.is_initialized():
    return True
  num_processes, process_id = _env_int("JAX_NUM_PROCESSES"), _env_int("JAX_PROCESS_ID")
  if address and (num_processes is None) != (process_id is None):
    raise ValueError("JAX_NUM_PROCESSES and JAX_PROCESS_ID: set both (a hand launch) or neither "
                     f"(a detected cluster); found JAX_NUM_PROCESSES={num_processes}, "
                     f"JAX_PROCESS_ID={process_id}")
  jax.distributed.initialize(address, num_processes=num_processes, process_id=process_id)
  logging.info("jax.distributed: process %d of %d, %d global devices", jax.process_index(),
               jax.process_count(), jax.device_count())
  return True


def make_mesh(devices=None) -> Mesh:
  """A 1-D mesh over every device (default: all processes' devices) on the 'data' axis."""
  devices = jax.devices() if devices is None else devices
  return Mesh(np.asarray(devices), (DATA_AXIS,))


def data_sharding(mesh: Mesh) -> NamedSharding:
  return NamedSharding(mesh, P(DATA_AXIS))


def replicated(mesh: Mesh) -> NamedSharding:
  return NamedSharding(mesh, P())


def local_batch_size(global_batch: int, mesh: Mesh) -> int:
  """This process's share of a global batch; raises unless it splits evenly over the devices."""
  n = mesh.devices.size
  if global_batch % n:
    raise ValueError(f"global batch {global_batch} does not split over {n} devices on the "
                     f"'{DATA_AXIS}' axis: use a multiple of {n}")
  return global_batch // jax.process_count()


def put_batch(batch, mesh: Mesh):
  """Process-local numpy batch (B_local, ...) -> global jax.Arrays (B_local * processes, ...)."""
  if batch is None:
    return None
  sharding = data_sharding(mesh)
  return jax.tree.map(lambda x: jax.make_array_from_process_local_data(sharding, np.asarray(x)),
                      batch)


def init_replicated(init_fn, mesh: Mesh, *args):
  """Runs `init_fn(*args)` once, directly into replicated device buffers.

  Shapes first (`jax.eval_shape`: no FLOPs, no memory), then a jit whose out_shardings place every
  leaf, so a large model is never materialized on one device and then copied.
  -> (state, abstract state with shardings)
  """
  jitted, abstract, shardings = init_program(init_fn, mesh, *args)
  state = jitted(*args)
  return state, with_shardings(abstract, shardings)


def init_program(init_fn, mesh: Mesh, *args):
  """-> (the jit init_replicated runs, the abstract state, its replicated shardings): also what
  train/precompile.py compiles ahead, so a new run's initialization is a cache hit too."""
  abstract = jax.eval_shape(init_fn, *args)
  shardings = jax.tree.map(lambda _: replicated(mesh), abstract)
  return jax.jit(init_fn, out_shardings=shardings), abstract, shardings


def with_shardings(abstract, shardings):
  """ShapeDtypeStructs carrying their target sharding (what orbax restores into)."""
  return jax.tree.map(lambda a, s: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=s), abstract,
                      shardings)
