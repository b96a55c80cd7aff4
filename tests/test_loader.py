"""Dataset BatchSource: schema-shaped batches, pure in (seed, step), shuffling, device placement,
the visual modes' overlay, its own record decoder against TFDS's."""

import functools
import json
import os
import pathlib
import shutil

import jax
import numpy as np
import pytest
from tensorflow_datasets.core.utils.py_utils import flatten_nest_dict

import robot_collection as rc
from egomimic_jax.data import device_overlay, loader, masking, record_decoder, schema
from egomimic_jax.data.normalization import NormStats
from egomimic_jax.train import sharding

B = 8


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
  root = tmp_path_factory.mktemp("loader")
  return rc.built_dataset(root)


def _shapes(tree):
  return jax.tree.map(lambda x: (tuple(x.shape), np.dtype(x.dtype)), tree)


def test_batches_match_the_schema(dataset):
  src = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0)
  b = src.get(0)
  assert _shapes(b) == _shapes(src.spec())
  assert src.head_hw == rc.HEAD_HW and src.wrist_hw == rc.WRIST_HW
  assert (b["embodiment"] == schema.ROBOT).all()
  stats = NormStats.load(dataset / loader.NORM_STATS)
  assert src.norm_stats() == stats.to_json()
  # Normalized with the stored statistics: the stored proprio comes back.
  raw = src.data[int(src.indices(0)[0])]["proprio"]
  g = stats.fields["proprio"]
  np.testing.assert_allclose(b["proprio"][0] * g.std + g.mean, raw, rtol=1e-5, atol=1e-5)


def test_deterministic_in_seed_and_step_and_prefetch_changes_nothing(dataset):
  a = loader.DatasetSource(dataset, schema.ROBOT, B, seed=3, prefetch=0)
  b = loader.DatasetSource(dataset, schema.ROBOT, B, seed=3, prefetch=2)
  for step in (5, 0, 6):  # out of order, as a resumed run asks
    jax.tree.map(np.testing.assert_array_equal, a.get(step), b.get(step))
  assert not np.array_equal(a.get(1)["proprio"], a.get(2)["proprio"])
  c = loader.DatasetSource(dataset, schema.ROBOT, B, seed=4, prefetch=0)
  assert not np.array_equal(a.indices(1), c.indices(1))
  assert a.fingerprint() == b.fingerprint() != c.fingerprint()
  b.close()


def test_many_reading_threads_give_the_batches_one_thread_gives(dataset):
  one = loader.DatasetSource(dataset, schema.ROBOT, B, seed=1, prefetch=0,
                             visual_mode="mask_line")
  many = loader.DatasetSource(dataset, schema.ROBOT, B, seed=1, prefetch=1, workers=4,
                              visual_mode="mask_line")
  assert many.workers == 4
  # Eight batches in flight over four threads, asked in order, then a jump back.
  for step in list(range(12)) + [3]:
    jax.tree.map(np.testing.assert_array_equal, one.get(step), many.get(step))
  many.close()


def test_epochs_cover_every_record_and_embodiments_shuffle_independently():
  n = 50
  idx = loader.sample_indices(n, 0, schema.ROBOT, 0, 2 * n)
  assert sorted(idx[:n]) == list(range(n)) and sorted(idx[n:]) == list(range(n))
  assert not np.array_equal(idx[:n], idx[n:])  # a new order each epoch
  other = loader.sample_indices(n, 0, schema.HAND, 0, n)
  assert not np.array_equal(idx[:n], other)
  # A batch straddling epochs is the same whichever way it is cut.
  np.testing.assert_array_equal(loader.sample_indices(n, 0, schema.ROBOT, 45, 10), idx[45:55])


