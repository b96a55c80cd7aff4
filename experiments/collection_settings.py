"""What a collection folder's episodes were made with, kept beside them as `collection.json`.

A collection resumes where it stopped and `data.source=sim` reuses what it finds, so a folder
must not silently gain or serve episodes of other settings: a human collection made in the
default scene must not answer a config that asks for recordings in the new one (the paper's
new-scene test), nor 100 robot episodes at seed 0 a config at seed 1. The settings kept are the
ones that change what an episode holds; how it is computed (batch, chunk length, render chunk,
writer threads, compression) is left out.

  robot  {"embodiment", "task", "seed", "env": config.env, "head_hw", "wrist_hw",
          "reset_overhead_s"}
  hand   {"embodiment", "task", "seed", "hand": config.collect.hand less batch, chunk_s and
          render_chunk, "shirt_colors" (laundry: the palette the person's shirts come from)}
"""

from __future__ import annotations

import json
import pathlib

from egomimic_jax import atomic_file

MANIFEST = "collection.json"
_HOW_NOT_WHAT = ("batch", "chunk_s", "render_chunk")  # collect.hand: how, not what, is made


def _plain(value):
  """JSON's view of a value (tuples as lists), so a setting compares equal to what was read."""
  return json.loads(json.dumps(value, default=str))


def settings(config, embodiment: str) -> dict:
  """The settings of `config` that determine the episodes of `embodiment` ("robot" or "hand")."""
  base = {"embodiment": embodiment, "task": str(config.task), "seed": int(config.seed)}
  c = config.collect
  if embodiment == "robot":
    out = dict(base, env=config.env.to_dict(), head_hw=list(c.head_hw), wrist_hw=list(c.wrist_hw),
               reset_overhead_s=float(c.reset_overhead_s))
  elif embodiment == "hand":
    hand = {k: v for k, v in c.hand.to_dict().items() if k not in _HOW_NOT_WHAT}
    out = dict(base, hand=hand)
    if config.task == "laundry":
      out["shirt_colors"] = config.env.get("shirt_colors", "train")
  else:
    raise ValueError(f"embodiment {embodiment!r}: expected 'robot' or 'hand'")
  return _plain(out)


def deterministic(config) -> bool:
  """collect.deterministic (True where a config predates the field): the collection's programs
  compiled with XLA's deterministic ops (egomimic_jax/repeatable.py). How, not what: not kept in
  collection.json (a folder collected without them resumes with them)."""
  return bool(config.collect.get("deterministic", True))


def _flat(d: dict, prefix: str = "") -> dict:
  out = {}
  for k, v in d.items():
    if isinstance(v, dict):
      out.update(_flat(v, f"{prefix}{k}."))
    else:
      out[f"{prefix}{k}"] = v
  return out


def differences(recorded: dict, wanted: dict) -> list[str]:
  """'field: recorded X, the config asks for Y' for every dotted field that differs."""
  a, b = _flat(recorded), _flat(wanted)
  shown = lambda d, k: repr(d[k]) if k in d else "nothing"
  return [f"{k}: recorded {shown(a, k)}, the config asks for {shown(b, k)}"
          for k in sorted(set(a) | set(b)) if (k in a, a.get(k)) != (k in b, b.get(k))]


def read(folder) -> dict | None:
  """The folder's recorded settings, or None where it has none."""
  path = pathlib.Path(folder) / MANIFEST
  if not path.is_file():
    return None
  try:
    return json.loads(path.read_text())
  except json.JSONDecodeError as e:
    raise ValueError(f"{path}: not valid JSON ({e}); expected the settings a collection "
                     "wrote there") from e


def check(folder, config, embodiment: str, write: bool = False) -> None:
  """Raises ValueError naming the folder's collection.json and every field that differs from
  `config`'s settings for `embodiment`. With `write` (a collection about to add episodes), a folder
  without one gets it: a new folder, or one collected before the file existed (a note is printed,
  as its episodes' settings cannot be checked)."""
  folder = pathlib.Path(folder)
  wanted, recorded = settings(config, embodiment), read(folder)
  if recorded is None:
    if not write:
      return
    if folder.is_dir() and any(p.name != MANIFEST for p in folder.iterdir()):
      print(f"{folder}: no {MANIFEST}; the episodes already there are taken to have this "
            "config's settings", flush=True)
    folder.mkdir(parents=True, exist_ok=True)
    atomic_file.write_text_atomic(folder / MANIFEST, json.dumps(wanted, indent=1) + "\n")
    return
  diff = differences(recorded, wanted)
  if diff:
    raise ValueError(
        f"{folder / MANIFEST}: the {embodiment} episodes in {folder} were collected with other "
        f"settings than this config's ({'; '.join(diff)}); collect into another folder "
        "(data.sim.root for data.source=sim) or delete this one")
