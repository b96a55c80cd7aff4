"""Evaluation of the three tasks without simulation: conditions, the per-episode metrics of
hand-made task states, reports and Table I/II columns per task, and the commands' task settings."""

import csv
import json
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from egomimic_jax.eval import conditions, policies, report, rollout, tasks
from egomimic_jax.sim import env as env_lib
from egomimic_jax.sim import bowl_task, groceries_env, groceries_task, laundry_env, laundry_task
from egomimic_jax.sim import worlds


# ---- worlds and conditions ----------------------------------------------------------------------

def test_env_configs_by_task():
  assert worlds.task_of(worlds.env_config("bowl")) == "bowl"
  heldout = worlds.env_config("laundry", episode_s=8.0, shirt_colors="heldout")
  assert isinstance(heldout, laundry_env.LaundryEnvConfig) and heldout.shirt_colors == "heldout"
  assert worlds.task_of(heldout) == "laundry" and heldout.episode_steps == 400
  assert worlds.task_of(worlds.env_config("groceries")) == "groceries"
  with pytest.raises(ValueError, match="no field shirt_colors"):
    worlds.env_config("groceries", shirt_colors="heldout")
  with pytest.raises(ValueError, match="task 'kitchen'"):
    worlds.env_config("kitchen")


def test_groceries_conditions_cover_the_ten_bag_positions():
  c = conditions.make_groceries(50)
  assert c.layouts.shape == (50, 2) and len(set(c.labels)) == 10
  assert all(c.labels.count(l) == 5 for l in set(c.labels))
  np.testing.assert_array_equal(c.layouts[:10], groceries_env.BAG_POSITIONS)
  np.testing.assert_array_equal(c.layouts[13], groceries_env.BAG_POSITIONS[3])
  assert c.labels[3] == "bag3-x0.27-y+0.06"
  small = conditions.make_groceries(4, seed=2)  # episode i is episode i of a larger evaluation
  np.testing.assert_array_equal(jax.random.key_data(small.keys),
                                jax.random.key_data(conditions.make_groceries(12, seed=2).keys[:4]))
  r = conditions.make_groceries(3, layout="random")
  assert np.all(np.isnan(r.layouts)) and r.labels == ("random",) * 3
  with pytest.raises(ValueError, match="layout 'rows'"):
    conditions.make_groceries(3, layout="rows")


def test_collected_layout_replays_the_collections_reset_keys():
  """Episode i of layout "collected", seed S, resets from the first half of split(fold_in(key(S),
  i)), the key experiments/collect.py resets its episode i from; the placement comes from the key."""
  for task in worlds.TASKS:
    c = conditions.for_task(task, 5, seed=4, layout="collected")
    assert c.labels == ("collected",) * 5 and np.all(np.isnan(c.layouts))
    want = [jax.random.split(jax.random.fold_in(jax.random.key(4), i))[0] for i in range(5)]
    np.testing.assert_array_equal(jax.random.key_data(c.keys),
                                  jax.random.key_data(jnp.stack(want)))
  reset_keys, expert_keys = conditions.collection_keys(4, [3, 1])
  np.testing.assert_array_equal(jax.random.key_data(reset_keys),
                                jax.random.key_data(c.keys[np.array([3, 1])]))
  assert not np.array_equal(jax.random.key_data(expert_keys), jax.random.key_data(reset_keys))
  assert not np.array_equal(jax.random.key_data(conditions.make(5, seed=4, layout="random").keys),
                            jax.random.key_data(c.keys))  # "random" draws other scenes


def test_conditions_for_task_follow_the_paper_protocol():
  assert {t: conditions.default_episodes(t) for t in worlds.TASKS} == dict(
      bowl=45, laundry=40, groceries=50)
  assert conditions.for_task("laundry").layouts.shape == (40, 3)
  assert conditions.for_task("bowl", 9).layouts.shape == (9, 2, 2)
  assert len(conditions.for_task("groceries", 7, layout="random")) == 7
  with pytest.raises(ValueError, match="task 'kitchen'"):
    conditions.for_task("kitchen")


