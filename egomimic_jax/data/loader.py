"""The dataset BatchSource: per-step random access into a built array_record dataset.

  source = DatasetSource("<data_dir>/robot_dataset/bowl/1.1.0", ROBOT, global_batch=64, seed=0,
                         visual_mode="mask_line",
                         place=functools.partial(sharding.put_batch, mesh=mesh))
  hands = DatasetSource("<data_dir>/hand_dataset/bowl/1.0.0", HAND, global_batch=64, seed=0,
                        visual_mode="mask_line")
  source.get(step)           -> process-local numpy batch (B_local, ...), schema.py's contract
  source.device_batch(step)  -> place(get(step)): the global batch on the mesh's data axis

Order: global sample g = step * B + j (j < B) is record perm(seed, embodiment, epoch)[g mod N] of
the split's N records, epoch = g div N, with perm a numpy permutation seeded by (seed, embodiment,
epoch). So batch i is a pure function of (seed, i) (a resumed run calls get(k) and sees what the
killed run would have seen), every record is seen once per epoch, a batch may straddle two epochs,
and the robot and hand sources shuffle independently. Each process reads only its own slice
[process_index * B_local, (process_index + 1) * B_local) of the global batch.

Either embodiment's dataset: a robot batch has the head and wrist images and joint actions, a hand
batch the head image, proprio (6,) and pose actions only (schema.py). Both carry masks/head and
line/ (the visual modes below); other fields beyond the batch (timestamps, ids) are not read here.
The dataset must be of the embodiment asked for (its statistics name it), or the source raises.

The dataset's records hold unnormalized arrays; batches come out normalized with the statistics
stored beside the dataset (norm_stats.json, train split only), mode "no_action_norm" for the
ablation. Chunks are stored with 100 steps; a smaller `chunk` keeps the same horizon: its step k is
stored step floor(100 k / chunk).

Visual modes (masking.VISUAL_MODES, the methods' data.mask / data.line): the head images of either
embodiment come out masked black and/or with the red line drawn, from the masks and lines stored
with each record (batch_overlay.py, numpy in the prefetch worker). "no_line_no_mask" returns the
stored images and leaves the masks undecoded. With overlay_on="device" the loader does not draw:
the batch carries the stored head images and, under "overlay", the masks and lines, and the train
step draws them (device_overlay.py: one thread reads about 1.2x the samples).

Prefetch: background threads read, decode, normalize and (device_batch) place the next batches
while the current step trains, `workers` batches at once (default: one per core, at most 8), each
whole batch in one thread; at least `workers` batches are kept ahead. Reading the records (zlib
inflate of the images, parsing, the overlay) is the cost; the inflate and most numpy work run
outside the GIL, the parsing does not, so threads gain less than their count. Records are parsed
by record_decoder.py, only the fields a batch reads, with far less Python than TFDS's generic
decoder (which stays the fallback for a dataset with fields of other kinds).

Processes (`processes=N`): the reading happens in N worker processes instead, each with its own
reader of the dataset and its own GIL; the background threads then only wait for them and place
the batches. Meant for hosts with many cores, where threads scale poorly (on the GPU machine's
16-core host 8 threads read 1.6x what one does, 8 processes 3.4x what 8 threads do:
docs/PERFORMANCE.md, "Robot dataset loader"); on 2 cores the two read alike. A config's "auto"
picks their number (auto_processes). The workers are started with `spawn` (the parent may hold
JAX's threads, which `fork` must not copy), each opening the dataset once, a few seconds; a batch
comes back through a block of shared memory the parent hands out and copies from
(`_SharedSlots`: pickling 22 MB batches cost more than reading them). The batches are the same
either way (each is a pure function of its step). A worker ends when the process it reads for is
gone, however that one ended (egomimic_jax/parent_watch.py).

The dataset folder is what data_pipelines/build.py writes; it is opened with TFDS's generic
reader (`tfds.builder_from_directory`), no TensorFlow and no import of data_pipelines.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import functools
import hashlib
import json
import multiprocessing
import os
import pathlib
import threading

import jax
import numpy as np
import tensorflow_datasets as tfds

from egomimic_jax import parent_watch
from egomimic_jax.data import batch_overlay, device_overlay, masking, record_decoder, schema
from egomimic_jax.data.normalization import NormStats, normalize

NORM_STATS = "norm_stats.json"
# Trainings sharing this host's cores (set for its children by a trainer of several runs at once):
# the `"auto"` worker-process count divides the cores among them (auto_processes).
RUNS_ON_HOST_ENV = "EGOMIMIC_RUNS_ON_HOST"
AUTO_MIN_CORES = 8  # below this many cores, "auto" reads with threads (processes match them)
# What a batch of each embodiment reads from a record (schema.py).
_BATCH_KEYS = {schema.ROBOT: ("proprio", "pose_actions", "pose_mask", "joint_actions", "joint_mask"),
               schema.HAND: ("proprio", "pose_actions", "pose_mask")}
_CAMERAS = {schema.ROBOT: ("head",) + schema.WRIST_CAMERAS, schema.HAND: ("head",)}


def auto_processes(cores: int, runs_on_host: int = 1) -> int:
  """Worker processes per dataset source for `"auto"`: a quarter of the cores a run gets (each
  run reads two sources, and the processes share the cores with the training), at least 1, at
  most 8; 0 (threads) on hosts of fewer than AUTO_MIN_CORES cores (docs/PERFORMANCE.md, "Robot
  dataset loader": on a 16-core host 4 processes read 2,741 sim-default samples/s, 8 threads
  1,501). One process reads about what the threads do for one source, but the threads share the
  training's GIL with the other source's threads and with the step's dispatch. Three runs at
  once on that host (16 // 12 = 1 process each) made 19.4, 18.4 and 9.9 steps/s (ACT, EgoMimic
  w/o human, EgoMimic; bowl.py:quick, one H200, 2026-12-25), as with threads (17.5, 17.5, 9.6):
  EgoMimic's lower rate is its step's share of the card, not its two sources."""
  if cores < AUTO_MIN_CORES:
    return 0
  return max(1, min(8, cores // (4 * max(1, runs_on_host))))


def resolve_processes(value, cores: int | None = None, environ=None) -> int:
  """A config's data.loader_processes (a whole number, also as a str, or "auto": auto_processes of
  this host's cores and RUNS_ON_HOST_ENV) -> the worker-process count."""
  if value == "auto":
    environ = os.environ if environ is None else environ
    cores = (os.cpu_count() or 1) if cores is None else cores
    try:
      runs = int(environ.get(RUNS_ON_HOST_ENV, "1"))
    except ValueError:
      raise ValueError(f"{RUNS_ON_HOST_ENV}={environ[RUNS_ON_HOST_ENV]!r}: expected a whole "
                       "number of trainings on this host") from None
    return auto_processes(cores, runs)
  if isinstance(value, str) and value.isdigit():  # a str field overridden from the command line
    value = int(value)
  if isinstance(value, bool) or not isinstance(value, int) or value < 0:
    raise ValueError(f"data.loader_processes={value!r}: expected 'auto' or a whole number >= 0")
  return value