def test_processes_read_disjoint_slices_of_the_global_batch(dataset):
  whole = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0)
  parts = [loader.DatasetSource(dataset, schema.ROBOT, B, process_index=i, process_count=2,
                                prefetch=0) for i in range(2)]
  np.testing.assert_array_equal(np.concatenate([p.indices(7) for p in parts]), whole.indices(7))
  assert parts[0].get(7)["proprio"].shape == (B // 2, schema.ROBOT_PROPRIO)


def test_short_chunks_keep_the_horizon_and_actions_can_stay_unnormalized(dataset):
  full = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0, action_norm=False)
  short = loader.DatasetSource(dataset, schema.ROBOT, B, chunk=10, prefetch=0, action_norm=False)
  f, s = full.get(2), short.get(2)
  assert s["pose_actions"].shape == (B, 10, schema.POSE_DIM)
  np.testing.assert_array_equal(s["joint_actions"], f["joint_actions"][:, ::10])
  raw = full.data[int(full.indices(2)[0])]["joint_actions"]
  np.testing.assert_array_equal(f["joint_actions"][0], raw)
  np.testing.assert_array_equal(f["proprio"], loader.DatasetSource(dataset, schema.ROBOT, B,
                                                                   prefetch=0).get(2)["proprio"])
  odd = loader.DatasetSource(dataset, schema.ROBOT, B, chunk=8, prefetch=0, action_norm=False)
  np.testing.assert_array_equal(odd.get(2)["pose_mask"], f["pose_mask"][:, [0, 12, 25, 37, 50, 62,
                                                                            75, 87]])
  with pytest.raises(ValueError, match="stored 100"):
    loader.DatasetSource(dataset, schema.ROBOT, B, chunk=101)


def test_device_batch_is_placed_on_the_data_axis(dataset):
  mesh = sharding.make_mesh()
  src = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=2,
                             place=functools.partial(sharding.put_batch, mesh=mesh))
  for step in range(3):
    d = src.device_batch(step)
    assert isinstance(d["proprio"], jax.Array)
    assert d["proprio"].sharding.is_equivalent_to(sharding.data_sharding(mesh), 2)
    np.testing.assert_array_equal(np.asarray(d["images"]["head"]), src.get(step)["images"]["head"])
  src.close()


def test_worker_processes_give_the_batches_threads_give(dataset):
  """processes=2: the batches of the threads' loader (host and device, a jump back included),
  read in two spawned processes, which close() ends."""
  threads = loader.DatasetSource(dataset, schema.ROBOT, B, seed=2, prefetch=0,
                                 visual_mode="mask_line", action_norm=False)
  mesh = sharding.make_mesh()
  procs = loader.DatasetSource(dataset, schema.ROBOT, B, seed=2, prefetch=2, processes=2,
                               visual_mode="mask_line", action_norm=False,
                               place=functools.partial(sharding.put_batch, mesh=mesh))
  assert procs.workers == 2
  for step in (0, 1, 2, 3, 9, 1):
    jax.tree.map(np.testing.assert_array_equal, threads.get(step), procs.get(step))
  d = procs.device_batch(4)
  jax.tree.map(lambda x, y: np.testing.assert_array_equal(np.asarray(x), y), d, threads.get(4))
  pool = procs._procs
  procs.close()
  with pytest.raises(RuntimeError, match="shutdown"):
    pool.submit(int, 0)


@pytest.fixture(scope="module")
def overlaid(dataset):
  """Batch 1 in every visual mode, and the records it was drawn from."""
  batches = {m: loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0, visual_mode=m).get(1)
             for m in masking.VISUAL_MODES}
  src = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0, visual_mode="mask_line")
  return batches, [src.data[int(i)] for i in src.indices(1)]


@pytest.mark.parametrize("mode", sorted(masking.VISUAL_MODES))
def test_visual_modes_draw_the_stored_masks_and_lines(overlaid, mode):
  batches, records = overlaid
  draw_mask, draw_line = masking.VISUAL_MODES[mode]
  head = batches[mode]["images"]["head"]
  th = masking.line_thickness(*rc.HEAD_HW)
  overlay = jax.jit(masking.overlay_mode, static_argnames="mode")
  on_line = 0
  for img, r in zip(head, records):
    raw, mask = r["images"]["head"], r["masks"]["head"].astype(bool)
    line = np.asarray(masking.line_mask(*rc.HEAD_HW, r["line"]["head"], th, r["line"]["valid"]))
    np.testing.assert_array_equal(img, np.asarray(overlay(raw, mask, r["line"]["head"], th,
                                                          r["line"]["valid"], mode=mode)))
    red = np.all(img == masking.RED, -1)
    if draw_line:
      np.testing.assert_array_equal(red & line, line)  # every line pixel red
    if draw_mask:
      assert np.all(img[mask & ~line] == 0)
    untouched = ~((mask & draw_mask) | (line & draw_line))
    np.testing.assert_array_equal(img[untouched], raw[untouched])
    on_line += int(line.sum())
  assert on_line > 0 and sum(int(r["masks"]["head"].sum()) for r in records) > 0
  # Only the head image changes.
  for k in ("proprio", "pose_actions"):
    np.testing.assert_array_equal(batches[mode][k], batches["no_line_no_mask"][k])
  np.testing.assert_array_equal(batches[mode]["images"]["left_wrist"],
                                batches["no_line_no_mask"]["images"]["left_wrist"])


