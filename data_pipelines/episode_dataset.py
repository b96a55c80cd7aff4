"""What the robot and the hand TFDS builders share: episode ids, splits, features, the skip loop.

Both datasets (robot_dataset.py, hand_dataset.py) hold one record per observation step, read from a
folder of raw episodes given as TFDS's manual_dir. An `EpisodeBuilder` subclass says how to list the
episodes of a folder (`episode_paths`) and how to turn one into records (`read_episode`, raising
RecordingError on a bad one); this class does the rest:

  ids      `episode_id(name)`: a stable int63 from the episode's name (not its folder);
  splits   `validation` when that id falls in the lowest `val_fraction` of the range, else `train`:
           adding episodes never moves old ones; an empty split is not written;
  skips    an episode that raises RecordingError is left out and listed in `builder.report`
           (file, field, error), the others are written;
  stats    the train split's unnormalized fields accumulate in `builder.train_stats`;
  spills   a split over TFDS's in-memory shuffle buffer goes to disk without TensorFlow
           (tfds_spill.py);
  report   counts summed over episodes (`EpisodeRecords.counts`), zlib bytes of the stored images
           (`image_bytes`, per camera or mask) and one entry per episode (`info`);
  resume   with `episode_cache=DIR`, each episode's records are kept in DIR as they are read
           (a pickle, written under a temporary name and renamed) and read back by a later
           build instead of the episode, when the episode's files, the folder's other files and
           the build's settings are what they were (`episode_key`, `folder_key`): reading the
           episodes is about 90% of a build, so a cut build picks up where it stopped;
  readers  with `readers` > 1, episodes are read that many at a time in worker processes, ahead of
           the records' writing (in order: the dataset is the same), each worker compressing in
           its own threads; `auto_readers` picks how many from the host's cores and the builds
           sharing them (one on hosts under 8 cores, where a worker's start is most of an episode).

data_pipelines/build.py turns the report into build_report.json (bytes per frame and on disk) and
saves the statistics beside the dataset.
"""

from __future__ import annotations

import abc
import collections
import concurrent.futures
import dataclasses
import hashlib
import inspect
import json
import multiprocessing
import os
import pathlib
import pickle
import zlib

import numpy as np
import tensorflow_datasets as tfds
from etils import epath

from data_pipelines import tfds_spill
from data_pipelines.errors import RecordingError
from egomimic_jax import parent_watch
from egomimic_jax.data.normalization import StatsAccumulator

DEFAULT_VAL_FRACTION = 0.1
MAX_READERS = 8
CACHE_VERSION = 1  # of what read_episode returns: a change to any builder's records bumps it
SPLITS = ("train", "validation")
# The tasks, one builder config each in both datasets: name -> description.
TASKS = {
    "bowl": "Continuous Object-in-Bowl: put the toy in the bowl, pour it out, repeat.",
    "laundry": "Laundry: fold a t-shirt (right sleeve, left sleeve, then in half).",
    "groceries": "Groceries: open the bag by its handle and pack three chip packs into it.",
}


def episode_id(path) -> int:
  """Stable int63 id of an episode from its file or recording name (not its folder: moving a
  collection keeps ids and splits)."""
  digest = hashlib.sha256(pathlib.Path(path).name.encode()).digest()
  return int.from_bytes(digest[:8], "little") >> 1


def split_of(path, val_fraction: float = DEFAULT_VAL_FRACTION) -> str:
  return "validation" if episode_id(path) / 2.0 ** 63 < val_fraction else "train"


def zlib_image(channels: int | None = 3) -> tfds.features.Tensor:
  """(H, W, channels) uint8, or (H, W) for channels=None, zlib-compressed, any size per record."""
  shape = (None, None) if channels is None else (None, None, channels)
  return tfds.features.Tensor(shape=shape, dtype=np.uint8, encoding="zlib")


@dataclasses.dataclass(frozen=True)
class Compressed:
  """A uint8 image compressed ahead of TFDS: `value` is what a `zlib_image` feature stores for it
  (zlib.compress of the array's C-order bytes at zlib's default level, as TFDS's own encoding
  does), `shape` its shape. Builders compress in threads (zlib lets go of the GIL) and each
  distinct frame once, and read the report's byte counts off `value`."""
  value: bytes
  shape: tuple

  @property
  def nbytes(self) -> int:
    return len(self.value)