def test_groceries_layouts_place_the_bag():
  """reset's layout of a grid condition is the bag's position (bag_xy_of, no physics)."""
  env = groceries_env.make()
  c = conditions.make_groceries(10)
  xy = jax.vmap(env.bag_xy_of)(c.keys, jnp.asarray(c.layouts))
  np.testing.assert_allclose(np.asarray(xy), groceries_env.BAG_POSITIONS)


# ---- per-episode metrics of hand-made states ----------------------------------------------------

@struct.dataclass
class _Data:
  qpos: jax.Array
  xpos: jax.Array


@struct.dataclass
class _State:
  """The fields of an env state that final_metrics reads."""
  task: object
  blowup: jax.Array
  t: jax.Array
  data: _Data
  bag_xy: jax.Array


def _state(env_cfg, task_state, n):
  """A stand-in batch of n final env states: the task state, blow-up (the last), joints."""
  data = _Data(qpos=jnp.arange(n * 40, dtype=jnp.float32).reshape(n, 40),
               xpos=jnp.zeros((n, 30, 3)))
  return _State(task=task_state, blowup=jnp.zeros(n, bool).at[-1].set(True),
                t=jnp.full(n, 7, jnp.int32), data=data, bag_xy=jnp.ones((n, 2)))


def _env(env_cfg):
  return types.SimpleNamespace(cfg=env_cfg, qadr14=np.arange(3, 17), toy_body=1, bowl_body=2)


def test_laundry_metrics_from_the_stages():
  # Episodes: nothing; right sleeve; both sleeves; all three; all three but blown up.
  stage_t = jnp.array([[-1, -1, -1], [90, -1, -1], [90, 200, -1], [90, 200, 400], [90, 200, 400]])
  s = laundry_task.LaundryTaskState(points=jnp.sum(stage_t >= 0, 1).astype(jnp.int32),
                                    count=jnp.zeros((5, 3), jnp.int32), stage_t=stage_t)
  env = _env(laundry_env.LaundryEnvConfig())
  m = jax.jit(lambda st: tasks.final_metrics(env, st))(_state(env.cfg, s, 5))
  np.testing.assert_array_equal(m["success"], [False, False, False, True, True])
  np.testing.assert_array_equal(m["right_sleeve"], [False, True, True, True, True])
  np.testing.assert_array_equal(m["left_sleeve"], [False, False, True, True, True])
  np.testing.assert_array_equal(m["fold_in_half"], [False, False, False, True, True])
  np.testing.assert_array_equal(m["qpos"][1], np.arange(40, 80)[3:17])
  summary = report.summarize(_from_metrics("laundry", m))
  assert summary["success_rate"] == pytest.approx(1 / 5)  # the blow-up is a failure
  assert summary["right_sleeve_rate"] == pytest.approx(3 / 5)
  assert summary["points_mean"] == pytest.approx((0 + 1 + 2 + 3 + 0) / 5)
  assert summary["blowups"] == 1


def test_groceries_success_needs_all_three_packs():
  # Episodes: nothing; Open Bag; Open Bag + 2 packs (3 points, no success); 3 packs; blown up.
  opened = jnp.array([False, True, True, True, True])
  packed = jnp.array([[0, 0, 0], [0, 0, 0], [1, 0, 1], [1, 1, 1], [1, 1, 1]], bool)
  s = groceries_task.GroceriesTaskState(
      points=(opened.astype(jnp.int32) + packed.sum(1)).astype(jnp.int32), opened=opened,
      packed=packed, open_count=jnp.zeros(5, jnp.int32), in_count=jnp.zeros((5, 3), jnp.int32))
  env = _env(groceries_env.GroceriesConfig())
  m = tasks.final_metrics(env, _state(env.cfg, s, 5))
  np.testing.assert_array_equal(m["points"], [0, 1, 3, 4, 4])
  np.testing.assert_array_equal(m["success"], [False, False, False, True, True])
  np.testing.assert_array_equal(m["packs"], [0, 0, 2, 3, 3])
  summary = report.summarize(_from_metrics("groceries", m))
  assert summary["success_rate"] == pytest.approx(1 / 5)
  assert summary["open_bag_rate"] == pytest.approx(3 / 5)
  assert summary["packs_mean"] == pytest.approx(5 / 5)
  assert summary["packs_lo"] <= summary["packs_mean"] <= summary["packs_hi"]


