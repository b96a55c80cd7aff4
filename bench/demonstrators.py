"""The scripted demonstrators the benchmarks drive: a task's scene and its expert, per embodiment.

  env, ex = demonstrators.make("laundry", "robot", opts)

"robot" is the task's teleoperator (sim/robot_expert.py, laundry_expert.py, groceries_expert.py),
"hand" the simulated human (sim/human_expert.py, human_laundry_expert.py,
human_groceries_expert.py). `opts`, a physics variant as bench_physics.py's --opt takes it, is
applied to the scene's models before the expert is built on them.
"""

from __future__ import annotations

from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import (groceries_env, groceries_expert, human_env, human_expert,
                              human_groceries_env, human_groceries_expert, human_laundry_env,
                              human_laundry_expert, laundry_env, laundry_expert, robot_expert)

import bench_physics  # bench/ is sys.path[0] when a benchmark runs

TASKS = ("bowl", "laundry", "groceries")
EMBODIMENTS = ("robot", "hand")
_MAKERS = {
    ("bowl", "robot"): (env_lib.make, robot_expert.BowlExpert),
    ("bowl", "hand"): (human_env.make, human_expert.HumanExpert),
    ("laundry", "robot"): (laundry_env.make, laundry_expert.LaundryExpert),
    ("laundry", "hand"): (human_laundry_env.make, human_laundry_expert.HumanLaundryExpert),
    ("groceries", "robot"): (groceries_env.make, groceries_expert.GroceriesExpert),
    ("groceries", "hand"): (human_groceries_env.make, human_groceries_expert.HumanGroceriesExpert),
}


def make(task: str, embodiment: str = "robot", opts: dict | None = None):
  """(env, expert) of `task` done by `embodiment`, the scene's models changed by `opts`."""
  if (task, embodiment) not in _MAKERS:
    raise ValueError(f"task {task!r}, embodiment {embodiment!r}: expected a task of {TASKS} "
                     f"and an embodiment of {EMBODIMENTS}")
  make_env, expert = _MAKERS[(task, embodiment)]
  env = bench_physics.with_options(make_env(), opts)
  return env, expert(env)