@pytest.mark.parametrize("mode", ["mask_line", "no_line", "line_only", "no_line_no_mask"])
def test_overlay_on_the_device_carries_what_the_host_draws(dataset, overlaid, mode):
  """overlay_on="device": the stored head images and the "overlay" fields, which the train step's
  device_overlay.apply turns into the host's batch; the spec stays the model's."""
  batches, records = overlaid
  src = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0, visual_mode=mode,
                             overlay_on="device")
  got = src.get(1)
  np.testing.assert_array_equal(got["images"]["head"],
                                np.stack([r["images"]["head"] for r in records]))
  assert (device_overlay.KEY in got) == (mode != "no_line_no_mask")
  assert _shapes(got) == _shapes(src._local_spec())
  assert device_overlay.KEY not in src.spec()
  drawn = jax.jit(device_overlay.apply)(got)
  jax.tree.map(lambda x, y: np.testing.assert_array_equal(np.asarray(x), y), drawn, batches[mode])
  assert src.fingerprint() == loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0,
                                                   visual_mode=mode).fingerprint()
  if mode == "mask_line":  # worker processes write the fields into their shared blocks too
    procs = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0, processes=1,
                                 visual_mode=mode, overlay_on="device")
    jax.tree.map(np.testing.assert_array_equal, procs.get(1), got)
    procs.close()
  with pytest.raises(ValueError, match="overlay_on='gpu'"):
    loader.DatasetSource(dataset, schema.ROBOT, B, visual_mode=mode, overlay_on="gpu")


def test_raw_mode_leaves_the_masks_undecoded(dataset):
  src = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0)
  assert src.visual_mode == "no_line_no_mask"
  assert not isinstance(src.data[0]["masks"]["head"], np.ndarray)  # the zlib bytes, not inflated
  assert isinstance(src.data[0]["images"]["head"], np.ndarray)
  assert src.fingerprint() != loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0,
                                                   visual_mode="mask_line").fingerprint()
  with pytest.raises(ValueError, match="expected one of"):
    loader.DatasetSource(dataset, schema.ROBOT, B, visual_mode="masked")


def test_a_mode_whose_field_the_dataset_lacks_is_a_clear_error(dataset, tmp_path):
  old = tmp_path / "robot_dataset_1.0.0"  # as built before the masks were stored
  shutil.copytree(dataset, old)
  spec = json.loads((old / "features.json").read_text())
  fields = spec["featuresDict"]["features"]
  del fields["masks"], fields["line"]
  (old / "features.json").write_text(json.dumps(spec))
  for mode, field in (("mask_line", "masks/head"), ("no_line", "masks/head"),
                      ("line_only", "line/head")):
    with pytest.raises(ValueError, match=f"{old}.*'{field}'"):
      loader.DatasetSource(old, schema.ROBOT, B, visual_mode=mode)
  assert loader.DatasetSource(old, schema.ROBOT, B, prefetch=0).num_records == 2 * rc.T


def _tfds_config(method, dataset, **data):
  import train_setup
  from egomimic_jax.train import methods

  c = train_setup.config(method)
  c.data.update(dict(source="tfds", robot_dataset=str(dataset), head_hw=rc.HEAD_HW,
                     wrist_hw=rc.WRIST_HW), **data)
  return methods.resolve(c)