def compress(array: np.ndarray) -> Compressed:
  """(H, W[, C]) uint8 -> Compressed (the bytes TFDS would store for it)."""
  a = np.asarray(array)
  if a.dtype != np.uint8:
    raise TypeError(f"compress: {a.dtype} array; expected uint8 (a zlib_image feature)")
  return Compressed(zlib.compress(a.tobytes()), tuple(int(n) for n in a.shape))


def compress_all(arrays, pool=None, ahead: int = 64) -> list[Compressed]:
  """compress over `arrays` (an iterable of arrays, or of callables returning one), in order, in
  `pool` (a concurrent.futures executor) when given, with at most `ahead` items in flight: a long
  recording's frames are decoded as they are compressed, not all held at once."""
  fn = lambda a: compress(a() if callable(a) else a)  # noqa: E731
  if pool is None:
    return [fn(a) for a in arrays]
  done, pending = [], collections.deque()
  for a in arrays:
    pending.append(pool.submit(fn, a))
    if len(pending) >= ahead:
      done.append(pending.popleft().result())
  return done + [f.result() for f in pending]


def accept_compressed(features: tfds.features.FeaturesDict) -> tfds.features.FeaturesDict:
  """Lets every zlib uint8 Tensor feature in `features` (nested too) take a Compressed in place
  of its array and store its bytes as they are; arrays are encoded as before. The features'
  classes, hence the dataset's features.json and its records, stay TFDS's own: a reader needs
  nothing of this module."""
  for feature in features.values():
    if isinstance(feature, tfds.features.FeaturesDict):
      accept_compressed(feature)
    elif (isinstance(feature, tfds.features.Tensor) and feature.np_dtype == np.uint8
          and getattr(feature, "_encoding", None) == tfds.features.Encoding.ZLIB):
      feature.encode_example = _passing_compressed(feature)
  return features


def _passing_compressed(feature: tfds.features.Tensor):
  encode = feature.encode_example

  def encode_example(example):
    if not isinstance(example, Compressed):
      return encode(example)
    tfds.core.utils.assert_shape_match(example.shape, feature.shape)
    return {"value": example.value, "shape": example.shape}

  return encode_example


def overlay_features() -> dict:
  """The fields the visual modes of both embodiments read (masking.VISUAL_MODES; the loader draws
  them, egomimic_jax/data/batch_overlay.py):

    masks/head   (H, W) uint8 zlib      1 where the arms (robot) or hands and forearms (human) are
    line/head    (2, 2, 2) float32      per arm/hand (left, right) the red line's two endpoints
                                        (u, v) in pixels of images/head
    line/valid   (2,) bool              whether that arm's/hand's line is drawn
  """
  return {"masks": {"head": zlib_image(None)},
          "line": {"head": tfds.features.Tensor(shape=(2, 2, 2), dtype=np.float32),
                   "valid": tfds.features.Tensor(shape=(2,), dtype=np.bool_)}}


def _file_stats(path: pathlib.Path, base: pathlib.Path) -> list:
  """[(name relative to base, bytes, mtime ns)] of a file, or of every file under a folder
  (links followed: a symlinked subset of a collection keys like the collection)."""
  files = sorted(q for q in path.rglob("*") if q.is_file()) if path.is_dir() else [path]
  out = []
  for q in files:
    st = q.stat()
    out.append((str(q.relative_to(base)), st.st_size, st.st_mtime_ns))
  return out


def folder_key(root, others, settings: dict) -> dict:
  """What every episode's cache key of one build shares: the folder's other files (`others`: a
  rig calibration, the collection's settings; their sizes and times, read once), `settings`
  (the builder, its version and config, the build's options) and CACHE_VERSION."""
  root = pathlib.Path(root)
  return dict(version=CACHE_VERSION, settings=settings,
              others=[s for o in sorted(others) for s in _file_stats(pathlib.Path(o), root)])


