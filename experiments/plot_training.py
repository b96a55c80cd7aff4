"""Training curves of cotrain runs as one PNG: every L1 term and the total loss against step.

  python -m experiments.plot_training --runs=runs/act,runs/egomimic --out=training.png
  python -m experiments.plot_training --runs=runs/mimicplay --stages=lowlevel --out=lowlevel.png

--runs are cotrain run folders (their metrics.jsonl; a resumed run reads as one curve, the line
logged last winning for a step logged twice); --names labels them (default: folder names).
Needs matplotlib (the `plots` extra).
"""

from __future__ import annotations

import pathlib

from absl import app, flags

from egomimic_jax.eval import plots
from egomimic_jax.train import metrics_file


def define_flags() -> None:
  """The command line's flags (defined only when run as a script, so importing `plot` next to
  other entry points defines nothing)."""
  flags.DEFINE_list("runs", None, "Cotrain run folders (or metrics.jsonl files).")
  flags.DEFINE_list("names", None, "Legend names of the runs (default: folder names).")
  flags.DEFINE_list("stages", None, "Only these stages (default: all).")
  flags.DEFINE_string("title", "Training curves", "Figure title.")
  flags.DEFINE_string("out", "training.png", "PNG to write.")


def plot(runs, out, names=None, stages=None, title: str = "Training curves") -> pathlib.Path:
  """runs: run folders -> the PNG written at out (ValueError on a names/runs mismatch, a stage
  no run has, or no matplotlib)."""
  paths = [pathlib.Path(r) for r in runs]
  names = list(names) if names else [p.parent.name if p.is_file() else p.name for p in paths]
  if len(names) != len(paths):
    raise ValueError(f"--names has {len(names)} entries for {len(paths)} runs")
  curves = [(n, metrics_file.read_metrics(p)) for n, p in zip(names, paths)]
  if stages:
    missing = [s for s in stages if not any(s in c for _, c in curves)]
    if missing:
      have = sorted({s for _, c in curves for s in c})
      raise ValueError(f"--stages {missing}: no run logged them (stages present: {have})")
  written = plots.training_curves(curves, out, title=title, stages=stages)
  if written is None:
    raise ValueError("matplotlib is not installed: pip install -e '.[plots]'")
  return written


def main(argv) -> None:
  del argv
  F = flags.FLAGS
  if not F.runs:
    raise app.UsageError("--runs is required")
  print(plot(F.runs, F.out, F.names, F.stages, F.title))


if __name__ == "__main__":
  define_flags()
  app.run(main)