def test_auto_processes_divide_the_cores_among_the_runs_and_sources():
  assert [loader.auto_processes(c) for c in (1, 2, 7, 8, 16, 32, 64)] == [0, 0, 0, 2, 4, 8, 8]
  assert [loader.auto_processes(16, r) for r in (1, 2, 3, 4, 8)] == [4, 2, 1, 1, 1]
  assert loader.auto_processes(64, 4) == 4
  env = {loader.RUNS_ON_HOST_ENV: "2"}
  assert loader.resolve_processes("auto", cores=16, environ=env) == 2
  assert loader.resolve_processes("auto", cores=16, environ={}) == 4
  assert loader.resolve_processes(3) == loader.resolve_processes("3") == 3
  for bad in ("many", -1, 1.5, True):
    with pytest.raises(ValueError, match="data.loader_processes=.*'auto' or a whole number"):
      loader.resolve_processes(bad)
  with pytest.raises(ValueError, match=f"{loader.RUNS_ON_HOST_ENV}='x'"):
    loader.resolve_processes("auto", cores=16, environ={loader.RUNS_ON_HOST_ENV: "x"})


def test_too_little_shared_memory_is_refused_and_auto_reads_with_threads(dataset, monkeypatch):
  from egomimic_jax.train import loop

  monkeypatch.setattr(loader, "_shm_free_bytes", lambda path="/dev/shm": 0)
  with pytest.raises(OSError, match=r"need \d+ MiB; /dev/shm has 0 MiB free"):
    loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0, processes=1)
  mesh = sharding.make_mesh()
  monkeypatch.setattr(loader.os, "cpu_count", lambda: 16)  # "auto": 4 processes, no room
  monkeypatch.delenv(loader.RUNS_ON_HOST_ENV, raising=False)
  src = loop.make_sources(_tfds_config("act", dataset, loader_processes="auto"), mesh)[
      schema.ROBOT]
  assert src.processes == 0 and src._procs is None
  with pytest.raises(OSError, match="/dev/shm"):
    loop.make_sources(_tfds_config("act", dataset, loader_processes=1), mesh)


def _batch_in_a_child(dataset, out):
  """A spawned child's worker process reads batch 1 (a training started by a sweep's trainer)."""
  src = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0, processes=1)
  np.save(out, src.get(1)["proprio"])
  src.close()


def test_a_training_child_reads_in_worker_processes_of_its_own(dataset, tmp_path):
  import multiprocessing

  out = tmp_path / "proprio.npy"
  p = multiprocessing.get_context("spawn").Process(target=_batch_in_a_child,
                                                   args=(str(dataset), str(out)))
  p.start()
  p.join(120)
  assert p.exitcode == 0
  want = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0).get(1)["proprio"]
  np.testing.assert_array_equal(np.load(out), want)


def _read_then_hang(dataset, out):
  """A spawned child: a batch read by one worker process, the worker's pid written, then a wait
  that only SIGKILL ends (a training killed in a compile)."""
  import time

  src = loader.DatasetSource(dataset, schema.ROBOT, B, prefetch=0, processes=1)
  src.get(0)
  pathlib.Path(out).write_text(" ".join(map(str, src._procs._processes)))
  time.sleep(600)


def _alive(pid: int) -> bool:
  try:
    os.kill(pid, 0)
  except ProcessLookupError:
    return False
  try:  # a zombie still answers kill(0): read its state
    return pathlib.Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
  except OSError:
    return True


def test_the_workers_end_when_their_process_is_killed(dataset, tmp_path):
  """A loader's worker processes outlive a parent killed with SIGKILL unless they watch it
  (parent_watch.py): they end within a few polls."""
  import multiprocessing
  import signal
  import time

  out = tmp_path / "workers.txt"
  p = multiprocessing.get_context("spawn").Process(target=_read_then_hang,
                                                   args=(str(dataset), str(out)))
  p.start()
  deadline = time.monotonic() + 120
  while not out.is_file() and time.monotonic() < deadline and p.is_alive():
    time.sleep(0.2)
  assert out.is_file(), f"the child read no batch (exit code {p.exitcode})"
  workers = [int(w) for w in out.read_text().split()]
  assert workers and all(_alive(w) for w in workers)
  os.kill(p.pid, signal.SIGKILL)
  p.join()
  deadline = time.monotonic() + 15
  while any(_alive(w) for w in workers) and time.monotonic() < deadline:
    time.sleep(0.2)
  left = [w for w in workers if _alive(w)]
  for w in left:
    os.kill(w, signal.SIGKILL)
  assert not left, f"worker processes {left} outlived their killed parent"