def permutation(n: int, seed: int, embodiment: int, epoch: int) -> np.ndarray:
  """(n,) int64 record order of one epoch: a pure function of its arguments."""
  return np.random.default_rng([seed, embodiment, epoch]).permutation(n)


def sample_indices(n: int, seed: int, embodiment: int, start: int, count: int) -> np.ndarray:
  """Record indices of global samples start .. start + count - 1 (see the module docstring)."""
  g = np.arange(start, start + count, dtype=np.int64)
  epochs, pos = np.divmod(g, n)
  out = np.empty(count, np.int64)
  for e in np.unique(epochs):
    sel = epochs == e
    out[sel] = _cached_permutation(n, seed, embodiment, int(e))[pos[sel]]
  return out


@functools.lru_cache(maxsize=4)
def _cached_permutation(n, seed, embodiment, epoch):
  return permutation(n, seed, embodiment, epoch)


class _Prefetcher:
  """Computes fn(step) for the requested step and the next `depth` ones in `workers` background
  threads.

  Steps are asked for in increasing order in training; a jump (resume, evaluation) just discards
  what was prefetched. Results are the same with or without prefetching: fn is pure.
  """

  def __init__(self, fn, depth: int, workers: int = 1):
    self.fn, self.depth = fn, depth
    self.pool = concurrent.futures.ThreadPoolExecutor(max(workers, 1),
                                                      thread_name_prefix="batch-prefetch")
    self.pending: dict[int, concurrent.futures.Future] = {}
    self.lock = threading.Lock()

  def __call__(self, step: int):
    if self.depth <= 0:
      return self.fn(step)
    with self.lock:
      for s in [s for s in self.pending if s < step or s > step + self.depth]:
        self.pending.pop(s).cancel()
      for s in range(step, step + self.depth + 1):
        if s not in self.pending:
          self.pending[s] = self.pool.submit(self.fn, s)
      future = self.pending.pop(step)
    return future.result()

  def close(self):
    with self.lock:
      for f in self.pending.values():
        f.cancel()
      self.pending.clear()
    self.pool.shutdown(wait=True)


