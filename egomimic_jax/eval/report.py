"""Evaluation reports: per-policy summaries with intervals, per-condition breakdowns, the paper's
tables as Markdown, CSV and JSON, for any of the three tasks.

Metrics of one episode (eval/tasks.py): points; success (SR: bowl at least 2 points, laundry all 3
stages, groceries all 3 packs); the task's stage flags (bowl filled/emptied, laundry each fold,
groceries Open Bag) and counts (groceries packs in the bag). Points and counts get percentile
bootstrap intervals of the mean, success and flags Wilson intervals. A physical blow-up is a failed
episode: 0 points, no flag, no success, and counted in `blowups`.

  s = summarize(results)                        # one policy (or several pooled: seeds of a method)
  rows = method_table({"laundry (default)": results}, TABLE_I)
  paths = write(out_dir, results, info)         # summary.json, episodes.csv, tables, paired.csv,
                                                # report.md

Table I of the paper is methods x tasks (ACT, MimicPlay, EgoMimic w/o human, EgoMimic); Table II
the ablations of EgoMimic. Here a table's columns are evaluations (a task in the default scene, in
the new scene, laundry with held-out shirt colors, ...), its rows methods (checkpoint meta
'method'), pooling every seed's episodes of a method. Each column has its task's cells, as the
paper's Table I: bowl points and success, Laundry points and SR, Groceries points, SR and Open Bag.
"""

from __future__ import annotations

import csv
import io
import json
import math
import pathlib

import numpy as np

from egomimic_jax.atomic_file import write_json_atomic, write_text_atomic
from egomimic_jax.eval import intervals, paired, tasks

SUCCESS_POINTS = tasks.BOWL_SUCCESS_POINTS
TABLE_I = (("act", "ACT"), ("mimicplay", "MimicPlay"), ("egomimic_no_human", "EgoMimic w/o human"),
           ("egomimic", "EgoMimic"))
TABLE_II = (("egomimic", "EgoMimic"), ("no_line", "w/o line"),
            ("no_line_no_mask", "w/o line, w/o mask"), ("no_action_norm", "w/o action norm"),
            ("no_hand_data", "w/o hand data"))


PAIRED_NOTE = ("Each pair of policies on the episodes both ran: the mean of b - a per episode "
               "with a 95% bootstrap interval over episodes, the episodes each scored higher in, "
               "and the two-sided exact sign test of those counts (McNemar's for success), not "
               "adjusted for the number of pairs.")


def _task_of(results) -> str:
  """The one task of a list of PolicyResults (mixing tasks in one summary is an error)."""
  found = sorted({r.task for r in results})
  if len(found) != 1:
    raise ValueError(f"results of tasks {found} ({[r.name for r in results]}): expected one task")
  return found[0]


def episode_metrics(r) -> dict:
  """Per-episode arrays (N,) of one PolicyResults with the blow-up rule applied: points, success,
  the task's flags (bool) and counts (int), blowup."""
  t = tasks.get(r.task)
  ok = ~np.asarray(r.blowup, bool)
  out = dict(points=np.where(ok, np.asarray(r.points), 0),
             success=ok & np.asarray(r.metrics["success"], bool))
  for k in t.flags:
    out[k] = ok & np.asarray(r.metrics[k], bool)
  for k in t.counts:
    out[k] = np.where(ok, np.asarray(r.metrics[k]), 0)
  out["blowup"] = ~ok
  return out


def _stats(m: dict, task: str, seed: int = 0) -> dict:
  t = tasks.get(task)
  n = int(m["points"].size)
  mean, lo, hi = intervals.bootstrap_mean(m["points"], seed=seed)
  out = dict(n=n, points_mean=mean, points_lo=lo, points_hi=hi,
             points_median=float(np.median(m["points"])) if n else math.nan,
             blowups=int(m["blowup"].sum()))
  for k in t.counts:
    mean, lo, hi = intervals.bootstrap_mean(m[k], seed=seed)
    out.update({f"{k}_mean": mean, f"{k}_lo": lo, f"{k}_hi": hi})
  for k in ("success",) + t.flags:
    rate, lo, hi = intervals.wilson(int(m[k].sum()), n)
    out.update({f"{k}_rate": rate, f"{k}_lo": lo, f"{k}_hi": hi})
  return out


