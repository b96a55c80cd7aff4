"""Train a policy: EgoMimic co-training, its baselines and ablations, by config switch.

  python -m experiments.cotrain --config=bowl.py --workdir=runs/bowl_egomimic
  python -m experiments.cotrain --config=bowl.py:smoke --workdir=/tmp/smoke  # CPU; builds its data
  python -m experiments.cotrain --config=bowl.py --config.method=mimicplay --config.train.steps=2000

Methods: egomimic_jax/train/methods.py; the loop and the run directory: egomimic_jax/train/loop.py.
Rerunning with the same --workdir resumes from the last checkpoint.
"""

from __future__ import annotations

import logging
import sys

from absl import app, flags
from ml_collections import config_flags

from experiments import config_loading

_CONFIG = config_flags.DEFINE_config_file("config", None, "Task config (bowl.py[:smoke]).")
_WORKDIR = flags.DEFINE_string("workdir", None, "Run directory (created; resumed if it exists).")


def main(argv):
  del argv
  from egomimic_jax.train import loop  # after flag parsing: importing JAX code may touch devices
  # The run's own messages at INFO; orbax's per-file INFO lines would bury them.
  logging.getLogger().setLevel(logging.WARNING)
  logging.getLogger("egomimic_jax").setLevel(logging.INFO)
  from experiments import sim_data  # noqa: PLC0415
  summary = loop.train(sim_data.resolve(_CONFIG.value), _WORKDIR.value)
  for r in summary["stages"]:
    final = r["final"]
    sps = f"{r['steps_per_s']:.2f} steps/s" if r["steps_per_s"] else "n/a"
    print(f"{r['stage']}: {r['steps']} steps, loss {final.get('loss', float('nan')):.4f}, {sps}")
  print(f"run directory: {_WORKDIR.value} (summary.md, metrics.jsonl, checkpoints/)")


if __name__ == "__main__":
  flags.mark_flags_as_required(["config", "workdir"])
  app.run(main, argv=config_loading.resolve_argv(sys.argv))
