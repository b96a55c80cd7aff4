"""The evaluation program on the laundry and groceries worlds: the scripted teleoperator acting in
it, then its executed stream replayed as a policy, score alike, with the task's metrics read in jit.

Two short episodes per task on the first two placements of the task's grid: 8 s of laundry, long
enough for the right sleeve (4.6 s median, 6.1 s p90: docs/PERFORMANCE.md), 6 s of groceries, for
Open Bag (about 3 s) and maybe a first pack. The expert and its replay share one compiled program
per task (equal shapes).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from egomimic_jax.eval import conditions, observation, policies, replay, report, rollout, tasks
from egomimic_jax.sim import worlds
from egomimic_jax.train import sharding

# Several minutes of MJX compilation per task on 2 cores: run with `-m slow`.
pytestmark = pytest.mark.slow

EPISODE_S = {"laundry": 8.0, "groceries": 6.0}


@pytest.fixture(scope="module", params=["laundry", "groceries"])
def replayed(request):
  task = request.param
  env_cfg = worlds.env_config(task, episode_s=EPISODE_S[task])
  rcfg = rollout.RolloutConfig(segment_s=EPISODE_S[task])
  conds = conditions.for_task(task, 2)
  expert = replay.expert_actions(env_cfg, conds, rcfg)
  (r,), info = rollout.evaluate(env_cfg, [replay.replay_policy(expert.actions)], conds, rcfg)
  print(f"{task}: expert points {expert.points.tolist()}, replayed {r.points.tolist()}, "
        f"{info['wall_s']:.0f} s for the replay (with compilation)")
  return task, env_cfg, expert, r, info


def test_replay_scores_like_the_expert(replayed):
  task, env_cfg, expert, r, info = replayed
  assert expert.task == r.task == task
  assert expert.actions.shape == (2, env_cfg.episode_steps, 14)
  assert not expert.blowup.any() and not r.blowup.any()
  assert expert.points.sum() >= 2  # the episodes are long enough to score (one point each)
  # Contacts (a pinched knob, a dropped pack) are chaotic: the replay's interpolated odd steps may
  # tip one event either way, so totals agree, not every episode.
  assert abs(int(r.points.sum()) - int(expert.points.sum())) <= 1
  e = expert.actions
  np.testing.assert_allclose(r.actions[:, ::2], e[:, ::2], atol=1e-6)
  assert info["robot_s"] == pytest.approx(2 * env_cfg.episode_s)
  if task == "groceries":  # grasping the handle is no close call: the same in both
    np.testing.assert_array_equal(r.metrics["open_bag"], expert.metrics["open_bag"])


def test_task_metrics_come_back_per_episode(replayed):
  task, _, expert, r, _ = replayed
  for key in tasks.episode_keys(task):
    assert r.metrics[key].shape == (2,), key
  m = expert.metrics
  if task == "laundry":
    done = m["stage_t"] >= 0
    np.testing.assert_array_equal(done.sum(1), expert.points)
    np.testing.assert_array_equal(m["right_sleeve"], done[:, 0])
    rule = done.all(1)  # SR: all three stages folded
  else:
    np.testing.assert_array_equal(m["open_bag"].astype(int) + m["packs"], expert.points)
    np.testing.assert_allclose(m["bag_xy"], conditions.GROCERIES_LAYOUTS[:2])
    rule = m["packed"].all(1)  # SR: every pack in the bag
  np.testing.assert_array_equal(m["success"], rule)
  # The summary's rates are the recorded per-episode outcomes under the task's rule (a blow-up
  # counts as a failure), not, say, the share of episodes that scored a point.
  s = report.summarize(expert)
  assert s["task"] == task and s["n"] == 2
  assert s["success_rate"] == pytest.approx(np.mean(rule & ~expert.blowup))
  assert s["points_mean"] == pytest.approx(np.mean(np.where(expert.blowup, 0, expert.points)))
  for key in tasks.get(task).flags:
    assert s[f"{key}_rate"] == pytest.approx(np.mean(m[key] & ~expert.blowup)), key


@pytest.mark.parametrize("task", ["laundry", "groceries"])
def test_policy_images_render_in_the_task_world(task):
  """What an image policy sees of the conditions' reset states (the renderer reads the task's
  per-environment fields): head and wrist images of the spec's sizes, and the proprio."""
  env_cfg = worlds.env_config(task, episode_s=EPISODE_S[task])
  conds = conditions.for_task(task, 2)
  states = rollout.reset_fn(env_cfg, sharding.make_mesh())(conds.keys, jnp.asarray(conds.layouts))
  spec = policies.PolicySpec(kind="replay", head_hw=(24, 32), wrist_hw=(8, 10),
                             visual_mode="mask_line")
  obs = jax.jit(jax.vmap(observation.Sensors(worlds.make(env_cfg), spec)))(states)
  head = np.asarray(obs["images"]["head"])
  assert head.shape == (2, 24, 32, 3) and obs["images"]["left_wrist"].shape == (2, 8, 10, 3)
  assert head.std() > 10  # a scene, not a blank frame
  assert obs["proprio"].shape == (2, 20) and np.isfinite(np.asarray(obs["proprio"])).all()
