"""Reading a run's metrics.jsonl back: one series per stage and metric, resumes folded in.

  curves = read_metrics("runs/act/metrics.jsonl")
  steps, l1 = curves["policy"]["robot/l1_joints"]      # (N,) int64, (N,) float64, steps ascending

The loop appends one line per log interval ({"stage", "step", scalar...}). A run killed after its
last checkpoint and resumed logs the steps in between a second time; a run resumed to more steps
(--config.train.steps=N in the same workdir, or a copy of it) appends after the old lines. For
every (stage, step) the line written last wins, so a resumed run reads as one clean curve.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np


class MetricsFileError(ValueError):
  """A metrics.jsonl line that is not a log record; the message names file, line and field."""


def read_metrics(path) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
  """path: a metrics.jsonl or the run folder holding one -> {stage: {metric: (steps, values)}}.

  Only numeric metrics are kept (non-finite values stay, as NaN/inf, so a plot shows the gap);
  a metric missing from some lines has only the steps that logged it.
  """
  path = pathlib.Path(path)
  if path.is_dir():
    path = path / "metrics.jsonl"
  if not path.is_file():
    raise FileNotFoundError(f"{path}: no metrics.jsonl (expected a cotrain run folder)")
  records: dict[str, dict[int, dict]] = {}  # stage -> step -> record; stages in logged order
  lines = path.read_text().split("\n")
  for n, line in enumerate(lines, 1):
    if not line.strip():
      continue
    try:
      rec = json.loads(line)
    except json.JSONDecodeError as e:
      if n == len(lines):  # no newline after it: a line cut by a kill (or still being written)
        break
      raise MetricsFileError(f"{path}, line {n}: not JSON ({e.msg})") from None
    if not isinstance(rec, dict):
      raise MetricsFileError(f"{path}, line {n}: expected a JSON object, got {type(rec).__name__}")
    for field, kind in (("stage", str), ("step", int)):
      if not isinstance(rec.get(field), kind) or isinstance(rec.get(field), bool):
        raise MetricsFileError(f"{path}, line {n}, field {field!r}: expected {kind.__name__}, "
                               f"got {rec.get(field)!r}")
    records.setdefault(rec["stage"], {})[rec["step"]] = rec
  out = {}
  for stage, by_step in records.items():
    series: dict[str, tuple[list, list]] = {}
    for step in sorted(by_step):
      for k, v in by_step[step].items():
        if k in ("stage", "step") or isinstance(v, bool) or not isinstance(v, (int, float)):
          continue
        steps, values = series.setdefault(k, ([], []))
        steps.append(step)
        values.append(float(v))
    out[stage] = {k: (np.asarray(st, np.int64), np.asarray(v, np.float64))
                  for k, (st, v) in series.items()}
  return out
