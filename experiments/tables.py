"""Table I and Table II from evaluation folders already written, a column each.

  python -m experiments.tables --out=sweeps/quick/tables \
    --columns="bowl (default):sweeps/quick/eval_default" \
    --columns="bowl (new):sweeps/quick/eval_new" \
    --columns="bowl (training scenes):sweeps/quick/eval_collected" \
    --columns="bowl (new placements):sweeps/quick/eval_random"

Each --columns=LABEL:EVAL_DIR names one experiments.evaluate (or sweep) output folder; the tables'
rows are methods (every seed of a method pooled), each column has its task's cells (bowl: points
and success; laundry: points, SR; groceries: points, SR, Open Bag), so folders of several tasks
make the paper's methods x tasks table. A LABEL given twice pools its folders into one column:
methods trained and evaluated in different sittings on the same episodes (the same task, scene,
layout, seed, episode count and length: eval/pooling.py checks, and refuses folders that differ):

  python -m experiments.tables --out=tables \
    --columns="bowl (default):sitting_a/eval_default" \
    --columns="bowl (default):sitting_b/eval_default"

Nothing is simulated: the folders' episodes.csv and summary.json are read back
(report.load_results). Writes table_i.{md,csv,json}, table_ii.{md,csv,json} (when its methods are
present) and paired.{md,csv,json} (in each column every two policies of the tables' methods on the
same episodes, a later row minus an earlier one: eval/paired.py) into --out and prints them.
"""

from __future__ import annotations

import pathlib

from absl import app, flags

from experiments import sweep


def define_flags() -> None:
  flags.DEFINE_multi_string("columns", [], "LABEL:EVAL_DIR (repeatable): the tables' columns.")
  flags.DEFINE_string("out", None, "Output folder.")


def main(argv) -> None:
  del argv
  F = flags.FLAGS
  columns = sweep.parse_columns(F.columns)
  if not columns:
    raise app.UsageError("--columns: expected at least one LABEL:EVAL_DIR")
  out = pathlib.Path(F.out)
  out.mkdir(parents=True, exist_ok=True)
  paths = sweep.write_tables(out, columns)
  if not paths:
    folders = [str(f) for fs in columns.values() for f in fs]
    raise SystemExit(f"no method of Table I or II in {', '.join(folders)}")


if __name__ == "__main__":
  define_flags()
  flags.mark_flags_as_required(["out"])
  app.run(main)
