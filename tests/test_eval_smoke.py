"""Two trained smoke checkpoints evaluated end to end, and the P x E batch's independence.

The checkpoints are the ACT baseline of bowl.py:smoke trained 2 steps on synthetic batches (seeds 0
and 1): their actions are arbitrary, which is what the independence checks want (every policy and
every seed moves the arms differently). Every evaluation here has the same shapes (2 policies x 3
episodes of 2 s), so one rollout program is compiled for the module.
"""

import csv
import dataclasses
import json

import jax
import numpy as np
import pytest

from egomimic_jax.eval import conditions, observation, policies, rollout, video
from egomimic_jax.sim import env as env_lib
from egomimic_jax.train import loop, sharding
from experiments import evaluate
from train_setup import config

EPISODE_S = 2.0
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
RCFG = rollout.RolloutConfig(video_episodes=1, video_hw=(48, 64))


def _grid_keys_layouts(n):
  c = conditions.make(n, seed=0, layout="grid")
  return c.keys, np.asarray(c.layouts)


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
  root = tmp_path_factory.mktemp("runs")
  out = []
  for seed in (0, 1):
    c = config("act", steps=2)
    c.seed = seed
    loop.train(c, root / f"act_s{seed}")
    out.append(root / f"act_s{seed}")
  return out


@pytest.fixture(scope="module")
def evaluated(checkpoints, tmp_path_factory):
  out = tmp_path_factory.mktemp("eval")
  r = evaluate.run([str(p) for p in checkpoints], out, names=["act_a", "act_b"], episodes=3,
                   episode_s=EPISODE_S, rollout_config=RCFG)
  return out, r


def test_an_untrained_policy_of_the_config_has_the_checkpoints_spec_and_shapes(checkpoints):
  """policies.untrained (what the evaluation is compiled ahead with) against the checkpoint."""
  loaded = policies.from_checkpoint(checkpoints[0])
  ahead = policies.untrained(config("act", steps=2))
  assert ahead.spec == loaded.spec
  shapes = lambda p: jax.tree.map(lambda x: (np.shape(x), np.asarray(x).dtype), p.params)
  assert shapes(ahead) == shapes(loaded)


def test_checkpoints_load_with_their_own_specs(checkpoints):
  p = policies.from_checkpoint(checkpoints[0])
  assert p.spec.kind == "act" and p.spec.head_hw == (48, 64) and p.spec.wrist_hw == (32, 40)
  assert p.spec.visual_mode == "mask_line" and p.spec.chunk == 8
  assert p.params["norm"]["proprio_mean"].shape == (20,)
  assert p.meta["method"] == "act" and p.meta["seed"] == 0
  assert len(policies.group([p, policies.from_checkpoint(checkpoints[1])])) == 1


def test_smoke_evaluation_writes_readable_reports(evaluated):
  out, r = evaluated
  summary = json.loads((out / "summary.json").read_text())
  assert [p["name"] for p in summary["policies"]] == ["act_a", "act_b"]
  assert all(p["n"] == 3 for p in summary["policies"])
  with open(out / "episodes.csv") as f:
    assert len(list(csv.DictReader(f))) == 6
  assert "| ACT |" in (out / "table_i.md").read_text()
  assert "bowl0-toy2" in (out / "report.md").read_text()
  frames = video.read_mp4(out / "videos" / "act_a_ep0.mp4")
  assert frames.shape[0] == int(EPISODE_S * 10) and frames.shape[2] == 2 * 64
  assert r["info"]["robot_s"] == pytest.approx(2 * 3 * EPISODE_S)
  # The plot needs the optional `plots` extra (matplotlib); without it the report has tables only.
  pytest.importorskip("matplotlib")
  png = r["paths"]["points_png"]
  assert png == out / "points.png"
  assert png.read_bytes()[:8] == PNG_SIGNATURE and png.stat().st_size > 1000


def test_policies_and_episodes_are_independent(checkpoints, evaluated):
  """Against the module's evaluation (policies a, b on grid episodes 0-2): b, a on episodes of
  seeds 0, 1, 0, all on grid cell 0 (the evaluation's episode 0)."""
  ra, rb = evaluated[1]["results"]
  a, b = (policies.from_checkpoint(p, n) for p, n in zip(checkpoints, ("a", "b")))
  grid = conditions.make(3, seed=0, layout="grid")
  c = dataclasses.replace(grid, keys=grid.keys[np.array([0, 1, 0])],
                          layouts=grid.layouts[np.array([0, 0, 0])])
  env_cfg = env_lib.EnvConfig(episode_s=EPISODE_S)
  (rb2, ra2), _ = rollout.evaluate(env_cfg, [b, a], c, RCFG)
  for x, y in ((ra, ra2), (rb, rb2)):  # policy order does not matter
    np.testing.assert_allclose(x.qpos[0], y.qpos[0], atol=1e-5)
    assert x.points[0] == y.points[0] and x.blowup[0] == y.blowup[0]
  for r in (ra2, rb2):
    np.testing.assert_allclose(r.qpos[0], r.qpos[2], atol=1e-5)  # equal seeds agree
    assert np.abs(r.qpos[0] - r.qpos[1]).max() > 1e-3  # different seeds differ
  assert np.abs(ra.qpos - rb.qpos).max() > 1e-3  # different policies differ
  # All of the module's evaluations ran one compiled rollout program.
  prog = rollout.program(env_lib.make(env_cfg), a.spec, RCFG, None)
  assert prog.infer._cache_size() == 1 and prog.advance._cache_size() == 1
  assert ra.videos[0]["frames"].shape[1:] == (48, 64, 3)


