"""One table column from several evaluation folders: the same episodes, policies of several runs.

The methods of one table are often trained and evaluated in turn (two at a time, as a device
budget allows). Such evaluations make one column when they ran the same episodes: the same task,
scene, shirt colors, layout, seed, episode count and length, inference and execution periods and
ensembling (what eval/conditions.py draws the episodes from and what the rollout executes). Then
every policy of the column holds the same N episodes and eval/paired.py compares any two of them
episode by episode, whichever folder each came from.

  results = load_column(["sweeps/a/eval_collected", "sweeps/b/eval_collected"])

Folders that disagree on one of those settings, or hold a policy of the same name, are refused
with the folder, the field and what was expected. What is not checked: that the policies were
trained on the same data (two collections of one seed on two GPUs differ slightly).
"""

from __future__ import annotations

import json
import pathlib

from egomimic_jax.eval import report

# summary.json "info" fields that fix the episodes and how they are run
SAME = ("task", "scene", "shirt_colors", "layout", "episodes", "seed", "episode_s",
        "infer_every_s", "execute_s", "ensemble")


def settings(folder) -> dict:
  """{field: value} of SAME from folder/summary.json (a field the file lacks is None; the task
  falls back to the file's top-level "task", then bowl, as report.load_results reads it)."""
  path = pathlib.Path(folder) / "summary.json"
  try:
    summary = json.loads(path.read_text())
  except FileNotFoundError:
    raise ValueError(f"{path}: no such file (expected an evaluation folder)") from None
  except json.JSONDecodeError as e:
    raise ValueError(f"{path}: not JSON ({e})") from None
  info = summary.get("info")
  if not isinstance(info, dict):
    raise ValueError(f"{path}: field 'info': expected an object of the evaluation's settings")
  out = {k: info.get(k) for k in SAME}
  out["task"] = info.get("task") or summary.get("task", "bowl")
  return out


def check_same(folders) -> None:
  """ValueError unless every folder's settings equal the first's (naming the folder, the field,
  its value and the first folder's)."""
  folders = [pathlib.Path(f) for f in folders]
  first = settings(folders[0])
  for f in folders[1:]:
    mine = settings(f)
    for k in SAME:
      if mine[k] != first[k]:
        raise ValueError(f"{f / 'summary.json'}: info.{k} is {mine[k]!r}, expected {first[k]!r} "
                         f"as in {folders[0] / 'summary.json'} (a column's folders must have "
                         "run the same episodes)")


def load_column(folders) -> list:
  """Evaluation folders of the same episodes -> their rollout.PolicyResults, folder by folder
  (report.load_results). ValueError on an empty list, settings that differ, or a policy name
  that two folders hold."""
  folders = [pathlib.Path(f) for f in folders]
  if not folders:
    raise ValueError("a column needs at least one evaluation folder")
  check_same(folders)
  out, seen = [], {}
  for f in folders:
    if not (f / "episodes.csv").is_file():
      raise ValueError(f"{f / 'episodes.csv'}: no such file (expected the per-episode results "
                       "beside summary.json)")
    for r in report.load_results(f):
      if r.name in seen:
        raise ValueError(f"{f / 'episodes.csv'}: policy {r.name!r} is also in "
                         f"{seen[r.name] / 'episodes.csv'} (expected each policy in one folder "
                         "of a column)")
      seen[r.name] = f
      out.append(r)
  return out