def summarize(results, name: str | None = None) -> dict:
  """One PolicyResults, or a list of them pooled (their episodes together; one task) -> summary
  dict: the statistics of `_stats` overall and under 'per_condition' per condition label."""
  rs = results if isinstance(results, (list, tuple)) else [results]
  task = _task_of(rs)
  ms = [episode_metrics(r) for r in rs]
  pooled = {k: np.concatenate([m[k] for m in ms]) for k in ms[0]}
  labels = np.concatenate([np.asarray(r.labels) for r in rs])
  out = dict(name=name or rs[0].name, method=rs[0].meta.get("method", ""), task=task,
             policies=[r.name for r in rs], **_stats(pooled, task))
  out["per_condition"] = {str(c): _stats({k: v[labels == c] for k, v in pooled.items()}, task)
                          for c in dict.fromkeys(labels.tolist())}
  return out


def points_cell(s: dict, key: str = "points") -> str:
  """A mean with its interval: points, or one of the task's counts."""
  return f"{s[f'{key}_mean']:.2f} [{s[f'{key}_lo']:.2f}, {s[f'{key}_hi']:.2f}]"


def rate_cell(s: dict, key: str = "success") -> str:
  r, lo, hi = s[f"{key}_rate"], s[f"{key}_lo"], s[f"{key}_hi"]
  return "-" if math.isnan(r) else f"{100 * r:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]"


def _label(key: str, t: tasks.TaskMetrics) -> str:
  """A column name: the task's Table I name ("Open Bag"), else the key in words."""
  return next((name for k, name in t.table if k == key), key.replace("_", " "))


def policy_rows(summaries) -> list[dict]:
  """One row per summary: the headline numbers as formatted cells (the task's flags and counts
  after points and success)."""
  rows = []
  for s in summaries:
    t = tasks.get(s.get("task", "bowl"))
    row = {"policy": s["name"], "method": s["method"], "episodes": s["n"],
           "points (95% CI)": points_cell(s), "success (95% CI)": rate_cell(s)}
    row.update({f"{_label(k, t)} (95% CI)": points_cell(s, k) for k in t.counts})
    row.update({_label(k, t): rate_cell(s, k) for k in t.flags})
    row["blow-ups"] = s["blowups"]
    rows.append(row)
  return rows


def condition_rows(summary: dict) -> list[dict]:
  t = tasks.get(summary.get("task", "bowl"))
  rows = []
  for c, s in summary["per_condition"].items():
    row = {"policy": summary["name"], "condition": c, "episodes": s["n"],
           "points (95% CI)": points_cell(s), "success (95% CI)": rate_cell(s)}
    row.update({_label(k, t): rate_cell(s, k) for k in t.flags})
    row["blow-ups"] = s["blowups"]
    rows.append(row)
  return rows


def _cell(s: dict, key: str) -> str:
  return points_cell(s) if key == "points" else rate_cell(s, key)


def method_table(columns: dict, rows=TABLE_I) -> tuple[list[dict], list[dict]]:
  """columns: {column label: [PolicyResults] of one task} (e.g. {"bowl (default)": ...,
  "laundry (default)": ..., "groceries (default)": ...}); rows: ((method, label), ...).
  -> (Markdown-ready rows of cells, numeric records for CSV/JSON). Each column has its task's cells
  (tasks.TaskMetrics.table: "<column> points", "<column> SR", "<column> Open Bag", ...). A method no
  column has is left out; a cell without episodes is '-'."""
  kinds = {col: tasks.get(_task_of(results) if results else "bowl").table
           for col, results in columns.items()}
  cells, records = [], []
  for method, label in rows:
    row, have = {"method": label}, False
    for col, results in columns.items():
      mine = [r for r in results if r.meta.get("method") == method]
      if not mine:
        row.update({f"{col} {name}": "-" for _, name in kinds[col]})
        continue
      have = True
      s = summarize(mine, name=label)
      row.update({f"{col} {name}": _cell(s, key) for key, name in kinds[col]})
      records.append({"method": method, "label": label, "column": col,
                      "seeds": len(mine), **{k: v for k, v in s.items() if k != "per_condition"}})
    if have:
      cells.append(row)
  return cells, records


