"""PNG plots of evaluation summaries (matplotlib, the `plots` extra; Agg, no display needed).

  points_bars(summaries, "points.png")                       mean points per policy, 95% intervals
  scaling_curve(curve, reference, "scaling.png")             points vs human hours at fixed robot
                                                             hours, a baseline as a band
  training_curves([(name, curves)], "training.png")          L1 terms and total loss against step
                                                             of cotrain runs (train/metrics_file)

Each returns the path written, or None when matplotlib is not installed (reports then have tables
only).
"""

from __future__ import annotations

import itertools
import pathlib


def _pyplot():
  try:
    import matplotlib
  except ImportError:
    return None
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt  # noqa: PLC0415
  return plt


def _save(plt, fig, path) -> pathlib.Path:
  """Written beside the final name and renamed, so a killed run never leaves a cut PNG."""
  path = pathlib.Path(path)
  tmp = path.with_name(path.name + ".partial")
  try:
    fig.savefig(tmp, format="png")
    tmp.replace(path)
  finally:
    plt.close(fig)
    tmp.unlink(missing_ok=True)
  return path


def points_bars(summaries, path, title: str = "Mean points per episode (95% bootstrap CI)"):
  """summaries: report.summarize dicts -> a bar chart of points_mean with [lo, hi] error bars."""
  plt = _pyplot()
  if plt is None:
    return None
  names = [s["name"] for s in summaries]
  mean = [s["points_mean"] for s in summaries]
  err = [[s["points_mean"] - s["points_lo"] for s in summaries],
         [s["points_hi"] - s["points_mean"] for s in summaries]]
  fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(names) + 1.5), 3.6), dpi=120)
  ax.bar(range(len(names)), mean, yerr=err, capsize=4, color="#4878a8")
  ax.set_xticks(range(len(names)), names, rotation=20, ha="right")
  ax.set_ylabel("points")
  ax.set_title(title, fontsize=10)
  top = max([1.0] + [s["points_hi"] for s in summaries])
  ax.set_ylim(0, 1.15 * top)
  for i, s in enumerate(summaries):
    ax.text(i, s["points_hi"] + 0.02 * top, f"n={s['n']}", ha="center", va="bottom", fontsize=7)
  fig.tight_layout()
  return _save(plt, fig, path)


def scaling_curve(curve, path, reference=None, xlabel: str = "human data (hours)",
                  title: str = "Points vs human data at fixed robot data",
                  label: str | None = None):
  """curve: [(x, summary)] points against x (hours of human data); reference: (label, summary)
  drawn as a horizontal line with its interval band (e.g. ACT on the same total hours)."""
  plt = _pyplot()
  if plt is None:
    return None
  curve = sorted(curve, key=lambda c: c[0])
  xs = [c[0] for c in curve]
  mean = [c[1]["points_mean"] for c in curve]
  lo = [c[1]["points_lo"] for c in curve]
  hi = [c[1]["points_hi"] for c in curve]
  fig, ax = plt.subplots(figsize=(5.0, 3.6), dpi=120)
  ax.plot(xs, mean, "o-", color="#4878a8", label=label or curve[0][1].get("method", "policy"))
  ax.fill_between(xs, lo, hi, color="#4878a8", alpha=0.25)
  if reference is not None:
    label, s = reference
    ax.axhline(s["points_mean"], color="#c44e52", ls="--", label=label)
    ax.axhspan(s["points_lo"], s["points_hi"], color="#c44e52", alpha=0.15)
  ax.set_xlabel(xlabel)
  ax.xaxis.set_major_locator(plt.MaxNLocator(6))  # short labels even for fractions of an hour
  ax.set_ylabel("mean points per episode")
  ax.set_title(title, fontsize=10)
  ax.set_ylim(bottom=0)
  ax.legend(fontsize=8)
  fig.tight_layout()
  return _save(plt, fig, path)


def _label(name: str, stage: str, n_stages: int) -> str:
  return name if n_stages == 1 else f"{name} ({stage})"


def training_curves(runs, path, title: str = "Training curves", stages=None):
  """runs: [(name, read_metrics(run))] -> two log-scale panels against step: every L1 term the
  runs log (normalized-action L1 of each head: robot joints, robot pose, hand pose) and the total
  loss. stages: only these stages (default: every stage of every run; MimicPlay has two)."""
  plt = _pyplot()
  if plt is None:
    return None
  fig, (ax_l1, ax_loss) = plt.subplots(1, 2, figsize=(10.0, 3.8), dpi=110)
  colors = itertools.cycle(plt.rcParams["axes.prop_cycle"].by_key()["color"])
  for name, curves in runs:
    chosen = [st for st in curves if stages is None or st in stages]
    for stage in chosen:
      series = curves[stage]
      label = _label(name, stage, len(chosen))
      for key in sorted(k for k in series if "l1" in k.split("/")[-1]):
        steps, values = series[key]
        ax_l1.plot(steps, values, color=next(colors), label=f"{label}: {key}")
      if "loss" in series:
        steps, values = series["loss"]
        ax_loss.plot(steps, values, label=label)
  for ax, sub in ((ax_l1, "L1 of normalized actions (train batches)"), (ax_loss, "total loss")):
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_title(sub, fontsize=10)
    ax.grid(alpha=0.3)
    if ax.lines:
      ax.legend(fontsize=7)
  fig.suptitle(title, fontsize=10)
  fig.tight_layout()
  return _save(plt, fig, path)