def test_bowl_metrics_keep_success_at_two_points():
  s = bowl_task.BowlTaskState.initial()
  s = jax.tree.map(lambda x: jnp.stack([x] * 3), s)
  s = s.replace(points=jnp.array([1, 2, 2]), n_filled=jnp.array([1, 1, 1]),
                n_emptied=jnp.array([0, 1, 1]))
  env = _env(env_lib.EnvConfig())
  m = tasks.final_metrics(env, _state(env.cfg, s, 3))
  np.testing.assert_array_equal(m["success"], [False, True, True])
  np.testing.assert_array_equal(m["emptied"], [False, True, True])
  assert m["toy_pos"].shape == (3, 3)
  assert report.summarize(_from_metrics("bowl", m))["success_rate"] == pytest.approx(1 / 3)


def _from_metrics(task, m, name="p", method="egomimic", labels=None):
  """PolicyResults of final_metrics' output (one policy)."""
  m = {k: np.asarray(v) for k, v in m.items()}
  n = len(m["points"])
  return rollout.PolicyResults(
      name=name, meta=dict(method=method), spec=policies.PolicySpec(kind="replay"),
      points=m.pop("points"), blowup=m.pop("blowup"), qpos=m.pop("qpos"),
      labels=tuple(labels or [f"c{i % 2}" for i in range(n)]), videos=[], task=task,
      metrics={k: v for k, v in m.items() if k != "t"})


def _results(task, name, method, points, success, flags=None, counts=None, blowup=None):
  n = len(points)
  t = tasks.get(task)
  metrics = dict(success=np.asarray(success, bool))
  metrics.update({k: np.asarray((flags or {}).get(k, np.zeros(n)), bool) for k in t.flags})
  metrics.update({k: np.asarray((counts or {}).get(k, np.zeros(n)), int) for k in t.counts})
  return rollout.PolicyResults(
      name=name, meta=dict(method=method), spec=policies.PolicySpec(kind="replay"),
      points=np.asarray(points), blowup=np.zeros(n, bool) if blowup is None else np.asarray(blowup),
      qpos=np.zeros((n, 14)), labels=tuple(f"c{i % 2}" for i in range(n)), videos=[], task=task,
      metrics=metrics)


# ---- reports and tables --------------------------------------------------------------------------

def _groceries(name, method, packs, opened, blowup=None):
  packs, opened = np.asarray(packs), np.asarray(opened, bool)
  return _results("groceries", name, method, packs + opened, packs == 3,
                  flags=dict(open_bag=opened), counts=dict(packs=packs), blowup=blowup)


def _laundry(name, method, points):
  points = np.asarray(points)
  flags = dict(right_sleeve=points >= 1, left_sleeve=points >= 2, fold_in_half=points >= 3)
  return _results("laundry", name, method, points, points == 3, flags=flags)