def paired_by_column(columns: dict) -> tuple[list[dict], list[str]]:
  """columns: {column label: [PolicyResults]} -> (paired.compare's rows with a 'column' field,
  Markdown lines): in each column the policies of Table I and II's methods, in the tables' row
  order (so b - a is a later row minus an earlier one: EgoMimic - ACT), every two on the same
  episodes."""
  names = dict(TABLE_I + TABLE_II)
  order = list(names)
  records, lines = [], ["Paired differences per column. " + PAIRED_NOTE, ""]
  for label, results in columns.items():
    mine = sorted((r for r in results if r.meta.get("method") in names),
                  key=lambda r: order.index(r.meta["method"]))
    rows = paired.compare(mine, [episode_metrics(r) for r in mine])
    if not rows:
      continue
    count = {m: sum(r.meta["method"] == m for r in mine) for m in names}
    shown = {r.name: names[r.meta["method"]] + (f" ({r.name})" if count[r.meta["method"]] > 1
                                                 else "") for r in mine}
    records += [{"column": label, **r} for r in rows]
    lines += [f"## {label}", "", markdown(paired.markdown_rows(rows, shown))]
  return records, lines


def markdown(rows: list[dict]) -> str:
  if not rows:
    return "(no rows)\n"
  keys = list(rows[0])
  lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
  lines += ["| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows]
  return "\n".join(lines) + "\n"


def write_csv(path, rows: list[dict]) -> None:
  """Rows (dicts; lists and dicts as JSON) as CSV with the union of their keys, written
  atomically."""
  keys = list(dict.fromkeys(k for r in rows for k in r))
  f = io.StringIO(newline="")
  w = csv.DictWriter(f, fieldnames=keys, lineterminator="\n")
  w.writeheader()
  for r in rows:
    w.writerow({k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in r.items()})
  write_text_atomic(path, f.getvalue())


def _json_default(x):
  if isinstance(x, np.generic):
    return x.item()
  if isinstance(x, np.ndarray):
    return x.tolist()
  return str(x)


def write_json(path, obj) -> None:
  """obj as JSON (numpy scalars and arrays as numbers and lists), written atomically."""
  write_json_atomic(path, obj, default=_json_default)


def episode_records(results) -> list[dict]:
  """One row per episode: the blow-up rule's points, success, flags and counts, the raw points."""
  out = []
  for r in results:
    t = tasks.get(r.task)
    m = episode_metrics(r)
    for i in range(len(r.points)):
      row = {"policy": r.name, "method": r.meta.get("method", ""), "task": r.task, "episode": i,
             "condition": r.labels[i], "points": int(m["points"][i]),
             "raw_points": int(r.points[i]), "success": bool(m["success"][i])}
      row.update({k: bool(m[k][i]) for k in t.flags})
      row.update({k: int(m[k][i]) for k in t.counts})
      row["blowup"] = bool(r.blowup[i])
      out.append(row)
  return out


def write(out_dir, results, info: dict, column: str | None = None,
          title: str = "Evaluation") -> dict:
  """All report files of one evaluation (one task) into out_dir -> {kind: path}.

  summary.json (per-policy summaries with per-condition breakdowns, the run's info and task),
  episodes.csv, policies.{md,csv}, conditions.csv, table_i.{md,csv,json} and table_ii.* when their
  methods are present, paired.csv (eval/paired.py: every two policies on the same episodes) when
  there are two or more, report.md (everything in one page). column: the tables' column label
  (default the task's name)."""
  out = pathlib.Path(out_dir)
  out.mkdir(parents=True, exist_ok=True)
  task = _task_of(results)
  column = column or task
  summaries = [summarize(r) for r in results]
  paths = {}
  write_json(out / "summary.json", dict(info=info, task=task, policies=summaries,
                                        success=tasks.get(task).success_rule))
  paths["summary"] = out / "summary.json"
  write_csv(out / "episodes.csv", episode_records(results))
  paths["episodes"] = out / "episodes.csv"
  prows = policy_rows(summaries)
  write_text_atomic(out / "policies.md", markdown(prows))
  write_csv(out / "policies.csv", [{k: v for k, v in s.items() if k != "per_condition"}
                                   for s in summaries])
  paths["policies"] = out / "policies.md"
  crows = [r for s in summaries for r in condition_rows(s)]
  write_csv(out / "conditions.csv", crows)
  paths["conditions"] = out / "conditions.csv"
  page = [f"# {title}", "", _describe(info, task), "", "## Policies", "", markdown(prows)]
  for key, rows, heading in (("table_i", TABLE_I, "Table I (methods)"),
                             ("table_ii", TABLE_II, "Table II (ablations)")):
    cells, records = method_table({column: results}, rows)
    if not cells:
      continue
    write_text_atomic(out / f"{key}.md", markdown(cells))
    write_csv(out / f"{key}.csv", records)
    write_json(out / f"{key}.json", records)
    paths[key] = out / f"{key}.md"
    page += [f"## {heading}", "", markdown(cells)]
  pairs = paired.compare(results, [episode_metrics(r) for r in results])
  if pairs:
    write_csv(out / "paired.csv", pairs)
    paths["paired"] = out / "paired.csv"
    page += ["## Paired differences (same episodes)", "", PAIRED_NOTE, "",
             markdown(paired.markdown_rows(pairs))]
  elif (out / "paired.csv").exists():  # an earlier evaluation's, of other policies
    (out / "paired.csv").unlink()
  page += ["## Per condition", "", markdown(crows)]
  write_text_atomic(out / "report.md", "\n".join(page))
  paths["report"] = out / "report.md"
  return paths


def _describe(info: dict, task: str) -> str:
  keys = ("task", "scene", "shirt_colors", "layout", "episodes", "seed", "episode_s",
          "infer_every_s", "execute_s", "ensemble", "devices", "wall_s", "robot_s_per_wall_s",
          "command")
  parts = [f"- {k}: {info[k]:.4g}" if isinstance(info[k], float) else f"- {k}: {info[k]}"
           for k in keys if k in info]
  parts.append(f"- success: {tasks.get(task).success_rule}; a blow-up is a failed episode with 0 "
               "points")
  return "\n".join(parts)


def load_results(out_dir) -> list:
  """An evaluation folder's episodes.csv and summary.json back as rollout.PolicyResults (the
  per-episode fields the summaries read, blow-up rule applied; final positions and joints are not
  stored), in policy order."""
  from egomimic_jax.eval import policies, rollout  # noqa: PLC0415 (only to rebuild results)

  out_dir = pathlib.Path(out_dir)
  summary = json.loads((out_dir / "summary.json").read_text())
  task = summary.get("task", "bowl")  # folders written before the other tasks were bowl's
  t = tasks.get(task)
  order = [p["name"] for p in summary["policies"]]
  rows: dict = {n: [] for n in order}
  with open(out_dir / "episodes.csv", newline="") as f:
    for r in csv.DictReader(f):
      rows[r["policy"]].append(r)
  out = []
  for name in order:
    rs = sorted(rows[name], key=lambda r: int(r["episode"]))
    flag = lambda k: np.array([r[k] == "True" for r in rs], bool)
    metrics = {k: flag(k) for k in ("success",) + t.flags}
    metrics.update({k: np.array([int(r[k]) for r in rs], int) for k in t.counts})
    out.append(rollout.PolicyResults(
        name=name, meta=dict(method=rs[0]["method"] if rs else ""),
        spec=policies.PolicySpec(kind="replay"),
        points=np.array([int(r["raw_points"]) for r in rs], int), blowup=flag("blowup"),
        qpos=np.full((len(rs), 14), np.nan), labels=tuple(r["condition"] for r in rs), videos=[],
        task=task, metrics=metrics))
  return out