def episode_key(path, root, shared: dict) -> str:
  """The cache key of an episode's records: a sha256 over the episode's files and `shared`
  (folder_key)."""
  material = dict(shared, episode=_file_stats(pathlib.Path(path), pathlib.Path(root)))
  text = json.dumps(material, sort_keys=True, default=str)
  return hashlib.sha256(text.encode()).hexdigest()[:24]


@dataclasses.dataclass
class EpisodeRecords:
  """The records of one episode and what the build report and statistics take from it.

  examples: [(key, record)] in step order. stats_fields: unnormalized (N, ...) arrays for
  `StatsAccumulator.add_batch` (normalization.MASK_KEYS layout). counts: int counters summed into
  the report (e.g. dropped steps). image_bytes: stored zlib bytes of the episode's images per name,
  summed over its records (build.py divides by the records). info: the episode's report entry.
  """
  path: pathlib.Path
  examples: list
  stats_fields: dict
  counts: dict = dataclasses.field(default_factory=dict)
  image_bytes: dict = dataclasses.field(default_factory=dict)
  info: dict = dataclasses.field(default_factory=dict)


def auto_readers(builds: int = 1, cores: int | None = None) -> int:
  """Worker processes reading one build's episodes when `builds` builds share the host: one on
  hosts under 8 cores (a worker's start, its imports, costs about an episode's read there), else
  the build's share of the cores less one (its own process writes the records), 1 to
  MAX_READERS."""
  cores = (os.cpu_count() or 1) if cores is None else int(cores)
  if cores < 8:
    return 1
  return max(1, min(MAX_READERS, cores // max(1, int(builds)) - 1))


def write_kept(ep: EpisodeRecords, kept: pathlib.Path) -> None:
  """Pickles `ep` to `kept` under a temporary name, then renames it (never a torn final file)."""
  kept.parent.mkdir(parents=True, exist_ok=True)
  tmp = kept.with_name(f"{kept.name}.tmp-{os.getpid()}")
  with open(tmp, "wb") as f:
    pickle.dump(ep, f, protocol=pickle.HIGHEST_PROTOCOL)
  os.replace(tmp, kept)


def read_kept(kept: pathlib.Path) -> EpisodeRecords | None:
  """A kept episode's records, or None when there is none or it is torn or foreign."""
  if not kept.is_file():
    return None
  try:
    with open(kept, "rb") as f:
      ep = pickle.load(f)
  except Exception:  # noqa: BLE001 (a torn or foreign file: the episode is read again)
    return None
  return ep if isinstance(ep, EpisodeRecords) else None


_reader_pool = None  # a reading worker's compressing threads (_start_reader)


def _start_reader(parent_pid: int, threads: int) -> None:
  """A reading worker's initializer: it ends with its build (parent_watch), compresses in
  `threads` threads (none when 1) and takes GPU memory as it needs it (the robot's masks are
  one jitted call per episode: robot_masks.py), not JAX's default three quarters of the card."""
  global _reader_pool
  parent_watch.exit_with_parent(parent_pid)
  os.environ["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"  # before the worker's first JAX call
  if threads > 1:
    _reader_pool = concurrent.futures.ThreadPoolExecutor(threads, thread_name_prefix="compress")


def _read_in_reader(read, args: tuple, path: pathlib.Path, kept: pathlib.Path | None):
  """In a reading worker: read(path, *args, pool=...) -> its records, or None once they are
  kept in `kept` (the build loads them from there). A RecordingError reaches the build."""
  ep = read(path, *args, pool=_reader_pool)
  if kept is None:
    return ep
  write_kept(ep, kept)
  return None


class EpisodeBuilder(tfds.core.GeneratorBasedBuilder, skip_registration=True):
  """A per-step dataset over a folder of episodes (module docstring). Subclasses set EMBODIMENT
  (normalization statistics' name), UNIT (what an episode is called in progress bars), EPISODES,
  DESCRIPTION and implement `record_features`, `episode_paths` and `read_episode`."""

  EMBODIMENT = ""
  UNIT = "episode"
  EPISODES = "episodes"  # what `episode_paths` looks for, for the error on an empty folder
  DESCRIPTION = ""

  @tfds.core.utils.classproperty
  @classmethod
  def code_path(cls) -> epath.Path:
    # TFDS finds a builder's source through importlib_resources, which it does not install (it is
    # an optional part of etils); the file is all it needs (for checksums beside it: none here).
    return epath.Path(inspect.getfile(cls))

  def __init__(self, *, val_fraction: float = DEFAULT_VAL_FRACTION, progress=None,
               threads: int = 0, episode_cache=None, cache_settings: dict | None = None,
               readers: int = 1, **kwargs):
    """progress: optional callable(episode_path, ok) called after each episode (a progress bar).
    threads: threads compressing an episode's images (0: one per core, at most 16; 1: none),
    shared by the reading workers when there are several. episode_cache: a folder keeping each
    episode's records (module docstring, "resume"), None: not kept; cache_settings: what else the
    records depend on (the build's options), in their key. readers: worker processes reading
    episodes ahead (module docstring; 0: auto_readers(), 1: none, read here)."""
    self.val_fraction = val_fraction
    self.readers = int(readers) if int(readers) > 0 else auto_readers()
    self._readers = None  # the reading workers' pool, made when first needed; close() ends it
    self.progress = progress
    self.episode_cache = None if episode_cache is None else pathlib.Path(episode_cache)
    self.cache_settings = dict(cache_settings or {})
    self.cache_hits = 0
    self.threads = int(threads) or min(16, os.cpu_count() or 1)
    self.pool = None  # made when the splits are generated; close() ends it
    self.train_stats = StatsAccumulator()
    tfds_spill.use_local_files()  # splits over TFDS's 1 GB shuffle buffer, without TensorFlow
    self.report = dict(episodes_read=0, episodes_skipped=0, skipped=[], steps=0,
                       steps_per_split={s: 0 for s in SPLITS},
                       episodes_per_split={s: 0 for s in SPLITS}, image_bytes={}, episodes={})
    super().__init__(**kwargs)

  def _info(self) -> tfds.core.DatasetInfo:
    return self.dataset_info_from_configs(
        features=accept_compressed(self.record_features()), supervised_keys=None,
        homepage="https://egomimic.github.io/", description=self.DESCRIPTION)

  @abc.abstractmethod
  def record_features(self) -> tfds.features.FeaturesDict:
    """The features of one record."""

  @abc.abstractmethod
  def episode_paths(self, root: pathlib.Path) -> list[pathlib.Path]:
    """The episodes of a source folder, sorted (also the progress bar's total)."""

  @abc.abstractmethod
  def read_episode(self, path: pathlib.Path) -> EpisodeRecords:
    """One episode's records. Raises RecordingError on a bad episode (it is then skipped)."""

  @abc.abstractmethod
  def episode_reader(self) -> tuple:
    """(read, args): read(path, *args, pool=executor or None) does what read_episode does, a
    module-level function of picklable arguments, so that a worker process can call it."""

  def prepare(self, root: pathlib.Path) -> None:
    """Reads what every episode of `root` needs (e.g. a rig calibration); errors fail the build."""

  def write_beside(self, dataset_dir: pathlib.Path, root: pathlib.Path) -> None:
    """Writes the files a dataset needs beside its records (build.py calls it once built)."""

  def close(self) -> None:
    """Ends the reading workers and the compressing threads (build.py calls it when the build
    ends, however it ends)."""
    if self._readers is not None:
      self._readers.shutdown(wait=True, cancel_futures=True)
      self._readers = None
    if self.pool is not None:
      self.pool.shutdown(wait=True)
      self.pool = None

  def _split_generators(self, dl_manager):
    if self.pool is None and self.threads > 1:
      self.pool = concurrent.futures.ThreadPoolExecutor(self.threads,
                                                        thread_name_prefix="compress")
    root = pathlib.Path(dl_manager.manual_dir)
    self.prepare(root)
    paths = self.episode_paths(root)
    if not paths:
      raise RecordingError(root, "folder", self.EPISODES, "none")
    if self.episode_cache is not None:
      episodes = set(paths)
      others = [q for q in root.iterdir() if q.is_file() and q not in episodes]
      settings = dict(self.cache_settings, builder=type(self).__name__,
                      version=str(self.VERSION), config=self.builder_config.name)
      self._root, self._shared_key = root, folder_key(root, others, settings)
    by_split = {s: [p for p in paths if split_of(p, self.val_fraction) == s] for s in SPLITS}
    return {s: self._generate_examples(ps, s) for s, ps in by_split.items() if ps}

  def _kept_path(self, path: pathlib.Path) -> pathlib.Path | None:
    if self.episode_cache is None:
      return None
    key = episode_key(path, self._root, self._shared_key)
    return self.episode_cache / f"{path.name}.{key}.pkl"

  def _from_cache(self, path: pathlib.Path) -> tuple:
    """-> (where the episode's records are kept or None without a cache, them or None)."""
    kept = self._kept_path(path)
    ep = None if kept is None else read_kept(kept)
    if ep is not None:
      self.cache_hits += 1
    return kept, ep

  def _episode(self, path: pathlib.Path) -> EpisodeRecords:
    """read_episode(path), through the episode cache when there is one."""
    kept, ep = self._from_cache(path)
    if ep is not None:
      return ep
    ep = self.read_episode(path)  # a bad episode raises here and is not kept
    if kept is not None:
      write_kept(ep, kept)
    return ep

  def _episodes(self, paths):
    """(path, EpisodeRecords or the RecordingError it raised) for each of `paths` in order;
    with several readers, episodes not kept are read in the workers, `readers` ahead."""
    if self.readers <= 1 or len(paths) <= 1:
      for path in paths:
        try:
          yield path, self._episode(path)
        except RecordingError as e:
          yield path, e
      return
    if self._readers is None:
      threads = max(1, self.threads // self.readers)
      self._readers = concurrent.futures.ProcessPoolExecutor(
          self.readers, mp_context=multiprocessing.get_context("spawn"),
          initializer=_start_reader, initargs=(os.getpid(), threads))
    read, args = self.episode_reader()
    ahead = collections.deque()

    def submit(path):
      kept, ep = self._from_cache(path)
      if ep is not None:
        return path, kept, ep
      return path, kept, self._readers.submit(_read_in_reader, read, args, path, kept)

    def result(path, kept, got):
      if isinstance(got, EpisodeRecords):
        return path, got
      try:
        ep = got.result()
      except RecordingError as e:
        return path, e
      if ep is None:
        ep = read_kept(kept)
        if ep is None:
          raise RuntimeError(f"{kept}: a reading worker kept {path.name}'s records there, and "
                             "they are gone or unreadable")
      return path, ep

    for path in paths:
      ahead.append(submit(path))
      if len(ahead) > self.readers:
        yield result(*ahead.popleft())
    while ahead:
      yield result(*ahead.popleft())

  def _generate_examples(self, paths, split: str):
    r = self.report
    errors = []
    for path, ep in self._episodes(paths):
      if isinstance(ep, RecordingError):
        e = ep
        r["episodes_skipped"] += 1
        r["skipped"].append({"file": path.name, "field": e.field, "error": str(e)})
        errors.append(str(e))
        if self.progress:
          self.progress(path, False)
        continue
      r["episodes_read"] += 1
      r["steps"] += len(ep.examples)
      r["steps_per_split"][split] += len(ep.examples)
      r["episodes_per_split"][split] += 1
      for k, v in ep.counts.items():
        r[k] = r.get(k, 0) + v
      for k, v in ep.image_bytes.items():
        r["image_bytes"][k] = r["image_bytes"].get(k, 0) + v
      r["episodes"][path.name] = {"episode_id": episode_id(path), "split": split,
                                  "steps": len(ep.examples), **ep.info}
      if split == "train":
        self.train_stats.add_batch(ep.stats_fields)
      if self.progress:
        self.progress(path, True)
      yield from ep.examples
    if len(errors) == len(paths):  # TFDS would refuse the empty split without saying why
      raise RecordingError(paths[0].parent, f"split '{split}'",
                           f"at least one readable episode among its {len(paths)} ({self.EPISODES})",
                           "every one skipped: " + "; ".join(errors[:3])
                           + ("; ..." if len(errors) > 3 else ""))
