"""Evaluation conditions: which scene each evaluated episode starts from.

The paper evaluates each task on a few fixed object placements, 5 rollouts each. Here a condition
is one episode's reset: an rng key (templates, colors, yaws, light, mount, arm noise) and a layout,
the placement the task's `reset(rng, layout)` takes:

  bowl       `make`: the bowl's and the toy's table positions (2, 2), a 3 x 3 grid (45 = 9 x 5)
  laundry    `make_laundry`: the shirt's (x, y, yaw) (3,), 8 poses (40 = 8 x 5)
  groceries  `make_groceries`: the bag's (x, y) (2,), its 10 positions (50 = 10 x 5)

For every task the layout argument is one of

  grid    episode i stands on placement i mod C of the task's C placements (the bowl: BOWL_GRID's
          3 bowl spots x 3 toy spots); its rng key still varies everything else
  random  the layout is drawn from the key, as in data collection
  collected  episode i starts from the scene of robot-collection episode i of the same seed
          (`collection_keys`, experiments/collect.py): the training scenes, for a policy's
          success on what it was trained on beside its success on new scenes

Every policy of one evaluation sees the same conditions (a paired comparison: differences between
policies are not differences between scenes). Keys are fold_in(key(seed), i), so episode i of a
larger evaluation is episode i of a smaller one ("collected": the reset half of collection's key).
"""

from __future__ import annotations

import dataclasses
import itertools

import jax
import numpy as np

from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import groceries_env, objects

# World (x, y) m of the table spots. Bowls stand in front of the right arm's shoulder
# (-0.02, -0.22), toys toward the middle of the table; every bowl spot is far enough from every
# toy spot for the largest bowl and toy (`check_grid`).
BOWL_SPOTS = ((0.30, -0.32), (0.40, -0.26), (0.30, -0.16))
TOY_SPOTS = ((0.22, 0.06), (0.36, 0.08), (0.48, 0.00))
LAYOUTS = ("grid", "random", "collected")


@dataclasses.dataclass(frozen=True)
class Grid:
  """Cells: every (bowl spot, toy spot) pair; cell c = bowl c // len(toys), toy c % len(toys)."""
  bowl_spots: tuple = BOWL_SPOTS
  toy_spots: tuple = TOY_SPOTS

  @property
  def cells(self) -> np.ndarray:
    """(C, 2, 2) float32: per cell the bowl's and the toy's (x, y)."""
    return np.array([[b, t] for b, t in itertools.product(self.bowl_spots, self.toy_spots)],
                    np.float32)

  def label(self, c: int) -> str:
    nt = len(self.toy_spots)
    return f"bowl{c // nt}-toy{c % nt}"


BOWL_GRID = Grid()


def check_grid(grid: Grid, cfg: env_lib.EnvConfig = env_lib.EnvConfig()) -> None:
  """Raises ValueError naming the first cell that the area or the gap rules out, for the largest
  bowl and toy templates (the rules env._sample_layout draws by)."""
  rim = max(b.rim_radius for b in objects.BOWLS) + 0.01
  half = max(t.half_extent_x for t in objects.TOYS)
  lo, hi = np.array([cfg.area_x[0], cfg.area_y[0]]), np.array([cfg.area_x[1], cfg.area_y[1]])
  for c, (b, t) in enumerate(grid.cells):
    if np.any(b < lo + rim) or np.any(b > hi - rim):
      raise ValueError(f"grid cell {c} ({grid.label(c)}): bowl at {b.tolist()} puts its rim "
                       f"outside the area x {cfg.area_x}, y {cfg.area_y}")
    if np.any(t < lo + 0.03) or np.any(t > hi - 0.03):
      raise ValueError(f"grid cell {c} ({grid.label(c)}): toy at {t.tolist()} is outside the area")
    need = rim + half + cfg.min_separation
    if np.linalg.norm(b - t) <= need:
      raise ValueError(f"grid cell {c} ({grid.label(c)}): bowl and toy "
                       f"{np.linalg.norm(b - t):.3f} m apart; expected more than {need:.3f} m")


@dataclasses.dataclass(frozen=True)
class Conditions:
  """N episodes' starts. keys (N,) rng keys; layouts (N, ...) float32 the task's placement (bowl
  (N, 2, 2) bowl, toy (x, y); laundry (N, 3) shirt x, y, yaw; groceries (N, 2) bag x, y; world m,
  rad; NaN: drawn from the key); labels (N,) the condition each episode belongs to ("bowl0-toy2",
  "bag3-x0.27-y+0.06", or "random"), the unit of the per-condition breakdown; seed, layout: how
  they were made."""
  keys: jax.Array
  layouts: np.ndarray
  labels: tuple
  seed: int
  layout: str

  def __len__(self) -> int:
    return len(self.labels)

  def take(self, index) -> "Conditions":
    index = np.asarray(index)
    return Conditions(self.keys[index], self.layouts[index],
                      tuple(self.labels[i] for i in index), self.seed, self.layout)


def collection_keys(seed: int, ids):
  """Robot-collection episodes `ids` (N,) of seed `seed` -> (reset keys (N,), teleoperator keys
  (N,)): the two halves of fold_in(key(seed), i). env.reset(reset key) is the scene episode i was
  recorded in."""
  base = jax.random.key(seed)
  keys = jax.vmap(lambda i: jax.random.split(jax.random.fold_in(base, i)))(np.asarray(ids))
  return keys[:, 0], keys[:, 1]


