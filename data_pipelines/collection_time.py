"""How much collection time raw episodes cost, and subsets of a folder by hours.

The paper compares data sources by the time it takes to collect them (a teleoperated robot episode
needs a reset between demonstrations; a person wearing Aria glasses does the task continuously).
Each raw episode records its cost as `collection_time_s`: the task time plus the reset overhead of
its embodiment (experiments/collect.py, experiments/human_recorder.py):

  robot  the ALOHA HDF5 file's attribute collection_time_s     <root>/*.hdf5
  human  <name>_episode.json's field collection_time_s         <root>/mps_<name>_vrs/ + files

  eps = robot_episodes(root)                  # [Episode(name, seconds, paths)] in name order
  take = take_hours(eps, 2.0)                 # the first episodes that fit in 2 h
  link_subset(take, dest, root)               # a folder of symlinks data_pipelines.build reads
"""

from __future__ import annotations

import json
import os
import pathlib
from typing import NamedTuple

import h5py

from data_pipelines.errors import RecordingError

ROBOT_SHARED = ("calibration.json",)  # files every robot collection folder has besides episodes


class Episode(NamedTuple):
  """name: the episode's stem; seconds: its collection_time_s; paths: every file or folder of it."""
  name: str
  seconds: float
  paths: tuple


def _seconds(value, path, field: str) -> float:
  try:
    s = float(value)
  except (TypeError, ValueError):
    raise RecordingError(path, field, "a number of seconds", repr(value)) from None
  if not s > 0:
    raise RecordingError(path, field, "a positive number of seconds", repr(value))
  return s


def robot_episodes(root) -> list[Episode]:
  """Every *.hdf5 episode of a robot collection folder with its collection_time_s attribute."""
  out = []
  for path in sorted(pathlib.Path(root).glob("*.hdf5")):
    try:
      f = h5py.File(path, "r")
    except OSError as e:
      raise RecordingError(path, "file", "a complete HDF5 file", f"unreadable ({e})") from None
    with f:
      if "collection_time_s" not in f.attrs:
        raise RecordingError(path, "attrs/collection_time_s", "the episode's collection time (s)",
                             "missing")
      s = _seconds(f.attrs["collection_time_s"], path, "attrs/collection_time_s")
    out.append(Episode(path.stem, s, (path,)))
  return out


def hand_episodes(root) -> list[Episode]:
  """Every mps_<name>_vrs recording of a human folder with its <name>_episode.json time."""
  root = pathlib.Path(root)
  out = []
  for mps in sorted(p for p in root.glob("mps_*_vrs") if p.is_dir()):
    name = mps.name[len("mps_"):-len("_vrs")]
    meta_path = root / f"{name}_episode.json"
    if not meta_path.is_file():
      raise RecordingError(meta_path, "file", "the recording's metadata with collection_time_s",
                           "missing")
    try:
      meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
      raise RecordingError(meta_path, "file", "a JSON object", f"unreadable ({e})") from None
    if not isinstance(meta, dict) or "collection_time_s" not in meta:
      raise RecordingError(meta_path, "collection_time_s", "the recording's collection time (s)",
                           "missing")
    s = _seconds(meta["collection_time_s"], meta_path, "collection_time_s")
    files = tuple(p for p in sorted(root.iterdir())
                  if p.name.startswith(f"{name}.") or p.name.startswith(f"{name}_"))
    out.append(Episode(name, s, (mps,) + files))
  return out


def hours(episodes) -> float:
  return sum(e.seconds for e in episodes) / 3600.0


def take_hours(episodes, h: float, where: str = "") -> list[Episode]:
  """The longest prefix of `episodes` whose collection time is at most `h` hours (a millisecond of
  slack for float sums). Raises ValueError when the folder has less than `h` hours and more was
  asked for than one episode short of it."""
  out, total = [], 0.0
  for e in episodes:
    if total + e.seconds > h * 3600.0 + 1e-3:
      break
    out.append(e)
    total += e.seconds
  have = hours(episodes)
  if len(out) == len(episodes) and have < h - max((e.seconds for e in episodes), default=0) / 3600:
    raise ValueError(f"{where or 'episodes'}: {h:g} h asked for, the folder has {have:.3f} h "
                     f"({len(episodes)} episodes)")
  return out


def link_subset(episodes, dest, root=None, shared=()) -> pathlib.Path:
  """A folder of symlinks to the episodes' files (and the `shared` files of `root`), for building a
  dataset from part of a collection without copying it. Existing links are replaced."""
  dest = pathlib.Path(dest)
  dest.mkdir(parents=True, exist_ok=True)
  targets = [p for e in episodes for p in e.paths]
  if root is not None:
    targets += [pathlib.Path(root) / s for s in shared if (pathlib.Path(root) / s).exists()]
  for t in targets:
    link = dest / pathlib.Path(t).name
    if link.is_symlink() or link.exists():
      link.unlink()
    os.symlink(pathlib.Path(t).resolve(), link)
  return dest
