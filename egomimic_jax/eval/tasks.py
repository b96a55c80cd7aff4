"""What an evaluation measures in each task: per-episode metrics, read from the task's state inside
jit at the end of an episode, and how reports summarize them.

Every task's episodes have points (the task's own count) and a success flag; beside them each task
has stage flags (reported as rates with Wilson intervals) and counts (reported as means with
bootstrap intervals):

  task       success (SR)                         flags                                  counts
  bowl       at least 2 points (a fill and a      filled, emptied (at least once)        -
             dump: the task is continuous)
  laundry    all 3 stages                         right_sleeve, left_sleeve, fold_in_half -
                                                  (each stage scored; sim/laundry_task.py)
  groceries  all 3 packs in the bag               open_bag (the handle held up)           packs

A physical blow-up is a failed episode: the reports (eval/report.py) count it with 0 points, no
flag and no success. Table I/II cells per task follow the paper's Table I: the bowl's points and
success, Laundry's points and SR, Groceries' points, SR and Open Bag.

  m = final_metrics(env, state)    # jit: dict of (...) arrays of a batch of final states
"""

from __future__ import annotations

import dataclasses

from egomimic_jax.sim import worlds

BOWL_SUCCESS_POINTS = 2


@dataclasses.dataclass(frozen=True)
class TaskMetrics:
  """How one task's episodes are reported. flags/counts: per-episode keys of `final_metrics`
  besides points and success; table: (key, column label) of its Table I/II cells, "points" or a
  flag; success_rule: one sentence for the report."""
  name: str
  title: str
  flags: tuple[str, ...]
  counts: tuple[str, ...]
  table: tuple[tuple[str, str], ...]
  success_rule: str


TASKS = {
    "bowl": TaskMetrics(
        "bowl", "Continuous Object-in-Bowl", ("filled", "emptied"), (),
        (("points", "points"), ("success", "success")),
        f"at least {BOWL_SUCCESS_POINTS} points (one fill and one dump)"),
    "laundry": TaskMetrics(
        "laundry", "Laundry", ("right_sleeve", "left_sleeve", "fold_in_half"), (),
        (("points", "points"), ("success", "SR")),
        "all 3 stages folded (right sleeve, left sleeve, in half)"),
    "groceries": TaskMetrics(
        "groceries", "Groceries", ("open_bag",), ("packs",),
        (("points", "points"), ("success", "SR"), ("open_bag", "Open Bag")),
        "all 3 packs in the bag"),
}


def get(task: str) -> TaskMetrics:
  if task not in TASKS:
    raise ValueError(f"task {task!r}: expected one of {tuple(TASKS)}")
  return TASKS[task]


def final_metrics(env, s) -> dict:
  """Per-episode metrics of final states s (any batch shape (...)) of `env`'s task -> dict of
  (...) arrays: points int32, blowup bool, t int32, qpos (..., 14), success bool, the task's flags
  (bool) and counts (int32), and task extras: bowl n_filled, n_emptied, toy_pos, bowl_pos
  (..., 3) world; laundry stage_t (..., 3) control step each stage was scored (-1 not);
  groceries packed (..., 3) bool, bag_xy (..., 2) world."""
  task = s.task
  out = dict(points=task.points, blowup=s.blowup, t=s.t, qpos=s.data.qpos[..., env.qadr14])
  name = worlds.task_of(env.cfg)
  if name == "bowl":
    out.update(success=task.points >= BOWL_SUCCESS_POINTS, filled=task.n_filled >= 1,
               emptied=task.n_emptied >= 1, n_filled=task.n_filled, n_emptied=task.n_emptied,
               toy_pos=s.data.xpos[..., env.toy_body, :],
               bowl_pos=s.data.xpos[..., env.bowl_body, :])
  elif name == "laundry":
    done = task.stage_t >= 0
    out.update(success=task.success, right_sleeve=done[..., 0], left_sleeve=done[..., 1],
               fold_in_half=done[..., 2], stage_t=task.stage_t)
  else:
    out.update(success=task.success, open_bag=task.opened, packs=task.n_packed,
               packed=task.packed, bag_xy=s.bag_xy)
  return out


def episode_keys(task: str) -> tuple[str, ...]:
  """The per-episode keys of `final_metrics` that reports read and episodes.csv stores."""
  t = get(task)
  return ("success",) + t.flags + t.counts

