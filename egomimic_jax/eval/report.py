"""Evaluation reports: per-policy summaries with intervals, per-condition breakdowns, the paper's
tables as Markdown, CSV and JSON.

Metrics of one episode (the bowl task, sim/bowl_task.py): points; the stages reached (the toy came
to rest in the bowl at least once: "filled"; the bowl was emptied at least once: "emptied");
success = at least `SUCCESS_POINTS` points (2: one whole fill-and-dump cycle). A physical blow-up
is a failed episode: 0 points, no stage, no success, and counted in `blowups`.

  s = summarize(results)                        # one policy (or several pooled: seeds of a method)
  rows = method_table({"bowl": results}, TABLE_I)
  paths = write(out_dir, results, info)         # summary.json, episodes.csv, tables, report.md

Table I of the paper is methods x tasks (ACT, MimicPlay, EgoMimic w/o human, EgoMimic); Table II
the ablations of EgoMimic. Here a table's columns are evaluations (the bowl task in the default
scene, in the new scene, ...), its rows methods (checkpoint meta 'method'), pooling every seed's
episodes of a method.
"""

from __future__ import annotations

import csv
import json
import math
import pathlib

import numpy as np

from egomimic_jax.eval import intervals

SUCCESS_POINTS = 2
TABLE_I = (("act", "ACT"), ("mimicplay", "MimicPlay"), ("egomimic_no_human", "EgoMimic w/o human"),
           ("egomimic", "EgoMimic"))
TABLE_II = (("egomimic", "EgoMimic"), ("no_line", "w/o line"),
            ("no_line_no_mask", "w/o line, w/o mask"), ("no_action_norm", "w/o action norm"),
            ("no_hand_data", "w/o hand data"))


def episode_metrics(r) -> dict:
  """Per-episode arrays of one PolicyResults: points (blow-ups 0), success, filled, emptied,
  blowup (N,)."""
  ok = ~np.asarray(r.blowup, bool)
  points = np.where(ok, np.asarray(r.points), 0)
  return dict(points=points, success=points >= SUCCESS_POINTS,
              filled=ok & (np.asarray(r.n_filled) >= 1),
              emptied=ok & (np.asarray(r.n_emptied) >= 1), blowup=~ok)


def _stats(m: dict, seed: int = 0) -> dict:
  n = int(m["points"].size)
  mean, lo, hi = intervals.bootstrap_mean(m["points"], seed=seed)
  out = dict(n=n, points_mean=mean, points_lo=lo, points_hi=hi,
             points_median=float(np.median(m["points"])) if n else math.nan,
             blowups=int(m["blowup"].sum()))
  for k in ("success", "filled", "emptied"):
    rate, lo, hi = intervals.wilson(int(m[k].sum()), n)
    out.update({f"{k}_rate": rate, f"{k}_lo": lo, f"{k}_hi": hi})
  return out


def summarize(results, name: str | None = None) -> dict:
  """One PolicyResults, or a list of them pooled (their episodes together) -> summary dict: the
  statistics of `_stats` overall and under 'per_condition' per condition label."""
  rs = results if isinstance(results, (list, tuple)) else [results]
  ms = [episode_metrics(r) for r in rs]
  pooled = {k: np.concatenate([m[k] for m in ms]) for k in ms[0]}
  labels = np.concatenate([np.asarray(r.labels) for r in rs])
  out = dict(name=name or rs[0].name, method=rs[0].meta.get("method", ""),
             policies=[r.name for r in rs], **_stats(pooled))
  out["per_condition"] = {str(c): _stats({k: v[labels == c] for k, v in pooled.items()})
                          for c in dict.fromkeys(labels.tolist())}
  return out


def points_cell(s: dict) -> str:
  return f"{s['points_mean']:.2f} [{s['points_lo']:.2f}, {s['points_hi']:.2f}]"


def rate_cell(s: dict, key: str = "success") -> str:
  r, lo, hi = s[f"{key}_rate"], s[f"{key}_lo"], s[f"{key}_hi"]
  return "-" if math.isnan(r) else f"{100 * r:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]"


def policy_rows(summaries) -> list[dict]:
  """One row per summary: the headline numbers as formatted cells."""
  return [{"policy": s["name"], "method": s["method"], "episodes": s["n"],
           "points (95% CI)": points_cell(s), "success (95% CI)": rate_cell(s),
           "filled": rate_cell(s, "filled"), "emptied": rate_cell(s, "emptied"),
           "blow-ups": s["blowups"]} for s in summaries]


def condition_rows(summary: dict) -> list[dict]:
  return [{"policy": summary["name"], "condition": c, "episodes": s["n"],
           "points (95% CI)": points_cell(s), "success (95% CI)": rate_cell(s),
           "blow-ups": s["blowups"]} for c, s in summary["per_condition"].items()]


def method_table(columns: dict, rows=TABLE_I) -> tuple[list[dict], list[dict]]:
  """columns: {column label: [PolicyResults]} (e.g. {"bowl": ..., "bowl, new scene": ...});
  rows: ((method, label), ...). -> (Markdown-ready rows of cells, numeric records for CSV/JSON).
  A method no column has is left out; a cell without episodes is '-'."""
  cells, records = [], []
  for method, label in rows:
    row, have = {"method": label}, False
    for col, results in columns.items():
      mine = [r for r in results if r.meta.get("method") == method]
      if not mine:
        row[f"{col} points"] = row[f"{col} success"] = "-"
        continue
      have = True
      s = summarize(mine, name=label)
      row[f"{col} points"], row[f"{col} success"] = points_cell(s), rate_cell(s)
      records.append({"method": method, "label": label, "column": col,
                      "seeds": len(mine), **{k: v for k, v in s.items() if k != "per_condition"}})
    if have:
      cells.append(row)
  return cells, records


