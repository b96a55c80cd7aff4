"""Groceries: open the bag by its handle (left arm) and put three packs of chips in (right arm).

The same fields as bowl.py (training, model and data are bowl.py's, unchanged); what differs is the
task, its episode length and the collection-time defaults, which follow the paper's Groceries rates:
300 robot demonstrations in 300 minutes (60 s each: a 30 s episode plus 30 s to take the packs out
and close the bag again) and 160 human demonstrations in 80 minutes (30 s each: a 10 s recording,
in which the simulated person has all three packs in after 5 s (median), plus a 20 s reset).

Collect robot demonstrations (the bimanual scripted teleoperator, ALOHA HDF5):
  python -m experiments.collect --config=groceries.py --embodiment=robot --episodes=100 --out=data/groceries/robot
A CPU-sized run (2 episodes of 6 s at small images, mostly compilation; 6 s leaves time to open
the bag only, so 0-1 points):
  python -m experiments.collect --config=groceries.py:smoke --embodiment=robot --episodes=2 --out=data/smoke_groceries

Build the robot dataset (robot_dataset/groceries; episodes of another task are skipped):
  python -m data_pipelines.build --config=groceries.py --robot=data/groceries/robot --out=data/tfds
Evaluate trained policies (50 episodes: the 10 bag positions x 5, egomimic_jax/eval/
conditions.make_groceries; 30 s each; points, SR = all 3 packs in, Open Bag, packs in the bag):
  python -m experiments.evaluate --config=groceries.py --checkpoints=runs/groceries_act \
    --out=results/groceries
Collect human demonstrations (the simulated person: the left hand holds the bag open by its
handle, the right packs; Aria MPS folders):
  python -m experiments.collect --config=groceries.py --embodiment=hand --episodes=100 --out=data/groceries/aria
Whole tables: python -m experiments.sweep --config=groceries.py ... (Table I's Groceries points,
SR, Open Bag).
Its columns of a whole Table I in one sitting on one GPU (bowl.py's quick sizes, its own 64 + 64
episodes; the folder then goes into the bowl sweep's --columns):
  python -m experiments.sweep --config=groceries.py:quick \
    --methods=act,mimicplay,egomimic_no_human,egomimic --parallel=4 --out=sweeps/quick_groceries

Expected: the teleoperator packs all three (SR) in 98 of 100 MJX episodes of 30 s in the scene
as it is (solver tolerance 1e-6; Wilson 95% 93-99%), opens the bag in all 100, 3.98 points per
episode (docs/results/groceries_quality_mjx_cpu_n100_tol1e-6.json, bench/expert_quality.py --task
groceries).
The bag stands at one of the paper's 10 positions (sim/groceries_env.BAG_POSITIONS), drawn per
episode; evaluation visits all 10.
"""

from __future__ import annotations

import ml_collections

from experiments.configs import bowl


def get_config(arg: str | None = None) -> ml_collections.ConfigDict:
  if arg not in (None, "", "smoke", "quick"):
    raise ValueError(f"groceries.py: unknown variant {arg!r}; expected '', 'smoke' or 'quick'")
  c = bowl.get_config(arg)
  c.task = "groceries"
  c.env.episode_s = 6.0 if arg == "smoke" else 30.0
  c.collect.reset_overhead_s = 300 * 60 / 300 - 30.0  # 30 s: the paper's 300 demos in 300 min
  c.collect.hand.episode_s = 4.0 if arg == "smoke" else 10.0
  c.collect.hand.reset_overhead_s = 80 * 60 / 160 - 10.0  # 20 s: 160 demos in 80 min
  return c