def test_method_table_has_the_columns_of_table_i():
  bowl = [_results("bowl", "a", "act", [2, 0], [True, False]),
          _results("bowl", "e", "egomimic", [4, 2], [True, True])]
  laundry = [_laundry("a", "act", [1, 3, 0, 2]), _laundry("e", "egomimic", [3, 3, 2, 3])]
  groceries = [_groceries("a", "act", [0, 3, 1, 0], [1, 1, 1, 0]),
               _groceries("e", "egomimic", [3, 3, 2, 3], [1, 1, 1, 1])]
  cells, records = report.method_table({"bowl (default)": bowl, "laundry (default)": laundry,
                                        "groceries (default)": groceries})
  assert [c["method"] for c in cells] == ["ACT", "EgoMimic"]
  assert list(cells[0]) == ["method", "bowl (default) points", "bowl (default) success",
                            "laundry (default) points", "laundry (default) SR",
                            "groceries (default) points", "groceries (default) SR",
                            "groceries (default) Open Bag"]
  assert cells[1]["laundry (default) SR"].startswith("75% [")
  assert cells[0]["groceries (default) Open Bag"].startswith("75% [")
  assert cells[0]["groceries (default) SR"].startswith("25% [")
  rec = {(r["method"], r["column"]): r for r in records}
  assert rec[("egomimic", "groceries (default)")]["packs_mean"] == pytest.approx(11 / 4)
  assert rec[("act", "laundry (default)")]["task"] == "laundry"
  # A method missing from a column gets the column's own cells as '-'.
  cells, _ = report.method_table({"groceries (default)": groceries[1:], "bowl (default)": bowl})
  assert cells[0]["method"] == "ACT" and cells[0]["groceries (default) Open Bag"] == "-"
  with pytest.raises(ValueError, match="expected one task"):
    report.method_table({"mixed": bowl + laundry})


def test_groceries_report_round_trips_through_its_files(tmp_path):
  results = [_groceries("act_s0", "act", [0, 3, 1, 2], [1, 1, 0, 1], blowup=[0, 0, 0, 1]),
             _groceries("ego_s0", "egomimic", [3, 3, 2, 3], [1, 1, 1, 1])]
  paths = report.write(tmp_path, results, dict(task="groceries", episodes=4),
                       column="groceries (default)", title="Groceries, default scene")
  summary = json.loads(paths["summary"].read_text())
  assert summary["task"] == "groceries" and "3 packs" in summary["success"]
  with open(paths["episodes"]) as f:
    rows = list(csv.DictReader(f))
  assert rows[3]["blowup"] == "True" and rows[3]["packs"] == "0" and rows[3]["open_bag"] == "False"
  assert rows[1]["success"] == "True" and rows[1]["points"] == "4"
  page = paths["report"].read_text()
  assert "Open Bag" in page and "packs (95% CI)" in page and "all 3 packs in the bag" in page
  back = report.load_results(tmp_path)
  assert [r.task for r in back] == ["groceries"] * 2
  for a, b in zip(results, back):
    sa, sb = report.summarize(a), report.summarize(b)
    for k in ("points_mean", "success_rate", "open_bag_rate", "packs_mean", "blowups"):
      assert sa[k] == pytest.approx(sb[k]), k
  cells = (tmp_path / "table_i.md").read_text()
  assert "groceries (default) Open Bag" in cells


def test_laundry_policy_rows_show_each_stage():
  s = report.summarize(_laundry("e", "egomimic", [3, 1, 2, 3]))
  row = report.policy_rows([s])[0]
  assert row["right sleeve"].startswith("100% [") and row["fold in half"].startswith("50% [")
  assert row["success (95% CI)"].startswith("50% [")
  assert set(report.condition_rows(s)[0]) >= {"condition", "left sleeve", "success (95% CI)"}


# ---- the commands' task settings ----------------------------------------------------------------

def test_evaluate_takes_the_task_from_the_config():
  from experiments import evaluate, sweep
  from experiments.configs import bowl, groceries, laundry

  s = evaluate.task_settings(bowl.get_config())
  assert s == dict(task="bowl", scene="default", episode_s=40.0, options={})
  c = laundry.get_config()
  c.env.shirt_colors = "heldout"  # --config.env.shirt_colors=heldout
  s = evaluate.task_settings(c, scene="new", episode_s=10.0)
  assert s == dict(task="laundry", scene="new", episode_s=10.0, options={"shirt_colors": "heldout"})
  assert evaluate.column_label("laundry", "new", s["options"]) == "laundry (new, heldout colors)"
  assert evaluate.column_label("laundry", "default", {"shirt_colors": "train"}) == (
      "laundry (default)")
  assert sweep.eval_dir_name("default", s["options"]) == "eval_default_heldout_colors"
  s = evaluate.task_settings(groceries.get_config("smoke"))
  assert s == dict(task="groceries", scene="default", episode_s=6.0, options={})
  assert worlds.task_of(worlds.env_config(s["task"], episode_s=s["episode_s"], **s["options"])) == (
      "groceries")