def test_sweep_skips_finished_runs_and_evaluations(checkpoints, tmp_path):
  from experiments import sweep

  runs = {w: sweep.run_config(config("act", steps=2), "act", s, None)
          for s, w in enumerate(checkpoints)}
  assert all(sweep.is_finished(c, w) for w, c in runs.items())
  assert not sweep.is_finished(sweep.run_config(config("act", steps=4), "act", 0, None),
                               checkpoints[0])
  sweep.train_all(runs)  # nothing to train
  kw = dict(episodes=3, episode_s=EPISODE_S, rollout_config=RCFG)
  ev = sweep.evaluate_all(list(runs), tmp_path / "eval_default", "default", **kw)
  tables = sweep.write_tables(tmp_path, {"bowl (default)": ev})
  assert "| ACT |" in tables["table_i"].read_text()
  stamp = (ev / "summary.json").stat().st_mtime_ns
  recorded = json.loads((ev / "summary.json").read_text())["info"]["checkpoints"]
  assert {n: c["step"] for n, c in recorded.items()} == {w.name: 2 for w in runs}
  sweep.evaluate_all(list(runs), tmp_path / "eval_default", "default", **kw)  # done: skipped
  assert (ev / "summary.json").stat().st_mtime_ns == stamp


def test_the_new_scene_runs_the_default_scenes_program(checkpoints, evaluated):
  """Scenes differ in what reset draws (table, wall, light in the state), not in the step: the
  default scene's sensors see a new-scene state as the new scene's own do, and evaluating in the
  new scene compiles no other episode program than the module's."""
  a, b = (policies.from_checkpoint(p, n) for p, n in zip(checkpoints, ("a", "b")))
  new_cfg = env_lib.EnvConfig(episode_s=EPISODE_S, scene_variant="new")
  states = rollout.reset_fn(new_cfg, sharding.make_mesh())(*_grid_keys_layouts(1))
  own = jax.jit(jax.vmap(observation.Sensors(env_lib.make(new_cfg), a.spec)))(states)
  default_env = env_lib.make(env_lib.EnvConfig(episode_s=EPISODE_S))
  shared = jax.jit(jax.vmap(observation.Sensors(default_env, a.spec)))(states)
  for k in own["images"]:
    np.testing.assert_array_equal(np.asarray(own["images"][k]), np.asarray(shared["images"][k]))
  programs = rollout.program.cache_info().currsize
  (ra, _), _ = rollout.evaluate(new_cfg, [a, b], conditions.make(3, seed=0, layout="grid"), RCFG)
  assert rollout.program.cache_info().currsize == programs
  prog = rollout.program(default_env, a.spec, RCFG, None)
  assert prog.infer._cache_size() == 1 and prog.advance._cache_size() == 1
  default_frame = evaluated[1]["results"][0].videos[0]["frames"][0]
  assert np.abs(ra.videos[0]["frames"][0].astype(int) - default_frame).mean() > 5  # other colors


_AHEAD = """
import json, logging, sys
import ml_collections
from egomimic_jax.eval import rollout
from experiments import evaluate
runs = sys.argv[2:]
rcfg = rollout.RolloutConfig(video_episodes=1, video_hw=(48, 64))
kw = dict(task="bowl", episodes=3, episode_s=2.0, rollout_config=rcfg)
if sys.argv[1] == "ahead":
  cfgs = [ml_collections.ConfigDict(json.load(open(f"{r}/config.json"))) for r in runs]
  print(json.dumps(evaluate.compile_programs(cfgs, **kw)["groups"]))
else:
  logging.basicConfig(level=logging.WARNING)
  logging.getLogger("jax._src.compiler").setLevel(logging.DEBUG)
  evaluate.run(runs, sys.argv[1], **kw)
"""


@pytest.mark.slow
def test_programs_compiled_ahead_are_the_ones_the_evaluation_loads(checkpoints, tmp_path):
  """evaluate.compile_programs from the runs' configs (untrained policies), then evaluate.run on
  their checkpoints in another process: every rollout program comes from the persistent cache."""
  import os
  import pathlib
  import subprocess
  import sys

  root = pathlib.Path(__file__).resolve().parents[1]
  env = dict(os.environ, JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=str(tmp_path / "cache"),
             JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
             PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
  run = lambda *a: subprocess.run([sys.executable, "-c", _AHEAD, *a, *map(str, checkpoints)],
                                  cwd=root, env=env, capture_output=True, text=True, timeout=1200)
  ahead = run("ahead")
  assert ahead.returncode == 0, ahead.stderr[-3000:]
  groups = json.loads(ahead.stdout.strip().splitlines()[-1])
  assert [len(g["policies"]) for g in groups] == [2]
  done = run(str(tmp_path / "eval"))
  assert done.returncode == 0, done.stderr[-3000:]
  for name in ("_init", "_infer", "_advance", "_metrics", "reset"):
    assert f"Persistent compilation cache hit for 'jit_{name}'" in done.stderr, name