def test_training_loop_reads_the_dataset_for_data_source_tfds(dataset):
  from egomimic_jax.train import loop

  mesh = sharding.make_mesh()
  c = _tfds_config("act", dataset)
  sources = loop.make_sources(c, mesh)
  assert list(sources) == [schema.ROBOT] and isinstance(sources[schema.ROBOT], loader.DatasetSource)
  assert sources[schema.ROBOT].get(0)["pose_actions"].shape[1] == c.data.chunk
  assert sources[schema.ROBOT].visual_mode == "mask_line"  # act: data.mask, data.line default on
  raw = loop.make_sources(_tfds_config("act", dataset, mask=False, line=False), mesh)
  assert raw[schema.ROBOT].visual_mode == "no_line_no_mask"
  assert sources[schema.ROBOT].overlay_on == "host"
  assert sources[schema.ROBOT].processes == loader.resolve_processes("auto")  # the default
  procs = loop.make_sources(_tfds_config("act", dataset, loader_processes=1), mesh)[schema.ROBOT]
  assert procs.processes == 1
  jax.tree.map(np.testing.assert_array_equal, procs.get(0), sources[schema.ROBOT].get(0))
  procs.close()
  for place, want in (("device", "device"), ("auto", "host")):  # auto: the host on a CPU backend
    assert loop.make_sources(_tfds_config("act", dataset, overlay_on=place), mesh)[
        schema.ROBOT].overlay_on == want
  assert loop.make_sources(_tfds_config("act", dataset, line=False), mesh)[
      schema.ROBOT].visual_mode == "no_line"
  with pytest.raises(ValueError, match="data.wrist_hw"):
    loop.make_sources(_tfds_config("act", dataset, wrist_hw=(4, 4)), mesh)
  with pytest.raises(ValueError, match="data.hand_dataset"):
    loop.make_sources(_tfds_config("egomimic", dataset), mesh)


def test_every_record_decodes_as_tfds_decodes_it(dataset):
  src = loader.DatasetSource(dataset, schema.ROBOT, 4, prefetch=0, visual_mode="mask_line")
  features = src.data.dataset_info.features
  paths = sorted(flatten_nest_dict(src.data[0]))  # every field the dataset has
  dec = record_decoder.RecordDecoder(features, paths)
  assert dec.supports
  indices = list(range(src.num_records))
  for ours, theirs in zip((dec.decode(r) for r in src._raw.__getitems__(indices)),
                          src.data.__getitems__(indices)):
    a, b = flatten_nest_dict(ours), flatten_nest_dict(theirs)
    assert sorted(a) == sorted(b) == paths
    for k in paths:
      assert type(a[k]) is type(b[k]), k  # noqa: E721 (a scalar is a Python number in both)
      a_k, b_k = np.asarray(a[k]), np.asarray(b[k])
      assert a_k.dtype == b_k.dtype and a_k.shape == b_k.shape, k
      np.testing.assert_array_equal(a_k, b_k, err_msg=k)


def test_the_loader_uses_it_and_its_batches_equal_tfds_decoded_ones(dataset):
  fast = loader.DatasetSource(dataset, schema.ROBOT, 4, prefetch=0, visual_mode="mask_line")
  assert fast._decoder.supports
  slow = loader.DatasetSource(dataset, schema.ROBOT, 4, prefetch=0, visual_mode="mask_line")
  slow._decoder.supports = False  # TFDS's decoder, as for a dataset with other kinds of field
  for step in (0, 3):
    a, b = flatten_nest_dict(fast.get(step)), flatten_nest_dict(slow.get(step))
    assert sorted(a) == sorted(b)
    for k in a:
      np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_a_field_of_another_kind_or_a_missing_one_is_not_supported(dataset):
  features = loader.DatasetSource(dataset, schema.ROBOT, 4, prefetch=0).data.dataset_info.features
  assert not record_decoder.RecordDecoder(features, ["images/head", "no_such_field"]).supports
  assert not record_decoder.RecordDecoder(features, ["images"]).supports  # a group, not a leaf