def _episode_keys(episodes: int, seed: int, layout: str):
  """(episodes,) reset keys of episodes 0..episodes-1 (fold_in of the seed; "collected": the reset
  half of collection's key), after checking the request."""
  if layout not in LAYOUTS:
    raise ValueError(f"layout {layout!r}: expected one of {LAYOUTS}")
  if episodes < 1:
    raise ValueError(f"episodes={episodes}: expected at least 1")
  if layout == "collected":
    return collection_keys(seed, np.arange(episodes))[0]
  base = jax.random.key(seed)
  return jax.vmap(lambda i: jax.random.fold_in(base, i))(np.arange(episodes))


def make(episodes: int, seed: int = 0, layout: str = "grid", grid: Grid = BOWL_GRID) -> Conditions:
  """Conditions of episodes 0..episodes-1 (module docstring)."""
  keys = _episode_keys(episodes, seed, layout)
  if layout != "grid":
    return Conditions(keys, np.full((episodes, 2, 2), np.nan, np.float32),
                      (layout,) * episodes, seed, layout)
  check_grid(grid)
  cells = np.arange(episodes) % len(grid.cells)
  return Conditions(keys, grid.cells[cells], tuple(grid.label(c) for c in cells), seed, layout)


# Laundry: the paper evaluates on 8 combinations of shirt positions. Here 4 shirt centers (2 depths
# x 2 sides) x 2 rotations (+-20 degrees), all inside LaundryEnv's center range at that yaw; a
# layout is (x, y, yaw) of the shirt (laundry_env.reset's `layout`).
LAUNDRY_LAYOUTS = np.array([(x, y, yaw) for x in (0.375, 0.415) for y in (-0.05, 0.05)
                            for yaw in (-0.35, 0.35)], np.float32)


def laundry_label(c: int) -> str:
  x, y, yaw = LAUNDRY_LAYOUTS[c]
  return f"shirt{c}-{'near' if x < 0.395 else 'far'}-{'right' if y < 0 else 'left'}-yaw{yaw:+.2f}"


def make_laundry(episodes: int, seed: int = 0, layout: str = "grid") -> Conditions:
  """Laundry conditions of episodes 0..episodes-1: "grid" puts episode i on LAUNDRY_LAYOUTS[i mod
  8] (N = 40 is 8 x 5), "random" draws the shirt's pose from the key. Layouts (N, 3)."""
  return _on_layouts(episodes, seed, layout, LAUNDRY_LAYOUTS, laundry_label)


def _on_layouts(episodes: int, seed: int, layout: str, table: np.ndarray, label) -> Conditions:
  """Episode i on table[i mod len(table)] ("grid", labelled label(cell)), or NaN layouts of the
  table's width, drawn from the key ("random", "collected")."""
  keys = _episode_keys(episodes, seed, layout)
  if layout != "grid":
    return Conditions(keys, np.full((episodes, table.shape[1]), np.nan, np.float32),
                      (layout,) * episodes, seed, layout)
  cells = np.arange(episodes) % len(table)
  return Conditions(keys, table[cells], tuple(label(c) for c in cells), seed, layout)


# Groceries: the paper evaluates with the bag at 10 positions. A layout is the bag's world (x, y)
# (groceries_env.reset's `layout`; NaN: drawn among the positions from the key).
GROCERIES_LAYOUTS = groceries_env.BAG_POSITIONS


def groceries_label(c: int) -> str:
  x, y = GROCERIES_LAYOUTS[c]
  return f"bag{c}-x{x:.2f}-y{y:+.2f}"


def make_groceries(episodes: int, seed: int = 0, layout: str = "grid") -> Conditions:
  """Groceries conditions of episodes 0..episodes-1: "grid" puts episode i's bag on
  BAG_POSITIONS[i mod 10] (N = 50 is 10 x 5), "random" draws the position from the key (the
  packs' placement always comes from the key). Layouts (N, 2)."""
  return _on_layouts(episodes, seed, layout, GROCERIES_LAYOUTS, groceries_label)


MAKERS = {"bowl": make, "laundry": make_laundry, "groceries": make_groceries}
PLACEMENTS = {"bowl": len(BOWL_GRID.cells), "laundry": len(LAUNDRY_LAYOUTS),
              "groceries": len(GROCERIES_LAYOUTS)}
ROLLOUTS_PER_PLACEMENT = 5  # the paper's


def default_episodes(task: str) -> int:
  """The paper's protocol: 5 rollouts on each placement (bowl 45, laundry 40, groceries 50)."""
  return ROLLOUTS_PER_PLACEMENT * PLACEMENTS[_task(task)]


def for_task(task: str, episodes: int | None = None, seed: int = 0,
             layout: str = "grid") -> Conditions:
  """The task's conditions (`make`, `make_laundry` or `make_groceries`); episodes None: the
  paper's protocol (`default_episodes`)."""
  episodes = default_episodes(task) if episodes is None else episodes
  return MAKERS[_task(task)](episodes, seed, layout)


def _task(task: str) -> str:
  if task not in MAKERS:
    raise ValueError(f"task {task!r}: expected one of {tuple(MAKERS)}")
  return task