def markdown(rows: list[dict]) -> str:
  if not rows:
    return "(no rows)\n"
  keys = list(rows[0])
  lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
  lines += ["| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows]
  return "\n".join(lines) + "\n"


def write_csv(path, rows: list[dict]) -> None:
  path = pathlib.Path(path)
  keys = list(dict.fromkeys(k for r in rows for k in r))
  with open(path, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys)
    w.writeheader()
    for r in rows:
      w.writerow({k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in r.items()})


def _json_default(x):
  if isinstance(x, np.generic):
    return x.item()
  if isinstance(x, np.ndarray):
    return x.tolist()
  return str(x)


def write_json(path, obj) -> None:
  pathlib.Path(path).write_text(json.dumps(obj, indent=1, default=_json_default))


def episode_records(results) -> list[dict]:
  out = []
  for r in results:
    m = episode_metrics(r)
    for i in range(len(r.points)):
      out.append({"policy": r.name, "method": r.meta.get("method", ""), "episode": i,
                  "condition": r.labels[i], "points": int(m["points"][i]),
                  "raw_points": int(r.points[i]), "success": bool(m["success"][i]),
                  "filled": bool(m["filled"][i]), "emptied": bool(m["emptied"][i]),
                  "blowup": bool(r.blowup[i])})
  return out


def write(out_dir, results, info: dict, column: str = "bowl", title: str = "Evaluation") -> dict:
  """All report files of one evaluation into out_dir -> {kind: path}.

  summary.json (per-policy summaries with per-condition breakdowns, the run's info), episodes.csv,
  policies.{md,csv}, conditions.csv, table_i.{md,csv,json} and table_ii.* when their methods are
  present, report.md (everything in one page)."""
  out = pathlib.Path(out_dir)
  out.mkdir(parents=True, exist_ok=True)
  summaries = [summarize(r) for r in results]
  paths = {}
  write_json(out / "summary.json", dict(info=info, policies=summaries,
                                        success_points=SUCCESS_POINTS))
  paths["summary"] = out / "summary.json"
  write_csv(out / "episodes.csv", episode_records(results))
  paths["episodes"] = out / "episodes.csv"
  prows = policy_rows(summaries)
  (out / "policies.md").write_text(markdown(prows))
  write_csv(out / "policies.csv", [{k: v for k, v in s.items() if k != "per_condition"}
                                   for s in summaries])
  paths["policies"] = out / "policies.md"
  crows = [r for s in summaries for r in condition_rows(s)]
  write_csv(out / "conditions.csv", crows)
  paths["conditions"] = out / "conditions.csv"
  page = [f"# {title}", "", _describe(info), "", "## Policies", "", markdown(prows)]
  for key, rows, heading in (("table_i", TABLE_I, "Table I (methods)"),
                             ("table_ii", TABLE_II, "Table II (ablations)")):
    cells, records = method_table({column: results}, rows)
    if not cells:
      continue
    (out / f"{key}.md").write_text(markdown(cells))
    write_csv(out / f"{key}.csv", records)
    write_json(out / f"{key}.json", records)
    paths[key] = out / f"{key}.md"
    page += [f"## {heading}", "", markdown(cells)]
  page += ["## Per condition", "", markdown(crows)]
  (out / "report.md").write_text("\n".join(page))
  paths["report"] = out / "report.md"
  return paths


def _describe(info: dict) -> str:
  keys = ("scene", "layout", "episodes", "seed", "episode_s", "infer_every_s", "execute_s",
          "ensemble", "devices", "wall_s", "robot_s_per_wall_s", "command")
  parts = [f"- {k}: {info[k]:.4g}" if isinstance(info[k], float) else f"- {k}: {info[k]}"
           for k in keys if k in info]
  parts.append(f"- success: at least {SUCCESS_POINTS} points (one fill and one dump); a blow-up is "
               "a failed episode with 0 points")
  return "\n".join(parts)


def load_results(out_dir) -> list:
  """An evaluation folder's episodes.csv and summary.json back as rollout.PolicyResults (the
  per-episode fields the summaries read; final positions are not stored), in policy order."""
  from egomimic_jax.eval import policies, rollout  # noqa: PLC0415 (only to rebuild results)

  out_dir = pathlib.Path(out_dir)
  order = [p["name"] for p in json.loads((out_dir / "summary.json").read_text())["policies"]]
  rows: dict = {n: [] for n in order}
  with open(out_dir / "episodes.csv", newline="") as f:
    for r in csv.DictReader(f):
      rows[r["policy"]].append(r)
  out = []
  for name in order:
    rs = sorted(rows[name], key=lambda r: int(r["episode"]))
    flag = lambda k: np.array([r[k] == "True" for r in rs])
    n = len(rs)
    out.append(rollout.PolicyResults(
        name=name, meta=dict(method=rs[0]["method"] if rs else ""),
        spec=policies.PolicySpec(kind="replay"),
        points=np.array([int(r["raw_points"]) for r in rs]),
        n_filled=flag("filled").astype(int), n_emptied=flag("emptied").astype(int),
        blowup=flag("blowup"), toy_pos=np.full((n, 3), np.nan), bowl_pos=np.full((n, 3), np.nan),
        qpos=np.full((n, 14), np.nan), labels=tuple(r["condition"] for r in rs), videos=[]))
  return out