def _check_embodiment(dataset_dir, embodiment: int, stats: NormStats, record: dict) -> None:
  """Raises ValueError when a dataset is not of `embodiment` (schema.ROBOT or HAND)."""
  if embodiment not in schema.EMBODIMENT_NAMES:
    raise ValueError(f"embodiment {embodiment!r}: expected schema.ROBOT or schema.HAND")
  name = schema.EMBODIMENT_NAMES[embodiment]
  if stats.embodiment != name:
    raise ValueError(f"{dataset_dir / NORM_STATS}: statistics of a {stats.embodiment!r} dataset; "
                     f"expected {name!r} for embodiment={embodiment}")
  missing = [f"images/{c}" for c in _CAMERAS[embodiment] if c not in record["images"]]
  missing += [k for k in _BATCH_KEYS[embodiment] if k not in record]
  if missing:
    raise ValueError(f"{dataset_dir}: records lack {missing}; expected a {name} dataset")
  proprio = schema.ROBOT_PROPRIO if embodiment == schema.ROBOT else schema.HAND_PROPRIO
  if record["proprio"].shape != (proprio,):
    raise ValueError(f"{dataset_dir}: proprio {record['proprio'].shape}; expected ({proprio},) "
                     f"for a {name} dataset")


class DatasetSource:
  """BatchSource (batch_source.py) over one split of a built dataset (module docstring).

  Args:
    dataset_dir: the dataset's version folder (dataset_info.json, shards, norm_stats.json).
    embodiment: schema.ROBOT or schema.HAND (it seeds the shuffle and fills `embodiment`).
    global_batch: B over all processes; each process returns B / process_count rows.
    chunk: action-chunk length of the batches (<= the stored 100).
    action_norm: False leaves the actions unnormalized (the ablation; proprio stays normalized).
    place: host batch -> device batch for device_batch, e.g. train/sharding.put_batch on the mesh
      (passed in: data/ does not depend on train/); None: device_batch unavailable.
    prefetch: batches read ahead in the background (0: none; else at least `workers`).
    workers: threads reading batches (0: one per core, at most 8; with `processes`, that many).
    processes: worker processes reading batches (0: none, the threads read; module docstring).
    visual_mode: a masking.VISUAL_MODES name, applied to images/head (module docstring); a mode
      whose fields the dataset lacks raises ValueError.
    overlay_on: "host" draws the visual mode here; "device" leaves the head images as stored and
      adds the fields to draw from under "overlay", for the train step (device_overlay.py).
  """

  def __init__(self, dataset_dir, embodiment: int, global_batch: int, *, split: str = "train",
               chunk: int = schema.CHUNK, seed: int = 0, action_norm: bool = True,
               process_index: int = 0, process_count: int = 1, place=None, prefetch: int = 2,
               visual_mode: str = "no_line_no_mask", workers: int = 0, processes: int = 0,
               overlay_on: str = "host"):
    self._args = dict(dataset_dir=str(dataset_dir), embodiment=embodiment,
                      global_batch=global_batch, split=split, chunk=chunk, seed=seed,
                      action_norm=action_norm, process_index=process_index,
                      process_count=process_count, visual_mode=visual_mode, overlay_on=overlay_on)
    if overlay_on not in device_overlay.PLACES:
      raise ValueError(f"overlay_on={overlay_on!r}: expected one of {device_overlay.PLACES}")
    self.overlay_on = overlay_on
    self.dataset_dir = pathlib.Path(dataset_dir)
    self.embodiment, self.global_batch, self.split = embodiment, global_batch, split
    self.chunk, self.seed = chunk, seed
    self.process_index, self.process_count, self.place = process_index, process_count, place
    if global_batch % process_count:
      raise ValueError(f"batch {global_batch} does not split over {process_count} processes")
    if not 1 <= chunk <= schema.CHUNK:
      raise ValueError(f"chunk {chunk}: expected 1 .. the stored {schema.CHUNK} steps")
    self.local_batch = global_batch // process_count
    info = self.dataset_dir / "dataset_info.json"
    if not info.is_file():
      raise FileNotFoundError(f"{info}: expected a built dataset folder (data_pipelines.build)")
    builder = tfds.builder_from_directory(str(self.dataset_dir))
    self.visual_mode = visual_mode
    decoders = batch_overlay.dataset_decoders(builder.info.features, visual_mode, self.dataset_dir)
    self.data = builder.as_data_source(split, decoders=decoders)
    self.num_records = len(self.data)
    if self.num_records == 0:
      raise ValueError(f"{self.dataset_dir}: split {split!r} has no records")
    stats_path = self.dataset_dir / NORM_STATS
    if not stats_path.is_file():
      raise FileNotFoundError(f"{stats_path}: expected the dataset's normalization statistics")
    self.stats = NormStats.load(stats_path).with_mode("gaussian" if action_norm
                                                      else "no_action_norm")
    first = self.data[0]
    _check_embodiment(self.dataset_dir, embodiment, self.stats, first)
    self.head_hw = tuple(first["images"]["head"].shape[:2])
    self._lines = (int(np.shape(first[batch_overlay.LINE_FIELD[0]][batch_overlay.LINE_FIELD[1]])[0])
                   if batch_overlay.LINE_FIELD in batch_overlay.fields_needed(visual_mode) else 0)
    # A hand batch has no wrist images; its wrist_hw only fills the spec's argument.
    self.wrist_hw = (tuple(first["images"][schema.WRIST_CAMERAS[0]].shape[:2])
                     if embodiment == schema.ROBOT else self.head_hw)
    self._chunk_index = np.arange(chunk) * schema.CHUNK // chunk
    paths = ([f"images/{c}" for c in _CAMERAS[embodiment]] + list(_BATCH_KEYS[embodiment])
             + ["/".join(f) for f in batch_overlay.fields_needed(visual_mode)])
    self._raw = getattr(self.data, "data_source", None)  # array_record's: serialized records
    self._decoder = (record_decoder.RecordDecoder(builder.info.features, paths)
                     if self._raw is not None else None)
    self.processes = int(processes)
    self.workers = int(workers) or (self.processes or min(8, os.cpu_count() or 1))
    depth = max(prefetch, self.workers) if prefetch > 0 else 0
    self._procs = self._slots = None
    if self.processes > 0:
      # Both prefetchers may each hold depth + 1 batches in flight: one slot more never waits.
      self._slots = _SharedSlots(2 * (depth + 1) + 1, self._local_spec())
      self._procs = concurrent.futures.ProcessPoolExecutor(
          self.processes, mp_context=multiprocessing.get_context("spawn"),
          initializer=_open_worker_source, initargs=(self._args, os.getpid()))
    read = self._read if self._procs is None else self._read_in_worker
    self._host = _Prefetcher(read, depth, self.workers)
    self._device = (_Prefetcher(lambda step: self.place(read(step)), depth, self.workers)
                    if place is not None else None)

  def indices(self, step: int) -> np.ndarray:
    """(B_local,) record indices of this process's rows of batch `step`."""
    start = step * self.global_batch + self.process_index * self.local_batch
    return sample_indices(self.num_records, self.seed, self.embodiment, start, self.local_batch)

  def _records(self, indices: list) -> list:
    """Decoded records `indices`: the fields a batch reads (record_decoder.py), else TFDS's."""
    if self._decoder is not None and self._decoder.supports:
      return [self._decoder.decode(r) for r in self._raw.__getitems__(indices)]
    return self.data.__getitems__(indices)

  def _read(self, step: int) -> dict:
    records = self._records(self.indices(step).tolist())
    images = {k: np.stack([r["images"][k] for r in records]) for k in _CAMERAS[self.embodiment]}
    drawn_from = batch_overlay.from_records(records, self.visual_mode)
    if self.overlay_on == "host":
      images["head"] = batch_overlay.overlay_batch(images["head"], *drawn_from, self.visual_mode)
    out = {k: np.stack([r[k] for r in records]) for k in _BATCH_KEYS[self.embodiment]}
    for k in ("pose_actions", "pose_mask", "joint_actions", "joint_mask"):
      if k in out:
        out[k] = out[k][:, self._chunk_index]
    out = normalize(out, self.stats)
    out["images"] = images
    out["embodiment"] = np.full((self.local_batch,), self.embodiment, np.int32)
    if self.overlay_on == "device" and any(a is not None for a in drawn_from):
      out[device_overlay.KEY] = device_overlay.fields(*drawn_from)
    return out

  def _local_spec(self) -> dict:
    """The arrays get(step) returns (with the "overlay" fields where the device draws them)."""
    out = schema.batch_spec(self.embodiment, self.local_batch, self.head_hw, self.wrist_hw,
                            self.chunk)
    draw_mask, draw_line = masking.VISUAL_MODES[self.visual_mode]
    if self.overlay_on == "device" and (draw_mask or draw_line):
      out[device_overlay.KEY] = device_overlay.spec(self.local_batch, self.head_hw, self._lines,
                                                    draw_mask, draw_line)
    return out

  def _read_in_worker(self, step: int) -> dict:
    with self._slots.slot() as name:
      self._procs.submit(_worker_read, step, name, self._slots.layout).result()
      return self._slots.copy_out(name)

  def get(self, step: int) -> dict:
    return self._host(step)

  def device_batch(self, step: int):
    """Batch `step` as global jax.Arrays split over the mesh's data axis, prefetched."""
    if self._device is None:
      raise ValueError("device_batch: the source was made without `place`")
    return self._device(step)

  def spec(self) -> dict:
    """The global batch as the model sees it (schema.py): without the "overlay" fields, which the
    train step draws and drops (device_overlay.apply)."""
    return schema.batch_spec(self.embodiment, self.global_batch, self.head_hw, self.wrist_hw,
                             self.chunk)

  def norm_stats(self) -> dict:
    return self.stats.to_json()

  def fingerprint(self) -> str:
    desc = dict(info=json.loads((self.dataset_dir / "dataset_info.json").read_text()),
                stats=self.norm_stats(), split=self.split, seed=self.seed, chunk=self.chunk,
                embodiment=self.embodiment, batch=self.global_batch, visual_mode=self.visual_mode)
    return "tfds-" + hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()[:16]

  def close(self):
    self._host.close()
    if self._device is not None:
      self._device.close()
    if self._procs is not None:
      self._procs.shutdown(wait=True, cancel_futures=True)
      self._procs = None
      self._slots.close()