def test_sweep_evaluates_laundry_with_each_palette_asked_for():
  from experiments import evaluate, sweep
  from experiments.configs import bowl, laundry

  s = evaluate.task_settings(laundry.get_config())
  cols = sweep.evaluations(s, ["default", "new"], ["train", "heldout"])
  assert [(c[0], c[1]) for c in cols] == [
      ("laundry (default)", "eval_default"),
      ("laundry (default, heldout colors)", "eval_default_heldout_colors"),
      ("laundry (new)", "eval_new"), ("laundry (new, heldout colors)", "eval_new_heldout_colors")]
  assert [c[3]["shirt_colors"] for c in cols] == ["train", "heldout"] * 2
  assert [c[2] for c in cols] == ["default", "default", "new", "new"]
  assert s["options"] == {"shirt_colors": "train"}  # the runs' settings are left as they were
  assert [c[1] for c in sweep.evaluations(s, ["default"])] == ["eval_default"]
  b = evaluate.task_settings(bowl.get_config())
  assert sweep.evaluations(b, ["new"]) == [("bowl (new)", "eval_new", "new", {})]
  with pytest.raises(ValueError, match="--shirt_colors=heldout: the task is 'bowl'"):
    sweep.evaluations(b, ["default"], ["heldout"])
  with pytest.raises(ValueError, match="--shirt_colors=train,plaid: plaid unknown; expected "
                                       "some of train, heldout"):
    sweep.evaluations(s, ["default"], ["train", "plaid"])


def test_evaluate_refuses_policies_of_another_task(tmp_path):
  from egomimic_jax.eval import replay
  from experiments import evaluate

  pol = replay.replay_policy(np.zeros((2, 50, 14), np.float32))
  pol.meta["task"] = "bowl"
  with pytest.raises(ValueError, match=r"task is 'laundry'.*replay \(bowl\)"):
    evaluate.run(None, tmp_path, task="laundry", policies_list=[pol])


def test_groceries_scaling_table_has_open_bag(tmp_path):
  from experiments import scaling

  runs = [dict(name="act", method="act", robot_h=3.0, human_h=0.0),
          dict(name="ego", method="egomimic", robot_h=2.0, human_h=1.0)]
  results = [_groceries("act", "act", [0, 3, 1, 0], [1, 1, 1, 0]),
             _groceries("ego", "egomimic", [3, 3, 2, 3], [1, 1, 1, 1])]
  report.write(tmp_path / "eval", results, {})
  paths = scaling.write_outputs(tmp_path, runs, tmp_path / "eval")
  table = paths["table"].read_text()
  assert "Open Bag (95% CI)" in table and "| egomimic | 2.00 | 1.00 |" in table
  rows = json.loads((tmp_path / "scaling.json").read_text())
  assert rows[1]["open_bag_rate"] == 1.0 and rows[0]["packs_mean"] == pytest.approx(1.0)


def test_sweep_tables_take_columns_of_other_tasks(tmp_path):
  from experiments import sweep

  laundry = [_laundry("a", "act", [1, 3]), _laundry("e", "egomimic", [3, 3])]
  report.write(tmp_path / "laundry", laundry, {})
  report.write(tmp_path / "groceries", [_groceries("e", "egomimic", [3, 2], [1, 1])], {})
  cols = sweep.parse_columns([f"laundry (default):{tmp_path / 'laundry'}",
                              f"groceries (default):{tmp_path / 'groceries'}"])
  paths = sweep.write_tables(tmp_path, cols)
  table = paths["table_i"].read_text()
  assert "laundry (default) SR" in table and "groceries (default) Open Bag" in table
  assert "| ACT |" in table and "| EgoMimic |" in table
  with pytest.raises(ValueError, match="no summary.json"):
    sweep.parse_columns([f"x:{tmp_path}"])