def _shm_free_bytes(path: str = "/dev/shm") -> int | None:
  """Bytes free in the shared-memory file system (None where there is no such folder)."""
  try:
    st = os.statvfs(path)
  except (OSError, AttributeError):
    return None
  return st.f_bavail * st.f_frsize


class _SharedSlots:
  """Shared-memory blocks a worker process writes a batch into (processes=N): the batch's arrays
  cross without pickling, and the parent copies them out (numpy copies outside the GIL) before the
  block is used again. `layout`: the batch's leaves (dict keys sorted) as (dtype, shape, offset)."""

  def __init__(self, count: int, spec: dict):
    from multiprocessing import shared_memory  # noqa: PLC0415
    leaves, self.treedef = jax.tree.flatten(spec)
    self.layout, offset = [], 0
    for leaf in leaves:
      self.layout.append((np.dtype(leaf.dtype).str, tuple(leaf.shape), offset))
      offset += -(-int(np.prod(leaf.shape)) * np.dtype(leaf.dtype).itemsize // 64) * 64
    self.blocks = {}
    free = _shm_free_bytes()
    if free is not None and free < count * offset:  # tmpfs grants the blocks, then a write faults
      raise OSError(f"loader processes: {count} shared-memory blocks of {offset / 2**20:.1f} MiB "
                    f"(one batch each) need {count * offset / 2**20:.0f} MiB; /dev/shm has "
                    f"{free / 2**20:.0f} MiB free: use fewer processes or threads (processes=0)")
    try:
      for _ in range(count):
        shm = shared_memory.SharedMemory(create=True, size=max(offset, 1))
        self.blocks[shm.name] = shm
    except OSError as e:
      self.close()
      raise OSError(f"loader processes: {count} shared-memory blocks of {offset / 2**20:.1f} MiB "
                    f"(one batch each) do not fit in /dev/shm ({e}); use fewer processes or "
                    "threads (processes=0)") from e
    self.free = list(self.blocks)
    self.cond = threading.Condition()

  @contextlib.contextmanager
  def slot(self):
    with self.cond:
      self.cond.wait_for(lambda: self.free)
      name = self.free.pop()
    try:
      yield name
    finally:
      with self.cond:
        self.free.append(name)
        self.cond.notify()

  def copy_out(self, name: str) -> dict:
    buf = self.blocks[name].buf
    leaves = [np.ndarray(shape, np.dtype(dt), buffer=buf, offset=off).copy()
              for dt, shape, off in self.layout]
    return self.treedef.unflatten(leaves)

  def close(self):
    for shm in self.blocks.values():
      shm.close()
      shm.unlink()
    self.blocks = {}


_WORKER_SOURCE: DatasetSource | None = None  # a worker process's own reader (processes=N)
_WORKER_BLOCKS: dict = {}


def _open_worker_source(args: dict, parent_pid: int) -> None:
  """A worker's start: it ends with the process whose loader it serves (parent_watch.py), then
  opens its own source."""
  global _WORKER_SOURCE
  parent_watch.exit_with_parent(parent_pid)
  _WORKER_SOURCE = DatasetSource(**args, prefetch=0, workers=1)


def _worker_read(step: int, name: str, layout) -> None:
  """Batch `step` written into the parent's shared block `name` (_SharedSlots.layout)."""
  if name not in _WORKER_BLOCKS:
    from multiprocessing import shared_memory  # noqa: PLC0415
    # Spawned workers share the parent's resource tracker, so the parent's unlink at close()
    # ends the block's registration for both.
    _WORKER_BLOCKS[name] = shared_memory.SharedMemory(name=name)
  leaves = jax.tree.leaves(_WORKER_SOURCE._read(step))
  if len(leaves) != len(layout):
    raise ValueError(f"{_WORKER_SOURCE.dataset_dir}: batch {step} has {len(leaves)} arrays; "
                     f"expected the spec's {len(layout)}")
  buf = _WORKER_BLOCKS[name].buf
  for leaf, (dt, shape, off) in zip(leaves, layout):
    if leaf.shape != shape or leaf.dtype != np.dtype(dt):
      raise ValueError(f"{_WORKER_SOURCE.dataset_dir}: batch {step} has an array {leaf.dtype} "
                       f"{leaf.shape}; expected {np.dtype(dt)} {shape} (schema.batch_spec)")
    np.ndarray(shape, leaf.dtype, buffer=buf, offset=off)[...] = leaf
